"""The words and numbers every leaderboard report shares (Markdown, console, HTML page, figures).

The ranking table's columns and cells as text (:func:`table_head`, :func:`table_rows`), the
caption stating the ranking rule (:func:`ranking_text`), the header line naming the suite and
versions, the broken-entries list and number formatting.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from haptic_gym.leaderboard.scoring import FAILURE_SHARE, Scores, Stat
from haptic_gym.provenance import lock_warning, summary_line

#: Metric columns of the ranking table: (metric, header, factor to the displayed unit).
COLUMNS: tuple[tuple[str, str, float], ...] = (
    ("energy_true_min", "true energy min (mJ)", 1e3),
    ("force_rms_error", "force RMS error (N)", 1.0),
    ("chatter_share", "chatter (% contact)", 100.0),
    ("violation_share", "limit violation (% ticks)", 100.0),
    ("inversion_share", "pulling (% contact)", 100.0),
)

#: Header of the score column.
SCORE_HEADER = "score IQM (0-1)"


def fmt_number(x: float) -> str:
    """Three significant digits; ``–`` for an undefined number."""
    if not math.isfinite(x):
        return "–"
    if x == 0.0:
        return "0"
    return f"{x:.3g}"


def format_stat(s: Stat | None, factor: float = 1.0) -> str:
    """``mean [low, high]`` in the display unit; ``mean`` alone if there is no interval."""
    if s is None or not math.isfinite(s.mean):
        return "–"
    m = fmt_number(s.mean * factor)
    if not (math.isfinite(s.low) and math.isfinite(s.high)):
        return m
    if s.low == s.high == s.mean:
        return m
    return f"{m} [{fmt_number(s.low * factor)}, {fmt_number(s.high * factor)}]"


def format_score(s: Stat) -> str:
    """The IQM score with its interval, three decimals (the rank's key, so never rounded to
    fewer digits than separate the rows)."""
    if not math.isfinite(s.mean):
        return "–"
    if not (math.isfinite(s.low) and math.isfinite(s.high)) or s.low == s.high == s.mean:
        return f"{s.mean:.3f}"
    return f"{s.mean:.3f} [{s.low:.3f}, {s.high:.3f}]"


def header_line(scores: Scores) -> str:
    """One line naming the suite, the seeds, the code and the versions (from the run's
    environment; from the records' versions if it was not recorded)."""
    suite = scores.suite
    n_seeds = max((len(e["seeds"]) for e in suite.get("entries", [])), default=0)
    n_cells = len(suite.get("entries", []))
    head = (
        f"Suite `{suite['suite']}` (version {suite.get('version')}): {n_cells} cells × "
        f"{n_seeds} seed{'s' * (n_seeds != 1)}; metrics: mean over cells [95 % bootstrap CI "
        "across seeds]; score: IQM over cells × seeds [95 % stratified bootstrap CI]."
    )
    phys = (scores.environment or {}).get("physics") or {}
    if phys:
        head += (
            f" Physics: {phys.get('integrator', '?')}×{phys.get('substeps', '?')} per 0.2 ms "
            f"tick, sensing `{phys.get('sensing', suite.get('sensing', 'ideal'))}`."
        )
    if scores.environment:
        return f"{head} {summary_line(scores.environment)}"
    v = scores.versions
    return (
        f"{head} haptic_gym {v.get('haptic_gym', '?')}, MuJoCo {v.get('mujoco', '?')}, "
        f"numpy {v.get('numpy', '?')} (environment not recorded)."
    )


def lock_note(scores: Scores) -> str:
    """The warning a report opens with when it was made under versions other than the lock's
    ('' when they are the lock's or unknown)."""
    return lock_warning(scores.environment) if scores.environment else ""


def gate_cell(row: Mapping[str, Any]) -> str:
    """The gate column: ``pass``, or ``fail N`` with the count per check."""
    if not row["gate"]:
        return "pass"
    per: dict[str, int] = {}
    for g in row["gate"]:
        per[g["check"]] = per.get(g["check"], 0) + 1
    return f"fail {row['n_gate']} (" + ", ".join(f"{k} {v}" for k, v in per.items()) + ")"


def rank_label(row: Mapping[str, Any]) -> str:
    """``3``, ``3=`` for a row tied with another, ``ref`` for an unranked reference, ``(3)``
    for an entry outside the reference field (the rank it would take among the field)."""
    if row.get("reference"):
        return "ref"
    label = f"{row['rank']}" + ("=" if row["tied"] else "")
    return label if row.get("in_field", True) else f"({label})"


def is_quick(scores: Scores) -> bool:
    """Whether the scores are of a suite's ``--quick`` variant (``<name>+quick...``)."""
    return "quick" in str(scores.suite.get("suite", "")).split("+")[1:]


def quick_note(scores: Scores) -> str:
    """The warning a ``--quick`` report carries ('' for any other run)."""
    if not is_quick(scores):
        return ""
    q = scores.suite.get("quick") or {}
    n = len(q.get("seeds", [0]))
    return (
        f"**--quick smoke test, not the full suite's verdicts**: every cell cut to "
        f"{float(q.get('duration_s', 0.5)):g} s and {n} seed{'s' * (n != 1)}, so its cells, "
        "gate verdicts, scores and ranks differ from the full suite's (a PC can fail the gate "
        "in a short cell it passes in the full one, and the other way round). Run without "
        "--quick for numbers to compare or submit."
    )


def field_text(scores: Scores) -> str:
    """The reference field every score is measured against, in one line."""
    ref = scores.reference_field
    if not ref:
        return (
            "Reference field: none (no field member in this run): scores are normalized over "
            "the controllers run together and may move when one joins."
        )
    entries = scores.entries
    ent = (
        f" Entries outside the field ({', '.join(f'`{c}`' for c in entries)}) are scored "
        "against it and shown at the rank they would take among it, in parentheses: "
        "`(3)`."
        if entries
        else ""
    )
    return (
        f"Reference field ({len(ref)}): {', '.join(f'`{c}`' for c in ref)}. Every cell's "
        "scores are normalized against the field's episodes of that cell and ranks are counted "
        "within the field, so adding or removing an entry moves no other row's score or "
        f"rank.{ent}"
    )


def table_head() -> list[str]:
    """Column headers of the ranking table."""
    return ["rank", "controller", "gate", SCORE_HEADER, *(h for _, h, _ in COLUMNS), "failed"]


def table_rows(scores: Scores) -> list[list[str]]:
    """The ranking table's cells as text, best row first, then controllers not run."""
    out = []
    for row in scores.ranking:
        name = row["controller"] + (" (in-process)" if row.get("in_process") else "")
        cells = [rank_label(row), name, gate_cell(row), format_score(row["score"])]
        cells += [format_stat(row["metrics"].get(m), f) for m, _, f in COLUMNS]
        cells.append(f"{row['failed'] + row['diverged']}/{row['episodes']}")
        out.append(cells)
    for name, err in scores.controller_errors.items():
        out.append(["–", name, "not run", "–"] + ["–"] * len(COLUMNS) + [shorten(err, 60)])
    return out


def shorten(s: str, n: int) -> str:
    """One line of at most ``n`` characters, without ``|`` (safe in a Markdown table)."""
    s = " ".join(str(s).split()).replace("|", "/")
    return s if len(s) <= n else s[: n - 1] + "…"


def _pct(x: float) -> str:
    return f"{100.0 * x:g} %"


def gate_text(rule: Mapping[str, Any]) -> str:
    """The gate's checks in words, e.g. ``limit violations ≤ 0.1 % of the cell's ticks``."""
    words = {
        FAILURE_SHARE: "no episode failed or diverged",
        "violation_share": "limit violations ≤ {} of the cell's ticks",
        "inversion_share": "pulling into the wall ≤ {} of the cell's contact ticks",
    }
    relative = {
        "energy_true_min": ("true energy deficit", "≤"),
        "contact_force_mean": ("mean normal force rendered in contact", "≥"),
    }
    out = []
    for g in rule.get("gate", []):
        w = words.get(g["metric"])
        ref = g.get("relative_to")
        if ref:
            up = "≥" if g.get("better") == "higher" else "≤"
            what, op = relative.get(g["metric"], (f"`{g['metric']}`", up))
            out.append(f"{what} {op} {_pct(g['max'])} of `{ref}`'s in the same cell")
        elif g["metric"] == FAILURE_SHARE and g["max"] == 0.0:
            out.append(w)
        elif w and "{}" in w:
            out.append(w.format(_pct(g["max"])))
        else:
            out.append(f"`{g['metric']}` ≤ {g['max']:g}")
    return "; ".join(out)


def score_text(rule: Mapping[str, Any]) -> str:
    """How an episode's score is made, in words."""
    parts = []
    for a in rule.get("aggregate", []):
        what = "true energy deficit" if a["metric"] == "energy_true_min" else f"`{a['metric']}`"
        log = ", log scale" if a.get("scale") == "log" else ""
        parts.append(f"{what} (weight {a.get('weight', 1.0):g}{log})")
    return ", ".join(parts)


def ranking_text(scores: Scores) -> str:
    """The table's caption: the ranking rule, exactly as :func:`.scoring.rank_rows` applies it."""
    rule = scores.rule
    notes = "".join(f" ({n})" for n in rule.get("notes", []))
    refs = [r["controller"] for r in scores.ranking if r.get("reference")]
    apart = (
        f" {', '.join(f'`{c}`' for c in refs)}, what the gate's relative check is measured "
        "against, is listed last, unranked (`ref`)."
        if refs
        else ""
    )
    return (
        "Ranking: controllers that pass the safety gate in every cell come first, by IQM "
        "score (higher first); then those that fail it, by number of gate failures (fewer "
        f"first), then by IQM score; `=` marks rows equal on both (listed by name).{apart} "
        "Gate, per "
        f"cell (means over its seeds): {gate_text(rule)}; a gate failure is one cell failing "
        f"one check{notes}. Score of an episode, 0 (worst in its cell) to 1 (best): the "
        f"weighted mean of {score_text(rule)}, each min–max normalized against the reference "
        "field's episodes of the cell, clipped to [0, 1] (an entry beyond the field's best "
        "scores 1, beyond its worst 0); a failed episode scores 0. IQM: interquartile "
        "mean over all cells × seeds, "
        f"[{rule.get('confidence_level', 0.95):.0%} stratified bootstrap CI, seeds resampled "
        "within cells]. The metric columns are shown for reading, not ranked on; see "
        "docs/leaderboard.md."
    ).replace("95%", "95 %")


def problems_markdown(scores: Scores, entry_errors: Mapping[str, str] | None = None) -> str:
    """Broken controllers, suite entries and episodes, as a Markdown list ('' if none)."""
    out = []
    for name, err in scores.controller_errors.items():
        out.append(f"- controller `{name}` not run: {shorten(err, 300)}")
    for label, err in (entry_errors or {}).items():
        out.append(f"- suite entry `{label}` not run: {shorten(err, 300)}")
    groups: dict[tuple[str, str], list[str]] = {}
    for e in scores.errors:
        sens = "" if e.get("sensing", "ideal") == "ideal" else f"/{e['sensing']}"
        where = f"{e['scenario']}/{e['device']}{sens} seed {e['seed']}"
        groups.setdefault((e["controller"], e["error"]), []).append(where)
    for (c, err), where in groups.items():
        at = ", ".join(where[:3]) + (f" and {len(where) - 3} more" if len(where) > 3 else "")
        n = len(where)
        what = "diverged" if err.startswith("diverged") else "failed"
        why = err.removeprefix("diverged").lstrip(": ")
        msg = f": {shorten(why, 300)}" if why else ""
        out.append(f"- `{c}`: {n} episode{'s' * (n != 1)} {what} ({at}){msg}")
    return "\n".join(out)


def cell_labels(scores: Scores) -> list[str]:
    """The suite's cells, ``scenario/device`` (``/sensing`` unless ideal), in suite order."""
    return [
        e.get("label") or f"{e['scenario']}/{e['device']}" for e in scores.suite.get("entries", [])
    ]


def agent_cells(scores: Scores) -> list[str]:
    """One line per trained operator among the cells: who it was trained against, how (its
    card's ``env``), so an agent cell's difficulty for each entry can be read; empty without
    agent cells. A card that cannot be read is named as such."""
    from haptic_gym.operators.trained import agent_card, shipped_card
    from haptic_gym.scenarios import agent_file

    seen: list[str] = []
    for e in scores.suite.get("entries", []):
        sc = str(e.get("scenario", "")) if isinstance(e, Mapping) else ""
        if sc.startswith("agent:") and sc not in seen:
            seen.append(sc)
    lines = []
    for sc in seen:
        path = agent_file(sc)
        try:
            card = agent_card(path) if path else shipped_card(sc[len("agent:") :])
        except (ValueError, OSError) as exc:
            lines.append(f"- `{sc}`: card not readable ({exc})")
            continue
        env = card.get("env", {})
        lines.append(
            f"- `{sc}`: trained against `{env.get('controller', '?')}` "
            f"({str(card.get('algo', '?')).upper()}, reward {env.get('reward_mode', '?')}, "
            f"motors {env.get('device', '?')})"
        )
    return lines
