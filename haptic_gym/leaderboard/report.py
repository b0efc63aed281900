"""Leaderboard reports: a README-ready Markdown table, CSV, JSON, figures and the HTML page.

Files written to the output folder by :func:`write_reports`:

* ``leaderboard.md``: the ranking table and its rule, the gate failures, the probability of
  improvement between every pair, the score per cell, broken entries; its header names the
  suite, the code (git commit), Python, platform and library versions, and opens with a
  warning when the versions are not the lock's (:mod:`haptic_gym.provenance`);
* ``leaderboard.csv``: one row per (controller, cell or ``ALL``, metric): mean, CI low, CI high,
  number of seeds;
* ``leaderboard.json``: everything, machine-readable (``null`` for undefined numbers), with
  ``results_file``: the SHA-256 of ``results.jsonl`` as scored (:func:`results_header`), which
  ``leaderboard verify`` checks the file against (``leaderboard.md`` names it too);
* ``leaderboard.html``: the self-contained results page (:mod:`.page`);
* the figures of :mod:`.figures` (``fig_*.png``).
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from haptic_gym.leaderboard.report_text import (
    agent_cells,
    cell_labels,
    field_text,
    fmt_number,
    header_line,
    lock_note,
    problems_markdown,
    quick_note,
    ranking_text,
    table_head,
    table_rows,
)
from haptic_gym.leaderboard.scoring import FAILURE_SHARE, Scores, Stat


def markdown_table(scores: Scores) -> str:
    """The ranking as a Markdown table (order: :func:`ranking_text`)."""
    head = table_head()
    lines = [
        "| " + " | ".join(head) + " |",
        "|" + "|".join(["---:", ":---", ":---"] + ["---:"] * (len(head) - 3)) + "|",
    ]
    for cells in table_rows(scores):
        cells = [cells[0], f"`{cells[1]}`", *cells[2:]]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def gate_markdown(scores: Scores) -> str:
    """Every gate failure, grouped by controller and check ('' if none)."""
    out = []
    for row in scores.ranking:
        per: dict[str, list[str]] = {}
        for g in row["gate"]:
            if g.get("because"):
                v = f"failed with {g['because']}: the wall was not rendered"
            else:
                v = "no number" if not math.isfinite(g["value"]) else fmt_number(g["value"])
            per.setdefault(g["check"], []).append(f"`{g['cell']}` ({v})")
        for check, where in per.items():
            out.append(f"- `{row['controller']}` {check}: " + ", ".join(where))
    return "\n".join(out)


def poi_markdown(scores: Scores) -> str:
    """``P(row > column)`` for every pair, rows and columns in ranking order."""
    names = [r["controller"] for r in scores.ranking]
    lines = [
        "| P(row > column) | " + " | ".join(f"`{c}`" for c in names) + " |",
        "|:---|" + "---:|" * len(names),
    ]
    for a in names:
        vals = [scores.poi.get(a, {}).get(b, math.nan) for b in names]
        lines.append(f"| `{a}` | " + " | ".join(f"{v:.2f}" for v in vals) + " |")
    return "\n".join(lines)


def cells_markdown(scores: Scores) -> str:
    """Score per controller (rows, ranking order) and cell (columns), mean across seeds."""
    labels = cell_labels(scores)
    lines = [
        "| controller | " + " | ".join(f"`{x}`" for x in labels) + " |",
        "|:---|" + "---:|" * len(labels),
    ]
    for row in scores.ranking:
        c = row["controller"]
        vals = [scores.cells.get(c, {}).get(x, {}).get("score") for x in labels]
        lines.append(f"| `{c}` | " + " | ".join(f"{v.mean:.2f}" if v else "–" for v in vals) + " |")
    return "\n".join(lines)


def markdown_report(
    scores: Scores, entry_errors: Mapping[str, str] | None = None, run: Mapping | None = None
) -> str:
    """The full ``leaderboard.md``."""
    parts = [f"# Leaderboard: {scores.suite['suite']}", ""]
    if lock_note(scores):
        parts += [f"> {lock_note(scores)}", ""]
    if quick_note(scores):
        parts += [f"> {quick_note(scores)}", ""]
    parts += [header_line(scores), "", field_text(scores), "", markdown_table(scores), ""]
    parts += [ranking_text(scores)]
    gate = gate_markdown(scores)
    if gate:
        parts += ["", "## Gate failures (cell, value)", "", gate]
    parts += [
        "",
        "## Probability of improvement",
        "",
        "P(row > column): the chance that the row's controller scores above the column's on "
        "a random seed of a random cell (0.5: no difference).",
        "",
        poi_markdown(scores),
        "",
        "## Score per cell",
        "",
        cells_markdown(scores),
    ]
    agents = agent_cells(scores)
    if agents:
        parts += ["", "## Agent cells: whom each operator was trained against", "", *agents]
    probs = problems_markdown(scores, entry_errors)
    if probs:
        parts += ["", "## Broken entries", "", probs]
    if run:
        parts += ["", "## Run", ""]
        parts += [f"- {k}: {v}" for k, v in run.items()]
    return "\n".join(parts) + "\n"


def _jnum(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def scores_json(
    scores: Scores, entry_errors: Mapping[str, str] | None = None, run: Mapping | None = None
) -> dict[str, Any]:
    """Plain-JSON form of everything (``None`` for undefined numbers)."""

    def row(r: Mapping[str, Any]) -> dict[str, Any]:
        return {
            "rank": r["rank"],
            "controller": r["controller"],
            "tied": r["tied"],
            "in_field": r.get("in_field", True),
            "in_process": r.get("in_process", False),
            "score": r["score"].to_dict(),
            "n_gate": r["n_gate"],
            "gate": [g | {"value": _jnum(g["value"]), "max": _jnum(g["max"])} for g in r["gate"]],
            "failure_share": r["failure_share"],
            "episodes": r["episodes"],
            "failed": r["failed"],
            "diverged": r["diverged"],
            "metrics": {m: s.to_dict() for m, s in sorted(r["metrics"].items())},
        }

    return {
        "suite": scores.suite,
        "versions": scores.versions,
        "environment": scores.environment,
        "rule": scores.rule,
        "field": list(scores.reference_field),
        "field_note": field_text(scores),
        "quick": bool(quick_note(scores)),
        "quick_note": quick_note(scores),
        "caption": ranking_text(scores),
        "ranking": [row(r) for r in scores.ranking],
        "poi": scores.poi,
        "episode_scores": scores.episode_scores,
        "cells": {
            c: {cell: {m: s.to_dict() for m, s in sorted(ms.items())} for cell, ms in d.items()}
            for c, d in scores.cells.items()
        },
        "errors": scores.errors,
        "controller_errors": scores.controller_errors,
        "entry_errors": dict(entry_errors or {}),
        "run": dict(run or {}),
    }


def write_csv(scores: Scores, path: str | Path) -> None:
    """Long-format CSV: controller, rank, cell, scenario, device, metric, mean, low, high, n.

    Per controller the ``ALL`` rows hold ``score`` (the IQM and its interval), ``gate_failures``
    and ``failure_share``, then the overall metrics; then every cell's metrics and ``score``.
    """
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(
            ["controller", "rank", "cell", "scenario", "device", "metric", "mean", "ci_low",
             "ci_high", "n"]
        )  # fmt: skip

        def put(c: str, rank: int, cell: str, m: str, s: Stat) -> None:
            sc, _, dev = cell.partition("/")
            dev = dev.split("/")[0]  # scenario/device[/sensing]: the cell column keeps it
            vals = [repr(x) if math.isfinite(x) else "" for x in (s.mean, s.low, s.high)]
            w.writerow([c, rank, cell, sc if dev else "", dev, m, *vals, s.n])

        nan = math.nan
        for r in scores.ranking:
            c, k, n = r["controller"], r["rank"], r["episodes"]
            put(c, k, "ALL", "score", r["score"])
            put(c, k, "ALL", "gate_failures", Stat(float(r["n_gate"]), nan, nan, n))
            put(c, k, "ALL", FAILURE_SHARE, Stat(r["failure_share"], nan, nan, n))
            for m, s in sorted(r["metrics"].items()):
                put(c, k, "ALL", m, s)
            for cell, ms in scores.cells.get(c, {}).items():
                for m, s in sorted(ms.items()):
                    put(c, k, cell, m, s)


def results_header(out: str | Path) -> dict[str, Any] | None:
    """The digest of ``out/results.jsonl`` (:func:`haptic_gym.harness.store.file_digest`) the
    report header records, ``None`` when the folder holds no results file."""
    from haptic_gym.harness.store import RESULTS_FILE, file_digest

    path = Path(out) / RESULTS_FILE
    return file_digest(path) if path.is_file() else None


def write_reports(
    scores: Scores,
    out: str | Path,
    entry_errors: Mapping[str, str] | None = None,
    run: Mapping | None = None,
    figures: bool = True,
) -> dict[str, Path]:
    """Write ``leaderboard.{md,csv,json,html}`` and the figures to ``out``.

    Args:
        scores: What to report.
        out: Output folder (created).
        entry_errors: Suite entries that could not be run, with the reason.
        run: Facts about the run (episodes run, reused, wall time...).
        figures: Draw the PNG figures (the page then embeds them; without, it has none).

    Returns:
        ``{"md"|"csv"|"json"|"html"|"fig_…": path}``.
    """
    from haptic_gym.leaderboard.figures import FIGURES
    from haptic_gym.leaderboard.page import html_page

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "md": out / "leaderboard.md",
        "csv": out / "leaderboard.csv",
        "json": out / "leaderboard.json",
    }
    digest = results_header(out)
    md = markdown_report(scores, entry_errors, run)
    data = scores_json(scores, entry_errors, run)
    if digest is not None:  # the file as scored: `leaderboard verify` checks it against this
        md = (
            md.rstrip("\n") + f"\n\nResults file `{digest['file']}`: SHA-256 "
            f"`{digest['sha256']}` ({digest['lines']} lines, {digest['bytes']} bytes).\n"
        )
        data["results_file"] = digest
    paths["md"].write_text(md, encoding="utf-8")
    write_csv(scores, paths["csv"])
    paths["json"].write_text(json.dumps(data, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    figs: dict[str, Path] = {}
    if figures and scores.ranking:
        for key, (fname, _, draw) in FIGURES.items():
            figs[key] = out / fname
            draw(scores, figs[key])
    paths["html"] = out / "leaderboard.html"
    paths["html"].write_text(html_page(scores, entry_errors, run, figs), encoding="utf-8")
    return paths | figs
