"""The stress report: per metric, the worst a learned operator found against the worst scripted
cell, the worst episode in the paper's figure layout, and how to add the operators to a
leaderboard run.

Written to ``<out>/stress.md``, ``<out>/stress.html`` and ``<out>/stress.json``; the figure
is ``<out>/fig_worst.png``.
"""

from __future__ import annotations

import html
import json
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from haptic_gym.studies.stress.evaluate import CellStats, Evaluation, found_nothing
from haptic_gym.studies.stress.plan import EMPHASES, METRICS, StressPlan, format_seconds

__all__ = ["verdict", "weakest_metric", "write_report"]


def _show(metric: str, x: float) -> str:
    if x is None or not math.isfinite(x):
        return "–"
    v = x * METRICS[metric][3]
    return f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"


def _ci(metric: str, s: CellStats | None) -> str:
    if s is None:
        return "–"
    if s.n < 2:
        return f"{_show(metric, s.mean)} (n={s.n})"
    return f"{_show(metric, s.mean)} [{_show(metric, s.lo)}, {_show(metric, s.hi)}]"


def _worse(metric: str, a: float, b: float) -> bool:
    """``a`` is worse than ``b``."""
    return a > b if METRICS[metric][0] == "higher" else a < b


def verdict(metric: str, learned: CellStats | None, scripted: CellStats | None) -> str:
    """``"worse, beyond the intervals"``, ``"worse, within the seeds' noise"``, ``"no worse"``
    (the learned operator's worst cell against the worst scripted cell), or ``"–"``."""
    if learned is None or scripted is None:
        return "–"
    if found_nothing(learned):
        return "no worse (none found)"
    if not _worse(metric, learned.mean, scripted.mean):
        return "no worse"
    apart = learned.lo > scripted.hi if METRICS[metric][0] == "higher" else learned.hi < scripted.lo
    return "worse, beyond the intervals" if apart else "worse, within the seeds' noise"


def _excess(metric: str, learned: CellStats, scripted: CellStats) -> float:
    """How much worse the learned case is, as a ratio (> 1 worse); energies by their deficit."""
    a, b = learned.mean, scripted.mean
    if METRICS[metric][0] == "lower":
        a, b = -min(a, 0.0), -min(b, 0.0)
    return (a + 1e-12) / (b + 1e-12)


def weakest_metric(ev: Evaluation) -> str | None:
    """The metric on which the learned operators found the most, relative to the scripted
    cells (largest ratio of the worst means; a metric where a learned case is worse first,
    then one where they found anything at all)."""
    best, key = None, None
    for k in METRICS:
        lw, sw = ev.worst_learned.get(k), ev.worst_scripted.get(k)
        if lw is None or sw is None:
            continue
        r = (_worse(k, lw.mean, sw.mean), not found_nothing(lw), _excess(k, lw, sw))
        if key is None or r > key:
            best, key = k, r
    return best


def _none_found(s: CellStats | None) -> str | None:
    """``"none: 0 in every cell"`` when no cell of the group found anything."""
    return "none: 0 in every cell" if found_nothing(s) else None


def _agent_name(scenario: str) -> str:
    return Path(scenario.split(":", 1)[1]).stem if scenario.startswith("agent:") else scenario


def _cell_name(s: CellStats) -> str:
    if not s.learned:
        return s.cell
    _, dev, sens = s.cell.rsplit("/", 2)
    return f"{_agent_name(s.scenario)} ({dev}, {sens})"


def _figure(plan: StressPlan, ev: Evaluation, metric: str, out: Path) -> Path | None:
    """The worst learned and the worst scripted episode of ``metric``, rerun with a trace, in
    :func:`haptic_gym.plots.plot_paper_figure`'s layout."""
    from haptic_gym.experiments import figure_columns
    from haptic_gym.plots import plot_paper_figure
    from haptic_gym.scenarios import run_scenario

    cols: dict[str, Any] = {}
    for kind, s in (("learned", ev.worst_learned[metric]), ("scripted", ev.worst_scripted[metric])):
        if s is None or not s.values:
            continue
        sign = 1.0 if METRICS[metric][0] == "higher" else -1.0
        seed = max(s.values, key=lambda k: sign * s.values[k])
        scen, dev, sens = s.cell.rsplit("/", 2)
        kw = {} if sens == "ideal" else {"sensing": sens}
        trace, _ = run_scenario(plan.target, scen, seed, dev, **kw)
        cols[f"{kind}: {_cell_name(s)}, seed {seed}"] = figure_columns(trace)
    if not cols:
        return None
    label = METRICS[metric][1]
    return plot_paper_figure(
        cols, out / "fig_worst.png", title=f"{plan.target}: the worst {label} found"
    )


def _worst_video(plan: StressPlan, ev: Evaluation, metric: str, out: Path) -> Path | None:
    """The worst learned episode of ``metric``, rerun with the MuJoCo scene rendered into
    ``<out>/worst.mp4`` (the ``video`` extra and an OpenGL context; checked before the run)."""
    from haptic_gym.scenarios import make_scenario_env, rollout
    from haptic_gym.video import EpisodeVideo

    s = ev.worst_learned.get(metric)
    if s is None or not s.values:
        return None
    sign = 1.0 if METRICS[metric][0] == "higher" else -1.0
    seed = max(s.values, key=lambda k: sign * s.values[k])
    scen, dev, sens = s.cell.rsplit("/", 2)
    path = out / "worst.mp4"
    path.unlink(missing_ok=True)  # EpisodeVideo writes a new file
    env, op = make_scenario_env(
        plan.target, scen, device=dev, sensing=sens, render_mode="rgb_array"
    )
    rollout(EpisodeVideo(env, str(path)), op, seed, progress=False, label=scen)  # closes it
    return path


def write_report(
    plan: StressPlan,
    trained: Mapping[str, Mapping[str, Any]],
    ev: Evaluation,
    out: Path,
    wall_s: float,
    figure: bool = True,
    calls: Sequence[Mapping[str, Any]] = (),
    video: bool = False,
) -> dict[str, Path]:
    """Write ``stress.md``, ``stress.html``, ``stress.json`` and ``fig_worst.png``.

    Args:
        plan: The plan.
        trained: :func:`~haptic_gym.studies.stress.train.train_population`'s result.
        ev: The evaluation.
        out: The run's folder.
        wall_s: The run's wall time (s).
        figure: Draw the worst episode's figure (reruns two episodes).
        calls: Every call of this run so far (``wall_s``, ``episodes_run``), this one last:
            a resumed run's report gives the first call's time too.
        video: Also render the worst learned episode of the weakest metric to
            ``worst.mp4`` (the ``video`` extra).

    Returns:
        ``{"md", "html", "json", "figure"?, "video"?}`` paths.
    """
    out = Path(out)
    weakest = weakest_metric(ev)
    rows = []
    for k, (_, label, unit, _) in METRICS.items():
        lw, sw = ev.worst_learned.get(k), ev.worst_scripted.get(k)
        rows.append(
            {
                "metric": k,
                "label": f"{label} ({unit})",
                "scripted_cell": _none_found(sw) or (sw.cell if sw else None),
                "scripted": _ci(k, sw),
                "learned_cell": _none_found(lw) or (_cell_name(lw) if lw else None),
                "learned": _ci(k, lw),
                "verdict": verdict(k, lw, sw),
                "weakest": k == weakest,
            }
        )
    paths: dict[str, Path] = {}
    if figure and weakest is not None:
        fig = _figure(plan, ev, weakest, out)
        if fig is not None:
            paths["figure"] = fig
    if video and weakest is not None:
        mp4 = _worst_video(plan, ev, weakest, out)
        if mp4 is not None:
            paths["video"] = mp4
    ok = {n: t for n, t in trained.items() if "error" not in t}
    bad = {n: t["error"] for n, t in trained.items() if "error" in t}
    cards = [t["card"] for t in ok.values()]
    lines = [
        f"# Stress test of `{plan.target}`",
        "",
        f"{len(ok)} learned operators ({', '.join(plan.emphases)} × motors "
        f"{', '.join(plan.motors)} × seeds {', '.join(map(str, plan.seeds))}), "
        f"{plan.members[0].steps if plan.members else 0} PPO env steps each, sensing "
        f"`{plan.sensing}`; evaluated on seeds {plan.eval_seeds[0]}–{plan.eval_seeds[-1]}, "
        "which no operator trained on, beside the reference suite's scripted cells on the same "
        f"motors. Budget {format_seconds(plan.budget_s)}, run {format_seconds(wall_s)} "
        f"({ev.n_run} episodes run, {ev.n_reused} reused)"
        + (
            f"; first call {format_seconds(calls[0]['wall_s'])} "
            f"({calls[0]['episodes_run']} episodes run), {len(calls)} calls in all."
            if len(calls) > 1
            else "."
        ),
        "",
        "Per metric: the worst cell mean against the PC, over its seeds, with the 95 % "
        "t-interval of the mean. **Bold** is the PC's weakest metric (where the learned "
        "operators found the most relative to the scripted cells).",
        "",
        "| metric | worst scripted cell | its mean [95 % CI] | worst learned operator | "
        "its mean [95 % CI] | learned vs scripted |",
        "|---|---|---:|---|---:|---|",
    ]
    for r in rows:
        name = f"**{r['label']}**" if r["weakest"] else r["label"]
        lines.append(
            f"| {name} | {r['scripted_cell'] or '–'} | {r['scripted']} | "
            f"{r['learned_cell'] or '–'} | {r['learned']} | {r['verdict']} |"
        )
    if not any(r["verdict"].startswith("worse") for r in rows):
        lines += ["", "The learned operators found nothing worse than the scripted cells."]
    lines += ["", "## The operators", "", "| operator | emphasis | motors | steps | train time |"]
    lines.append("|---|---|---|---:|---:|")
    by = {m.name: m for m in plan.members}
    for n, t in trained.items():
        m = by[n]
        if "error" in t:
            lines.append(f"| {n} | {m.emphasis} | {m.motors} | – | failed: {t['error']} |")
            continue
        cut = " (budget)" if t.get("stopped_at_deadline") else ""
        lines.append(
            f"| {n} | {m.emphasis} ({EMPHASES[m.emphasis].what}) | {m.motors} | "
            f"{t['steps']}{cut} | {format_seconds(t['wall_s'])} |"
        )
    if ev.builtins:
        pcs = sorted({k.split("|")[0] for row in ev.builtins.values() for k in row})
        lines += [
            "",
            "## The worst operators against every built-in PC",
            "",
            "Each metric's worst operator (against the target) replayed against the built-ins, "
            "on the same seeds: that metric's cell mean.",
            "",
            "| operator, metric | " + " | ".join(f"`{p}`" for p in pcs) + " |",
            "|---|" + "---:|" * len(pcs),
        ]
        for k in METRICS:
            lw = ev.worst_learned.get(k)
            if lw is None:
                continue
            row = ev.builtins.get(lw.cell, {})
            vals = [_show(k, row[f"{p}|{k}"].mean) if f"{p}|{k}" in row else "–" for p in pcs]
            head = f"{_cell_name(lw)}, {METRICS[k][1]} ({METRICS[k][2]})"
            lines.append(f"| {head} | " + " | ".join(vals) + " |")
    if "figure" in paths:
        lines += ["", f"![the worst episode]({paths['figure'].name})"]
    if "video" in paths:
        lines += ["", f"Video of the worst learned episode: [{paths['video'].name}]"
                  f"({paths['video'].name})."]  # fmt: skip
    if bad:
        lines += ["", "Operators whose training failed:"] + [f"- {n}: {e}" for n, e in bad.items()]
    lines += [
        "",
        "## Add them to a leaderboard run",
        "",
        "```bash",
        "haptic-gym leaderboard --agents " + ",".join(cards),
        "```",
        "",
        f"Plan `{plan.plan_id}` ({out / 'stress.json'}); evaluation suite "
        f"{out / 'stress-suite.json'}, results {ev.results}.",
    ]
    md = "\n".join(lines) + "\n"
    paths["md"] = out / "stress.md"
    paths["md"].write_text(md, encoding="utf-8")
    paths["html"] = out / "stress.html"
    paths["html"].write_text(_html(plan, md), encoding="utf-8")
    paths["json"] = out / "stress-report.json"
    paths["json"].write_text(
        json.dumps(
            {
                "plan": plan.to_dict(),
                "metrics": rows,
                "weakest": weakest,
                "operators": trained,
                "wall_time_s": wall_s,
                "episodes_run": ev.n_run,
                "episodes_reused": ev.n_reused,
            },
            indent=2,
            default=str,
        )
        + "\n",
        encoding="utf-8",
    )
    return paths


def _html(plan: StressPlan, md: str) -> str:
    """A self-contained page of the report: headings, paragraphs, tables, the figure."""
    body: list[str] = []
    table: list[list[str]] = []
    code = False

    def cells(line: str) -> list[str]:
        return [c.strip() for c in line.strip().strip("|").split("|")]

    def inline(s: str) -> str:
        s = html.escape(s)
        s = re.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", s)
        return re.sub(r"`(.+?)`", r"<code>\1</code>", s)

    def flush() -> None:
        if table:
            head, rest = table[0], table[2:]
            body.append(
                "<table><tr>"
                + "".join(f"<th>{inline(c)}</th>" for c in head)
                + "</tr>"
                + "".join(
                    "<tr>" + "".join(f"<td>{inline(c)}</td>" for c in r) + "</tr>" for r in rest
                )
                + "</table>"
            )
            table.clear()

    for line in md.splitlines():
        if line.startswith("```"):
            flush()
            body.append("</pre>" if code else "<pre>")
            code = not code
        elif code:
            body.append(html.escape(line))
        elif line.startswith("|"):
            table.append(cells(line))
        else:
            flush()
            if line.startswith("# "):
                body.append(f"<h1>{inline(line[2:])}</h1>")
            elif line.startswith("## "):
                body.append(f"<h2>{inline(line[3:])}</h2>")
            elif line.startswith("!["):
                src = line[line.index("(") + 1 : -1]
                body.append(f'<img src="{html.escape(src)}" alt="the worst episode">')
            elif line.startswith("- "):
                body.append(f"<li>{inline(line[2:])}</li>")
            elif line.strip():
                body.append(f"<p>{inline(line)}</p>")
    flush()
    style = (
        "body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}"
        "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #ccc;"
        "padding:3px 8px;font-size:13px}th{background:#f3f3f3}img{max-width:100%}"
    )
    return (
        f"<!doctype html><html><head><meta charset='utf-8'><title>stress: "
        f"{html.escape(plan.target)}</title><style>{style}</style></head><body>"
        + "\n".join(body)
        + "</body></html>\n"
    )
