"""Convergence study: does a physics setting give the numbers a refined simulation gives?

A number the benchmark publishes must not depend on the integrator. For every cell of a suite
(scenario × device setting, the suite's seeds and duration) and every controller, the study runs
the same episode under several physics settings (MuJoCo integrator × substeps per 0.2 ms tick)
and compares each scored metric's cell mean with a **reference** refined 4× with a converged
integrator (RK4, 4 substeps). A setting passes a metric in a cell when

    |value - reference| <= max(rel · |reference|, floor)

with the tolerances of :data:`TOLERANCES` (5 % relative, a small absolute floor per metric so
that values near zero are not held to a relative standard they cannot meet).

Some metrics of chattering controllers are not a smooth function of the physics at all: the
chatter at the torque limits is a switching, chaotic motion, and refining the reference itself
(RK4×4 → RK4×8) moves them by as much as the integrator does (``docs/env.md``). For those the
cell mean over seeds is the quantity that converges, and the study also reports whether a
setting agrees with the reference **within the seeds' noise**: ``|mean - mean_ref| <=
2·sqrt(se² + se_ref²)`` with ``se`` the standard error of a cell mean over its seeds (needs at
least two seeds). A setting passes a cell when every metric is within tolerance or within noise;
the table counts both. ``haptic-gym bench convergence`` prints it; ``tests/test_convergence.py``
runs a CI-sized subset; the default physics of :mod:`haptic_gym.loop` is the cheapest setting
that passes every cell of the default suite (``docs/env.md``, "Physics: the convergence study").

The episodes run on the run harness (:mod:`haptic_gym.harness`): each is an
:class:`~haptic_gym.harness.episode.Episode` with its setting as ``physics``, run by
:func:`~haptic_gym.harness.episode.run_one` in the spawn worker pool; no results file is kept.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from haptic_gym.harness.episode import Episode
from haptic_gym.harness.pool import iter_local
from haptic_gym.harness.run import progress_bar
from haptic_gym.harness.store import record_key

__all__ = [
    "LEGACY",
    "REFERENCE",
    "SETTINGS",
    "TOLERANCES",
    "PhysicsSetting",
    "compare",
    "convergence_markdown",
    "run_study",
    "summary",
    "verdict",
    "within_noise",
]


@dataclass(frozen=True)
class PhysicsSetting:
    """One physics setting: MuJoCo integrator and substeps per tick."""

    name: str
    integrator: str
    substeps: int

    @property
    def label(self) -> str:
        """``"RK4×1"``-style label."""
        return f"{self.integrator}×{self.substeps}"

    def env_kwargs(self) -> dict[str, Any]:
        """The ``HapticWall-v0`` keyword arguments of this setting."""
        return {"integrator": self.integrator, "substeps": self.substeps}


#: The ``suite`` field of the study's episode keys (with the setting: ``convergence:RK4x1``).
SUITE = "convergence"
#: The reference: RK4 refined 4× (0.05 ms physics step under the 0.2 ms held torque).
REFERENCE = PhysicsSetting("reference", "RK4", 4)
#: The first wave's default (semi-implicit Euler, 2 substeps), kept for comparison.
LEGACY = PhysicsSetting("legacy", "Euler", 2)
#: Settings the study compares with the reference by default.
SETTINGS: tuple[PhysicsSetting, ...] = (
    PhysicsSetting("default", "RK4", 1),
    PhysicsSetting("rk4x2", "RK4", 2),
    LEGACY,
)

#: Scored metric -> (relative tolerance, absolute floor in the metric's unit).
#: The floors are finer than the leaderboard's gate thresholds they guard (violation share
#: 0.1 %, pulling 1 % of contact ticks, a true-energy deficit of 10 % of ``none``'s, 0.2 mJ and
#: more in the suite's cells), and ``chatter_share``, which the score ranks by, is compared too.
TOLERANCES: dict[str, tuple[float, float]] = {
    "energy_true_min": (0.05, 0.05e-3),  # J
    "violation_share": (0.05, 0.0002),  # share of ticks
    "violation_impulse": (0.05, 1e-5),  # N·m·s
    "force_rms_error": (0.05, 0.1),  # N
    "inversion_share": (0.05, 0.002),  # share of contact ticks
    "contact_losses": (0.05, 1.0),  # count
    "chatter_share": (0.05, 0.002),  # share of ticks
}


def _episode(
    pc: str, cell: Mapping[str, Any], seed: int, s: PhysicsSetting, sensing: str
) -> Episode:
    """One episode of the study as a run-harness key; its physics setting names the ``suite``
    field (``convergence:RK4x4``), so the settings of one cell never share a key."""
    return Episode(
        f"{SUITE}:{s.integrator}x{s.substeps}",
        pc,
        cell["scenario"],
        cell["device"],
        int(seed),
        float(cell["duration_s"]),
        sensing,
    )


def _metrics(rec: Mapping[str, Any]) -> dict[str, Any]:
    """A record's metrics (``nan`` for a non-finite value), or ``{"error": message}``."""
    if rec.get("error") or rec.get("metrics") is None:
        return {"error": str(rec.get("error") or rec.get("skipped") or "no metrics")}
    return {k: math.nan if v is None else v for k, v in rec["metrics"].items()}


def run_study(
    cells: Sequence[Mapping[str, Any]],
    controllers: Sequence[str],
    settings: Sequence[PhysicsSetting] = SETTINGS,
    reference: PhysicsSetting = REFERENCE,
    sensing: str = "ideal",
    workers: int = 1,
    progress: bool = False,
) -> dict[str, Any]:
    """Run every cell × controller × seed under each setting and the reference.

    Args:
        cells: Suite entries (``scenario``, ``device``, ``duration_s``, ``seeds``).
        controllers: Controller names.
        settings: Settings compared with the reference.
        reference: The refined reference setting.
        sensing: Sensing preset of every run.
        workers: Processes (1 = in this process).
        progress: Show a progress bar.

    Returns:
        ``{"rows": [...], "settings": [...], "reference": label, "sensing": ...}``; one row per
        (cell, controller) with each setting's cell-mean metrics (``nan`` where an episode
        failed, with its ``errors``).
    """
    all_settings = [reference, *settings]
    todo = []
    for c in cells:
        for pc in controllers:
            for s in all_settings:
                for seed in c["seeds"]:
                    ep = _episode(pc, c, seed, s, sensing).to_dict()
                    todo.append(ep | {"physics": s.env_kwargs()})
    results: dict[tuple, dict] = {}
    bar = progress_bar(len(todo), 0, "episode", "convergence", enabled=progress)
    # workers=1 runs in this process (jobs=0), more in the harness's spawn worker pool
    for rec in iter_local(todo, None, workers if workers > 1 else 0):
        results[record_key(rec)] = _metrics(rec)
        if bar is not None:
            bar.update()
    if bar is not None:
        bar.close()
    rows = []
    for c in cells:
        for pc in controllers:
            row: dict[str, Any] = {
                "scenario": c["scenario"],
                "device": c["device"],
                "controller": pc,
                "values": {},
                "errors": [],
            }
            for s in all_settings:
                eps = [results[_episode(pc, c, seed, s, sensing).key()] for seed in c["seeds"]]
                vals, ses = {}, {}
                for metric in TOLERANCES:
                    xs = [
                        e.get(metric, math.nan)
                        for e in eps
                        if "error" not in e and not e.get("diverged")
                    ]
                    ok = len(xs) == len(eps)
                    vals[metric] = float(np.mean(xs)) if ok else math.nan
                    ses[metric] = (
                        float(np.std(xs, ddof=1) / math.sqrt(len(xs)))
                        if ok and len(xs) > 1
                        else math.nan
                    )
                row["values"][s.label] = vals
                row.setdefault("stderr", {})[s.label] = ses
                row["errors"] += [f"{s.label}: {e['error']}" for e in eps if "error" in e]
                row["errors"] += [f"{s.label}: diverged" for e in eps if e.get("diverged")]
            rows.append(row)
    return {
        "rows": rows,
        "settings": [s.label for s in settings],
        "reference": reference.label,
        "sensing": sensing,
    }


def compare(value: float, reference: float, metric: str) -> bool:
    """Whether ``value`` lies within :data:`TOLERANCES` of ``reference`` for ``metric``."""
    if not (math.isfinite(value) and math.isfinite(reference)):
        return False
    rel, floor = TOLERANCES[metric]
    return abs(value - reference) <= max(rel * abs(reference), floor)


def within_noise(value: float, reference: float, se: float, se_ref: float) -> bool:
    """Whether two cell means agree within twice their combined standard error."""
    if not all(math.isfinite(x) for x in (value, reference, se, se_ref)):
        return False
    return abs(value - reference) <= 2.0 * math.hypot(se, se_ref)


def verdict(row: Mapping[str, Any], label: str, ref: str, metric: str) -> str:
    """``"ok"`` (within tolerance), ``"noise"`` (within the seeds' noise only) or ``"fail"``."""
    v, r = row["values"][label][metric], row["values"][ref][metric]
    if compare(v, r, metric):
        return "ok"
    se = row.get("stderr", {})
    if within_noise(
        v, r, se.get(label, {}).get(metric, math.nan), se.get(ref, {}).get(metric, math.nan)
    ):
        return "noise"
    return "fail"


def summary(study: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """Per setting: cells passing each metric, all of them, and the worst deviation.

    Returns:
        ``{setting_label: {"cells": n, "passing": {metric: n}, "all": n_all_pass,
        "worst": {metric: (deviation_over_tolerance, row_label)}}}``.
    """
    ref = study["reference"]
    out: dict[str, dict[str, Any]] = {}
    for label in study["settings"]:
        passing = dict.fromkeys(TOLERANCES, 0)
        noise = dict.fromkeys(TOLERANCES, 0)
        worst: dict[str, tuple[float, str]] = {m: (0.0, "") for m in TOLERANCES}
        n_all = n_strict = 0
        failing = []
        for row in study["rows"]:
            v, r = row["values"][label], row["values"][ref]
            all_ok = strict = True
            for metric, (rel, floor) in TOLERANCES.items():
                vd = verdict(row, label, ref, metric)
                passing[metric] += vd == "ok"
                noise[metric] += vd == "noise"
                strict &= vd == "ok"
                all_ok &= vd != "fail"
                if math.isfinite(v[metric]) and math.isfinite(r[metric]):
                    dev = abs(v[metric] - r[metric]) / max(rel * abs(r[metric]), floor)
                else:
                    dev = math.inf
                if dev > worst[metric][0]:
                    worst[metric] = (dev, _row_label(row))
            n_all += all_ok
            n_strict += strict
            if not all_ok:
                failing.append(_row_label(row))
        out[label] = {
            "cells": len(study["rows"]),
            "passing": passing,
            "noise": noise,
            "all": n_all,
            "strict": n_strict,
            "worst": worst,
            "failing": failing,
        }
    return out


def _row_label(row: Mapping[str, Any]) -> str:
    return f"{row['scenario']}/{row['device']}/{row['controller']}"


def _fmt(metric: str, x: float) -> str:
    if not math.isfinite(x):
        return "nan"
    if metric == "energy_true_min":
        return f"{x * 1e3:.2f}"
    if metric == "violation_impulse":
        return f"{x * 1e3:.3f}"
    if metric in ("violation_share", "inversion_share", "chatter_share"):
        return f"{x:.4f}"
    if metric == "contact_losses":
        return f"{x:.1f}"
    return f"{x:.2f}"


#: Column heads with the units the table prints.
_HEADS = {
    "energy_true_min": "E_true min (mJ)",
    "violation_share": "viol. share",
    "violation_impulse": "viol. impulse (mN·m·s)",
    "force_rms_error": "force RMS err (N)",
    "inversion_share": "pull share",
    "contact_losses": "contact losses",
    "chatter_share": "chatter share",
}


def convergence_markdown(study: Mapping[str, Any], cells_table: bool = True) -> str:
    """The study as Markdown: the summary per setting, then (optionally) every cell.

    In the cell table each entry is ``reference / setting…``; a setting's value is marked ``~``
    where it is within the seeds' noise only and ``✗`` where it is outside both.
    """
    ref = study["reference"]
    settings: Iterable[str] = study["settings"]
    summ = summary(study)
    tol = ", ".join(
        f"{_HEADS[m]} {rel:.0%} or {_fmt(m, floor)}" for m, (rel, floor) in TOLERANCES.items()
    )
    lines = [
        f"Convergence against {ref} (sensing `{study['sensing']}`): a metric passes in a cell "
        f"when it is within max(relative, floor) of the reference ({tol}), or else within the "
        "seeds' noise (2 combined standard errors of the cell means).",
        "",
        "| setting | cells passing (strict) | "
        + " | ".join(_HEADS[m] for m in TOLERANCES)
        + " | failing cells |",
        "|---|---:|" + "---:|" * len(TOLERANCES) + "---|",
    ]
    for label in settings:
        s = summ[label]
        n = s["cells"]
        cells = [
            f"{s['passing'][m]}+{s['noise'][m]}/{n} (worst {s['worst'][m][0]:.2g}×)"
            for m in TOLERANCES
        ]
        fails = ", ".join(s["failing"][:6]) + (" …" if len(s["failing"]) > 6 else "")
        lines.append(
            f"| {label} | {s['all']}/{n} ({s['strict']}) | "
            + " | ".join(cells)
            + f" | {fails or '—'} |"
        )
    lines.append("")
    lines.append(
        "Each metric: cells within tolerance + cells within the seeds' noise only, and the worst "
        "deviation as a multiple of the tolerance (≤ 1× is within tolerance)."
    )
    if cells_table:
        order = [ref, *settings]
        lines += [
            "",
            "| scenario | device | controller | "
            + " | ".join(f"{_HEADS[m]}: {' / '.join(order)}" for m in TOLERANCES)
            + " |",
            "|---|---|---|" + "---|" * len(TOLERANCES),
        ]
        for row in study["rows"]:
            r = row["values"][ref]
            cells = []
            for m in TOLERANCES:
                parts = [_fmt(m, r[m])]
                for label in settings:
                    v = row["values"][label][m]
                    vd = verdict(row, label, ref, m)
                    mark = {"ok": "", "noise": " ~", "fail": " ✗"}[vd]
                    parts.append(_fmt(m, v) + mark)
                cells.append(" / ".join(parts))
            err = f" ({'; '.join(row['errors'])})" if row["errors"] else ""
            lines.append(
                f"| {row['scenario']} | {row['device']} | {row['controller']}{err} | "
                + " | ".join(cells)
                + " |"
            )
    return "\n".join(lines)
