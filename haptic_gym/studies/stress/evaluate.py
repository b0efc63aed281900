"""Score a stress run's operators on seeds they never trained on, beside the scripted cells.

The evaluation is a leaderboard run (:func:`haptic_gym.leaderboard.runner.run_leaderboard`)
over a suite written for it, ``<out>/stress-suite.json``: the reference suite's scripted cells
on the run's motor presets and its physics, and a cell ``agent:<card>`` per operator with the
evaluation seeds. Its results file ``<out>/eval/results.jsonl`` makes the evaluation resumable
like any leaderboard run. First the target and ``none`` (the gate's reference) play every cell;
then the worst operator of each metric plays every other built-in PC.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from haptic_gym.studies.stress.plan import METRICS, StressPlan, scripted_cells

__all__ = [
    "CellStats",
    "Evaluation",
    "cell_stats",
    "evaluate",
    "found_nothing",
    "stress_suite",
    "worst",
]

#: Name of the evaluation suite (its records are stored under it).
SUITE_NAME = "stress"
#: Confidence level of the intervals.
LEVEL = 0.95


def stress_suite(plan: StressPlan, cards: Mapping[str, str]) -> dict[str, Any]:
    """The evaluation suite's JSON: the reference suite's physics, scoring and tolerances, its
    scripted cells on ``plan.motors``, one agent cell per card (``{member name: card path}``).
    """
    from haptic_gym.leaderboard.suite import DEFAULT_SUITE, suite_path

    ref = json.loads(suite_path(DEFAULT_SUITE).read_text(encoding="utf-8"))
    by_name = {m.name: m for m in plan.members}
    agents = [
        {
            "scenario": f"agent:{cards[name]}",
            "device": by_name[name].motors,
            "duration_s": 2.0,
            "seeds": list(plan.eval_seeds),
        }
        for name in by_name
        if name in cards
    ]
    return {
        "suite": SUITE_NAME,
        "version": 1,
        "description": (
            f"haptic-gym stress {plan.target}: {DEFAULT_SUITE}'s scripted cells on "
            f"{', '.join(plan.motors)} and {len(agents)} learned operators on seeds "
            f"{plan.eval_seeds[0]}-{plan.eval_seeds[-1]} (never trained on)"
        ),
        "physics": ref.get("physics", {}),
        "sensing": [plan.sensing],
        "entries": scripted_cells(plan.motors) + agents,
        "scoring": ref.get("scoring", {}),
        "tolerances": ref.get("tolerances", {}),
        "quick": ref.get("quick", {}),
    }


@dataclass(frozen=True)
class CellStats:
    """One metric of one PC in one cell, over its seeds.

    Attributes:
        cell: ``scenario/device/sensing``.
        scenario: The scenario (``agent:<card>`` for a learned operator).
        mean: Mean over the finished episodes (the metric's own unit).
        lo: Lower end of the :data:`LEVEL` t-interval of the mean.
        hi: Upper end.
        n: Finished episodes.
        failed: Episodes that raised or diverged.
        values: ``{seed: value}``.
    """

    cell: str
    scenario: str
    mean: float
    lo: float
    hi: float
    n: int
    failed: int
    values: Mapping[int, float] = field(default_factory=dict)

    @property
    def learned(self) -> bool:
        """A learned operator's cell."""
        return self.scenario.startswith("agent:")


#: Where each metric's values can lie (the interval is cut there: a share is never below 0,
#: the true-energy minimum never above the 0 J it starts from).
DOMAIN: dict[str, tuple[float, float]] = {
    "violation_share": (0.0, 1.0),
    "inversion_share": (0.0, 1.0),
    "chatter_share": (0.0, 1.0),
    "energy_true_min": (-math.inf, 0.0),
    "force_rms_error": (0.0, math.inf),
}


def _interval(x: Sequence[float], metric: str) -> tuple[float, float, float]:
    """Mean and :data:`LEVEL` Student-t interval (``n = 1``: the point), cut to the metric's
    :data:`DOMAIN`."""
    a = np.asarray(x, dtype=float)
    m = float(a.mean())
    if len(a) < 2:
        return m, m, m
    from scipy.stats import t

    h = float(t.ppf(0.5 + LEVEL / 2, len(a) - 1) * a.std(ddof=1) / math.sqrt(len(a)))
    lo, hi = DOMAIN.get(metric, (-math.inf, math.inf))
    return m, max(m - h, lo), min(m + h, hi)


def cell_stats(
    records: Sequence[Mapping[str, Any]], controller: str, metric: str
) -> list[CellStats]:
    """:class:`CellStats` of ``metric`` for ``controller``, one per cell, in record order."""
    cells: dict[str, dict[str, Any]] = {}
    for r in records:
        if r.get("controller") != controller:
            continue
        cid = f"{r['scenario']}/{r['device']}/{r.get('sensing', 'ideal')}"
        c = cells.setdefault(cid, {"scenario": r["scenario"], "v": {}, "failed": 0})
        met = r.get("metrics") or {}
        v = met.get(metric)
        if r.get("error") or met.get("diverged") or v is None or not math.isfinite(v):
            c["failed"] += 1
        else:
            c["v"][int(r["seed"])] = float(v)
    out = []
    for cid, c in cells.items():
        if not c["v"]:
            out.append(CellStats(cid, c["scenario"], math.nan, math.nan, math.nan, 0, c["failed"]))
            continue
        m, lo, hi = _interval(list(c["v"].values()), metric)
        out.append(CellStats(cid, c["scenario"], m, lo, hi, len(c["v"]), c["failed"], c["v"]))
    return out


def worst(stats: Sequence[CellStats], metric: str) -> CellStats | None:
    """The cell with the worst mean of ``metric`` (:data:`METRICS` says which way is worse);
    of equal means, the one with the worse single episode."""
    ok = [s for s in stats if s.n]
    if not ok:
        return None
    sign = 1.0 if METRICS[metric][0] == "higher" else -1.0
    return max(ok, key=lambda s: (sign * s.mean, max(sign * v for v in s.values.values())))


def found_nothing(s: CellStats | None) -> bool:
    """A worst cell whose every episode has the best value a metric can take (0: no violation,
    no pulling, no chatter, no energy deficit): nothing was found, by anyone in that group."""
    return s is not None and s.n > 0 and all(v == 0.0 for v in s.values.values())


@dataclass
class Evaluation:
    """What the evaluation found.

    Attributes:
        records: Every record of the run (both passes).
        stats: ``{metric: [CellStats of the target]}``.
        worst_scripted: ``{metric: the worst scripted cell}``.
        worst_learned: ``{metric: the worst learned operator's cell}``.
        builtins: ``{operator cell: {pc: CellStats of its emphasis metric}}`` of the second
            pass (empty without it).
        n_run: Episodes run now.
        n_reused: Episodes taken from the results file.
        results: The results file.
    """

    records: list[dict[str, Any]]
    stats: dict[str, list[CellStats]]
    worst_scripted: dict[str, CellStats | None]
    worst_learned: dict[str, CellStats | None]
    builtins: dict[str, dict[str, CellStats]] = field(default_factory=dict)
    n_run: int = 0
    n_reused: int = 0
    results: Path | None = None


def evaluate(
    plan: StressPlan,
    cards: Mapping[str, str],
    out: Path,
    progress: bool = True,
    isolation: Any = None,
    backend: str = "local",
    address: str | None = None,
) -> Evaluation:
    """Run (or reuse) the evaluation episodes and find the worst cases.

    Args:
        plan: The plan.
        cards: ``{member name: card path}`` of the trained operators.
        out: The run's folder (``stress-suite.json`` and ``eval/`` go there).
        progress: Progress bars on stderr.
        isolation: How a plug-in target runs (:class:`~haptic_gym.passivity.isolation.
            IsolationSettings`; ``None``: behind the process boundary, as on the leaderboard).
        backend: ``"local"`` or ``"ray"`` (the leaderboard's backends).
        address: Ray cluster address.

    Raises:
        RuntimeError: when the evaluation cannot run (its suite is refused, another run holds
            its results file).
    """
    from haptic_gym.leaderboard.plan import reference_field
    from haptic_gym.leaderboard.runner import run_leaderboard
    from haptic_gym.leaderboard.suite import SuiteError, validate_suite

    data = stress_suite(plan, cards)
    path = Path(out) / "stress-suite.json"
    path.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    try:
        suite = validate_suite(data, source=str(path))
    except SuiteError as exc:
        raise RuntimeError(str(exc)) from None
    first = list(dict.fromkeys([plan.target, "none"]))
    common = dict(
        out=Path(out) / "eval",
        jobs=plan.jobs,
        progress=progress,
        isolation=isolation,
        backend=backend,
        address=address,
    )
    res = run_leaderboard(controllers=[plan.target], suite=suite, field=first, **common)
    records = list(res.records)
    n_run, n_reused = res.n_run, res.n_reused
    stats = {k: cell_stats(records, plan.target, k) for k in METRICS}
    ws = {k: worst([s for s in v if not s.learned], k) for k, v in stats.items()}
    wl = {k: worst([s for s in v if s.learned], k) for k, v in stats.items()}
    ev = Evaluation(records, stats, ws, wl, n_run=n_run, n_reused=n_reused)
    ev.results = res.results_path
    if plan.against_builtins:
        cells = list(dict.fromkeys(s.cell for s in wl.values() if s is not None))
        if cells:
            res2 = run_leaderboard(
                controllers=[plan.target],
                suite=suite,
                field=list(dict.fromkeys([*reference_field(), plan.target])),
                cells=cells,
                **common,
            )
            ev.n_run += res2.n_run
            ev.records = _merge(records, res2.records)
            for k, s in wl.items():
                if s is None:
                    continue
                row = ev.builtins.setdefault(s.cell, {})
                for pc in res2.controllers:
                    for cs in cell_stats(res2.records, pc, k):
                        if cs.cell == s.cell:
                            row[f"{pc}|{k}"] = cs
    return ev


def _merge(a: Sequence[dict[str, Any]], b: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    from haptic_gym.harness.store import record_key

    seen = {record_key(r): r for r in a}
    for r in b:
        seen.setdefault(record_key(r), r)
    return list(seen.values())
