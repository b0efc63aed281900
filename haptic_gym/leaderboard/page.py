"""The leaderboard's results page: one self-contained HTML file.

:func:`html_page` returns a page that needs nothing but a browser: the ranking table with its
intervals and rule, sortable by any column (click a header; a little inline JavaScript, no
library), the gate failures, the probability-of-improvement matrix, the score per cell, the
figures embedded as base64 PNG, broken entries and run facts. Rows carry
``data-controller="name"`` and cells ``data-sort`` (the number a column sorts by), so tests
and scripts can read them.
"""

from __future__ import annotations

import base64
import html
import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from haptic_gym.leaderboard.report_text import (
    COLUMNS,
    agent_cells,
    cell_labels,
    field_text,
    gate_cell,
    header_line,
    lock_note,
    problems_markdown,
    quick_note,
    ranking_text,
    table_head,
    table_rows,
)
from haptic_gym.leaderboard.scoring import Scores

_STYLE = """
body { font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 1200px;
       padding: 0 1em; color: #222; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.5em; text-align: right; }
td.text, th.text { text-align: left; }
#ranking th { cursor: pointer; background: #f0f0f0; user-select: none; }
#ranking th[aria-sort="ascending"]::after { content: " ▲"; }
#ranking th[aria-sort="descending"]::after { content: " ▼"; }
tr.gate-fail td.gate { color: #b00; }
tr.not-run { color: #888; }
tr.entry td { font-style: italic; }
td.chaotic { background: #f4f0ff; }
.note { background: #fff3cd; padding: 0.5em; }
caption { caption-side: bottom; text-align: left; padding-top: 0.5em; font-size: 0.95em; }
figure { margin: 1em 0; }
figure img { max-width: 100%; border: 1px solid #ddd; }
"""

# Sort the ranking table by a clicked header: numbers by data-sort (rows without one last),
# text alphabetically; a second click on the same header reverses.
_SCRIPT = """
(function () {
  var table = document.getElementById("ranking");
  var heads = table.tHead.rows[0].cells;
  function key(row, i) { return row.cells[i].getAttribute("data-sort"); }
  function sortBy(i) {
    var th = heads[i];
    var asc = th.getAttribute("aria-sort") !== "ascending";
    var numeric = th.getAttribute("data-type") === "num";
    var body = table.tBodies[0];
    var rows = Array.prototype.slice.call(body.rows);
    rows.sort(function (a, b) {
      var x = key(a, i), y = key(b, i);
      if (x === "" || y === "") { return (x === "") - (y === ""); }
      var d = numeric ? parseFloat(x) - parseFloat(y) : x.localeCompare(y);
      return asc ? d : -d;
    });
    rows.forEach(function (r) { body.appendChild(r); });
    for (var j = 0; j < heads.length; j++) { heads[j].removeAttribute("aria-sort"); }
    th.setAttribute("aria-sort", asc ? "ascending" : "descending");
  }
  for (var i = 0; i < heads.length; i++) {
    heads[i].addEventListener("click", sortBy.bind(null, i));
  }
})();
"""


def _e(s: Any) -> str:
    return html.escape(str(s), quote=True)


def _md_inline(s: str) -> str:
    """Escape, then render Markdown's `code` and **bold**."""
    s = _e(s)
    s = re.sub(r"`([^`]+)`", r"<code>\1</code>", s)
    return re.sub(r"\*\*([^*]+)\*\*", r"<strong>\1</strong>", s)


def _num(x: float) -> str:
    return repr(float(x)) if math.isfinite(x) else ""


def _ranking_table(scores: Scores) -> str:
    """The ranking table, its rule as the ``<caption>``."""
    head = table_head()
    types = ["num", "text", "num", "num", *["num"] * len(COLUMNS), "num"]
    ths = "".join(
        f'<th data-type="{t}" class="{"text" if t == "text" or k == 2 else ""}">{_e(h)}</th>'
        for k, (h, t) in enumerate(zip(head, types, strict=True))
    )
    body = []
    texts = table_rows(scores)
    for row, cells in zip(scores.ranking, texts, strict=False):
        keys = [
            _num(row["rank"]),
            row["controller"],
            _num(row["n_gate"]),
            _num(row["score"].mean),
            *[
                _num(row["metrics"][m].mean * f) if m in row["metrics"] else ""
                for m, _, f in COLUMNS
            ],
            _num(row["failed"] + row["diverged"]),
        ]
        cls = "gate-fail" if row["gate"] else "gate-pass"
        cls += "" if row.get("in_field", True) else " entry"
        tds = []
        for k, (txt, key) in enumerate(zip(cells, keys, strict=True)):
            c = "text" if types[k] == "text" else ("text gate" if k == 2 else "")
            inner = f"<code>{_e(txt)}</code>" if k == 1 else _e(txt)
            tds.append(f'<td class="{c}" data-sort="{_e(key)}">{inner}</td>')
        body.append(f'<tr class="{cls}" data-controller="{_e(row["controller"])}">'
                    + "".join(tds) + "</tr>")  # fmt: skip
    for cells in texts[len(scores.ranking) :]:
        name = cells[1]
        tds = [f'<td data-sort="">{_e(t)}</td>' for t in cells]
        tds[1] = f'<td class="text" data-sort="{_e(name)}"><code>{_e(name)}</code></td>'
        tds[2] = f'<td class="text" data-sort="">{_e(cells[2])}</td>'
        body.append(f'<tr class="not-run" data-controller="{_e(name)}">{"".join(tds)}</tr>')
    return (
        f'<table id="ranking"><caption id="caption">{_md_inline(ranking_text(scores))} Click a '
        f"column header to sort by it.</caption><thead><tr>{ths}</tr></thead><tbody>"
        + "".join(body)
        + "</tbody></table>"
    )


def _poi_table(scores: Scores) -> str:
    names = [r["controller"] for r in scores.ranking]
    ths = "".join(f"<th><code>{_e(c)}</code></th>" for c in names)
    rows = []
    for a in names:
        tds = []
        for b in names:
            p = scores.poi.get(a, {}).get(b, math.nan)
            shade = f"rgba({255 if p < 0.5 else 30}, 80, {30 if p < 0.5 else 255}, "
            shade += f"{abs(p - 0.5) * 1.2:.2f})" if math.isfinite(p) else "0)"
            tds.append(f'<td style="background:{shade}">{p:.2f}</td>')
        rows.append(f'<tr><th class="text"><code>{_e(a)}</code></th>{"".join(tds)}</tr>')
    return (
        f'<table id="poi"><thead><tr><th class="text">P(row &gt; column)</th>{ths}</tr>'
        f"</thead><tbody>{''.join(rows)}</tbody></table>"
    )


def _chaotic(scores: Scores) -> tuple[dict[str, str], dict[str, set[str]], set[str]]:
    """``(label -> cell_id, {controller: chaotic cell_ids}, controllers measured)`` from the
    suite's ``libm_chaotic`` block (empty when the suite never measured it)."""
    ids = {
        e.get("label", ""): f"{e['scenario']}/{e['device']}/{e.get('sensing', 'ideal')}"
        for e in scores.suite.get("entries", [])
    }
    block = scores.suite.get("libm_chaotic") or {}
    chaotic = {c: set(v) for c, v in (block.get("chaotic") or {}).items()}
    return ids, chaotic, set(block.get("controllers") or chaotic)


def _cells_table(scores: Scores) -> str:
    labels = cell_labels(scores)
    ids, chaotic, measured = _chaotic(scores)
    ths = "".join(f"<th><code>{_e(x)}</code></th>" for x in labels)
    rows = []
    for r in scores.ranking:
        c = r["controller"]
        tds = []
        for x in labels:
            v = scores.cells.get(c, {}).get(x, {}).get("score")
            if not v:
                tds.append("<td>–</td>")
            elif measured and (c not in measured or ids.get(x) in chaotic.get(c, ())):
                why = "chaotic across libm paths" if c in measured else "never measured"
                tds.append(f'<td class="chaotic" title="{why}: judged by its seed mean">'
                           f"{v.mean:.2f}~</td>")  # fmt: skip
            else:
                tds.append(f"<td>{v.mean:.2f}</td>")
        rows.append(f'<tr><th class="text"><code>{_e(c)}</code></th>{"".join(tds)}</tr>')
    note = ""
    if measured:
        n = sum(len(v) for v in chaotic.values())
        note = (
            f"<p>~ marks the {n} (controller, cell) pairs whose episodes move between glibc's "
            "two libm paths (measured with <code>haptic-gym leaderboard crosscheck</code>, "
            "recorded in the suite file): their numbers are a property of the cell's seed "
            "mean and its interval, not of one trajectory, and <code>leaderboard verify "
            "--against</code> judges them so. Unmarked pairs are deterministic across the two "
            "paths. A controller the suite never measured is marked everywhere.</p>"
        )
    return (
        f'{note}<table id="cells"><thead><tr><th class="text">controller</th>{ths}</tr>'
        f"</thead><tbody>{''.join(rows)}</tbody></table>"
    )


def _gate_list(scores: Scores) -> str:
    items = []
    for r in scores.ranking:
        if r["gate"]:
            where = ", ".join(
                f"{g['check']} in <code>{_e(g['cell'])}</code>" for g in r["gate"][:40]
            )
            more = f" and {len(r['gate']) - 40} more" if len(r["gate"]) > 40 else ""
            items.append(f"<li><code>{_e(r['controller'])}</code>: {_e(gate_cell(r))}: "
                         f"{where}{more}</li>")  # fmt: skip
    return f"<ul>{''.join(items)}</ul>" if items else "<p>Every controller passes.</p>"


def _figures(figs: Mapping[str, Path]) -> str:
    from haptic_gym.leaderboard.figures import FIGURES

    out = []
    for key, path in figs.items():
        cap = FIGURES[key][1] if key in FIGURES else key
        data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
        out.append(
            f'<figure id="{_e(key)}"><img alt="{_e(cap)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{_e(cap)}</figcaption></figure>"
        )
    return "".join(out)


def html_page(
    scores: Scores,
    entry_errors: Mapping[str, str] | None = None,
    run: Mapping[str, Any] | None = None,
    figures: Mapping[str, Path] | None = None,
) -> str:
    """The results page.

    Args:
        scores: What to show.
        entry_errors: Suite entries that could not be run, with the reason.
        run: Facts about the run.
        figures: ``{figure key: PNG path}`` (keys of :data:`.figures.FIGURES`) to embed.

    Returns:
        The HTML document (UTF-8 text, no external resources).
    """
    title = f"Leaderboard: {scores.suite['suite']}"
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{_e(title)}</title><style>{_STYLE}</style></head><body>",
        f"<h1>{_e(title)}</h1>",
    ]
    if lock_note(scores):
        parts.append(f'<p class="note">{_md_inline(lock_note(scores))}</p>')
    if quick_note(scores):
        parts.append(f'<p class="note" id="quick">{_md_inline(quick_note(scores))}</p>')
    parts += [
        f"<p>{_md_inline(header_line(scores))}</p>",
        f'<p id="field">{_md_inline(field_text(scores))}</p>',
        _ranking_table(scores),
        "<h2>Gate failures</h2>",
        _gate_list(scores),
        "<h2>Probability of improvement</h2>",
        "<p>P(row &gt; column): the chance that the row's controller scores above the "
        "column's on a random seed of a random cell (0.50: no difference).</p>",
        _poi_table(scores),
        "<h2>Figures</h2>",
        _figures(figures or {}) or "<p>No figures (written with figures off).</p>",
        "<h2>Score per cell</h2>",
        _cells_table(scores),
    ]
    agents = agent_cells(scores)
    if agents:
        items = "".join(f"<li>{_md_inline(x[2:])}</li>" for x in agents)
        head = "<h2>Agent cells: whom each operator was trained against</h2>"
        parts += [head, f"<ul>{items}</ul>"]
    probs = problems_markdown(scores, entry_errors)
    if probs:
        items = "".join(f"<li>{_md_inline(x[2:])}</li>" for x in probs.splitlines())
        parts += ["<h2>Broken entries</h2>", f"<ul>{items}</ul>"]
    if run:
        items = "".join(f"<li>{_e(k)}: {_e(v)}</li>" for k, v in run.items())
        parts += ["<h2>Run</h2>", f"<ul>{items}</ul>"]
    parts += [f"<script>{_SCRIPT}</script>", "</body></html>"]
    return "\n".join(parts) + "\n"
