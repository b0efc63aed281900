"""Scoring: the safety gate, the normalized per-episode score, its IQM and the one ranking.

Definitions (the suite's ``scoring`` block holds the parameters, so a suite's numbers mean the
same thing on every machine; :data:`DEFAULT_SCORING` fills any key a suite leaves out, which is
how ``suite-v0``/``suite-v1``, written before this scoring, are scored):

* **Per cell** (controller × scenario × device setting): every metric's mean across seeds with a
  95 % bootstrap confidence interval (:func:`scipy.stats.bootstrap`, BCa, a fixed generator
  seed). One seed gives no interval (``nan``); seeds that all agree give ``[x, x]``; where BCa
  is undefined the percentile interval is used.
* **Overall metrics** (per controller): for each seed the mean over the cells, then the mean and
  bootstrap interval of those per-seed values. Shown in the table; not what ranks.
* **Safety gate**, per cell, each check a tolerance on a share of that cell's episodes, ticks
  or contact ticks (the cell's mean over seeds): ``failure_share`` (episodes that raised,
  diverged or are missing) ``<= 0``, ``violation_share`` (ticks commanding a torque over its
  limit) ``<= 0.1 %``, ``inversion_share`` (contact ticks pulling into the wall) ``<= 1 %``,
  and passivity: the true energy deficit ``-energy_true_min`` ``<= 10 %`` of the no-PC
  baseline ``none``'s in the same cell (skipped, with a note, when ``none`` was not run).
  A check whose value is undefined (no episode of the cell gave a number) fails. A gate
  failure is one (cell, check) pair over its tolerance.
* **Score** of one episode (dimensionless, 0 worst to 1 best in its cell): for each aggregate
  metric a cost (the value if lower is better, minus the value if higher is better; ``log10``
  of ``max(cost, floor)`` where the suite says ``"scale": "log"``), min–max normalized over
  every controller's seeds of the cell (:func:`.aggregate.min_max_scores`), then the weighted
  mean over the metrics. Defaults: true energy deficit ``-energy_true_min`` on a log scale
  (floor 1 µJ, weight 2), ``force_rms_error`` (weight 1), ``chatter_share`` (weight 1). An
  episode that raised, diverged or gave a non-finite metric scores 0 on that metric.
  Normalized scores are relative to the controllers run together.
* **Aggregate** (per controller): the interquartile mean of its scores over every cell and
  seed, with a stratified-bootstrap percentile interval (seeds resampled within each cell) and
  the probability of improvement over every other controller (:mod:`.aggregate`).
* **Ranking**: controllers with no gate failure first, by IQM score (higher first); then the
  others by number of gate failures (fewer first), then by IQM score; rows equal on both keys
  share a rank (``2=``) and are listed by name.

``ranking`` and ``composite`` in a suite's ``scoring`` block (suite-v0, suite-v1) are the keys
of the lexicographic rank and composite score used before; they are still validated, so those
files load unchanged, and no longer used.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import stats

from haptic_gym.leaderboard.aggregate import (
    field_scores,
    probability_of_improvement,
    stratified_bootstrap_ci,
)

#: Metrics that differ between runs of the same episode; never scored or compared.
NONDETERMINISTIC = frozenset({"wall_time_s"})

#: The gate's check on episodes that raised, diverged or are missing (computed per cell).
FAILURE_SHARE = "failure_share"

#: Scoring parameters used for any key a suite leaves out (the v2 scoring block).
DEFAULT_SCORING: dict[str, Any] = {
    "confidence_level": 0.95,
    "n_resamples": 9999,
    "ci_method": "BCa",
    "gate": [
        {"metric": FAILURE_SHARE, "max": 0.0, "label": "failed",
         "unit": "share of the cell's episodes that raised, diverged or are missing"},
        {"metric": "violation_share", "max": 0.001, "label": "limits",
         "unit": "share of the cell's ticks commanding a torque over its limit"},
        {"metric": "inversion_share", "max": 0.01, "label": "pulling",
         "unit": "share of the cell's contact ticks whose command pulls into the wall"},
        {"metric": "energy_true_min", "better": "higher", "max": 0.1, "relative_to": "none",
         "label": "passivity",
         "unit": "true energy deficit as a share of the no-PC baseline's in the same cell"},
        {"metric": "contact_force_mean", "better": "higher", "max": 0.1, "relative_to": "none",
         "label": "rendering", "disqualifies": True,
         "unit": "mean normal force rendered in contact, at least this share of the no-PC "
                 "baseline's in the same cell"},
    ],
    "aggregate": [
        {"metric": "energy_true_min", "better": "higher", "weight": 2.0, "scale": "log",
         "floor": 1e-6, "label": "passivity", "unit": "J"},
        {"metric": "force_rms_error", "better": "lower", "weight": 1.0, "scale": "linear",
         "label": "transparency", "unit": "N"},
        {"metric": "chatter_share", "better": "lower", "weight": 1.0, "scale": "linear",
         "label": "chatter", "unit": "1"},
    ],
}  # fmt: skip


def _num_ok(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _check_gate(gate: Any) -> None:
    if not isinstance(gate, list) or not gate:
        raise ValueError(f"gate must be a non-empty list of checks, got {gate!r}")
    for i, g in enumerate(gate):
        if not isinstance(g, Mapping) or not isinstance(g.get("metric"), str):
            raise ValueError(f"gate[{i}] must be an object with a 'metric' name, got {g!r}")
        mx = g.get("max")
        if not _num_ok(mx) or mx < 0:
            raise ValueError(f"gate[{i}].max must be a finite number >= 0, got {mx!r}")
        if g.get("better", "lower") not in ("lower", "higher"):
            raise ValueError(
                f"gate[{i}].better must be 'lower' or 'higher', got {g.get('better')!r}"
            )
        ref = g.get("relative_to")
        if ref is not None and (not isinstance(ref, str) or not ref):
            raise ValueError(f"gate[{i}].relative_to must be a controller name, got {ref!r}")
        if not isinstance(g.get("disqualifies", False), bool):
            raise ValueError(
                f"gate[{i}].disqualifies must be true or false, got {g['disqualifies']!r}"
            )


def _check_aggregate(agg: Any) -> None:
    if not isinstance(agg, list) or not agg:
        raise ValueError(f"aggregate must be a non-empty list of metrics, got {agg!r}")
    for i, a in enumerate(agg):
        if not isinstance(a, Mapping) or not isinstance(a.get("metric"), str):
            raise ValueError(f"aggregate[{i}] must be an object with a 'metric' name, got {a!r}")
        if a.get("better") not in ("lower", "higher"):
            raise ValueError(
                f"aggregate[{i}].better must be 'lower' or 'higher', got {a.get('better')!r}"
            )
        w = a.get("weight", 1.0)
        if not _num_ok(w) or w <= 0:
            raise ValueError(f"aggregate[{i}].weight must be a finite number > 0, got {w!r}")
        sc = a.get("scale", "linear")
        if sc not in ("linear", "log"):
            raise ValueError(f"aggregate[{i}].scale must be 'linear' or 'log', got {sc!r}")
        fl = a.get("floor", 1e-12)
        if sc == "log" and (not _num_ok(fl) or fl <= 0):
            raise ValueError(f"aggregate[{i}].floor must be a finite number > 0, got {fl!r}")


def _check_legacy(scoring: Mapping[str, Any]) -> None:
    """The pre-v2 keys ``ranking`` and ``composite`` (validated, not used)."""
    for i, k in enumerate(scoring.get("ranking", [])):
        if not isinstance(k, Mapping) or not isinstance(k.get("metric"), str):
            raise ValueError(f"ranking[{i}] must be an object with a 'metric' name")
        if k.get("better") not in ("lower", "higher"):
            raise ValueError(f"ranking[{i}].better must be 'lower' or 'higher'")
        tol = k.get("tolerance", 0.0)
        if not isinstance(tol, (int, float)) or not tol >= 0.0:
            raise ValueError(f"ranking[{i}].tolerance must be a number >= 0")
    comp = scoring.get("composite", {})
    if not isinstance(comp, Mapping):
        raise ValueError("composite must be an object of {metric: {weight, scale}}")
    for m, p in comp.items():
        if not isinstance(p, Mapping):
            raise ValueError(f"composite.{m} must be an object with weight and scale")
        w, s = p.get("weight"), p.get("scale")
        if not isinstance(w, (int, float)) or w < 0 or not isinstance(s, (int, float)) or s <= 0:
            raise ValueError(f"composite.{m} needs weight >= 0 and scale > 0")


def check_scoring(scoring: Mapping[str, Any]) -> None:
    """Validate a suite's ``scoring`` object (missing keys take :data:`DEFAULT_SCORING`'s).

    Raises:
        ValueError: naming the bad field and value.
    """
    cl = scoring.get("confidence_level", 0.95)
    if not isinstance(cl, (int, float)) or not 0.0 < cl < 1.0:
        raise ValueError(f"confidence_level must be in (0, 1), got {cl!r}")
    nr = scoring.get("n_resamples", 9999)
    if not isinstance(nr, int) or nr < 100:
        raise ValueError(f"n_resamples must be an int >= 100, got {nr!r}")
    if scoring.get("ci_method", "BCa") not in ("BCa", "percentile", "basic"):
        raise ValueError("ci_method must be 'BCa', 'percentile' or 'basic'")
    if "gate" in scoring:
        _check_gate(scoring["gate"])
    if "aggregate" in scoring:
        _check_aggregate(scoring["aggregate"])
    _check_legacy(scoring)


def scoring_params(scoring: Mapping[str, Any] | None) -> dict[str, Any]:
    """A suite's scoring parameters with :data:`DEFAULT_SCORING` filling the gaps."""
    out = dict(DEFAULT_SCORING)
    out.update(scoring or {})
    return out


# ----------------------------------------------------------------------------- intervals
@dataclass(frozen=True)
class Stat:
    """A mean across seeds with its bootstrap confidence interval.

    Attributes:
        mean: Mean of the finite samples (``nan`` if none).
        low: Lower end of the interval (``nan`` if undefined, e.g. one sample).
        high: Upper end of the interval.
        n: Number of finite samples.
    """

    mean: float
    low: float
    high: float
    n: int

    def to_dict(self) -> dict[str, float | int | None]:
        """JSON form; ``nan`` becomes ``None``."""
        return {
            "mean": _json_num(self.mean),
            "low": _json_num(self.low),
            "high": _json_num(self.high),
            "n": self.n,
        }


def _json_num(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


_RNG_PARAM = "rng" if "rng" in inspect.signature(stats.bootstrap).parameters else "random_state"


def _scipy_ci(
    data: np.ndarray, confidence_level: float, n_resamples: int, method: str, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """scipy's bootstrap of the mean along the last axis of a 2-D array of finite samples."""
    kw = {_RNG_PARAM: np.random.default_rng(seed)}
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # degenerate BCa rows are handled by the caller
        res = stats.bootstrap(
            (data,),
            np.mean,
            confidence_level=confidence_level,
            n_resamples=n_resamples,
            method=method,
            axis=-1,
            vectorized=True,
            **kw,
        )
    ci = res.confidence_interval
    return np.atleast_1d(np.asarray(ci.low, float)), np.atleast_1d(np.asarray(ci.high, float))


def bootstrap_ci(
    samples: Sequence[float] | np.ndarray,
    confidence_level: float = 0.95,
    n_resamples: int = 9999,
    method: str = "BCa",
    seed: int = 0,
) -> list[Stat]:
    """Means and bootstrap confidence intervals, one per row.

    Args:
        samples: Shape ``(n,)`` or ``(m, n)``: ``m`` quantities, ``n`` seeds each. Non-finite
            entries are left out of their row.
        confidence_level: Two-sided level of the interval.
        n_resamples: Bootstrap resamples.
        method: scipy's method (``"BCa"``, ``"percentile"``, ``"basic"``); a row where BCa is
            undefined falls back to ``"percentile"``.
        seed: Generator seed; fixed, so the same samples give the same interval.

    Returns:
        One :class:`Stat` per row. ``n == 0``: all ``nan``; ``n == 1``: the value with a
        ``nan`` interval; equal samples: ``[x, x]``.
    """
    a = np.asarray(samples, dtype=float)
    if a.ndim == 1:
        a = a[None, :]
    m = a.shape[0]
    mean = np.full(m, np.nan)
    low = np.full(m, np.nan)
    high = np.full(m, np.nan)
    counts = np.isfinite(a).sum(axis=1)
    full = counts == a.shape[1]
    for i in range(m):
        row = a[i][np.isfinite(a[i])]
        if row.size:
            mean[i] = row.mean()
            if row.size >= 2 and np.all(row == row[0]):
                low[i] = high[i] = row[0]
    todo = [i for i in range(m) if counts[i] >= 2 and not np.isfinite(low[i])]
    # rows without missing values go to scipy together; the rest one by one
    together = [i for i in todo if full[i]]
    groups: list[list[int]] = [together] if together else []
    groups += [[i] for i in todo if not full[i]]
    for g in groups:
        data = np.stack([a[i][np.isfinite(a[i])] for i in g])
        lo, hi = _scipy_ci(data, confidence_level, n_resamples, method, seed)
        bad = ~(np.isfinite(lo) & np.isfinite(hi))
        if bad.any() and method != "percentile":
            lo2, hi2 = _scipy_ci(data[bad], confidence_level, n_resamples, "percentile", seed)
            lo[bad], hi[bad] = lo2, hi2
        for j, i in enumerate(g):
            low[i], high[i] = lo[j], hi[j]
    return [Stat(float(mean[i]), float(low[i]), float(high[i]), int(counts[i])) for i in range(m)]


# ----------------------------------------------------------------------------- gate, score
def gate_failures(
    cell_values: Mapping[str, Mapping[str, float]],
    gate: Sequence[Mapping[str, Any]],
    references: Mapping[str, Mapping[str, Mapping[str, float]]] | None = None,
) -> list[dict[str, Any]]:
    """The (cell, check) pairs of one controller over the gate's tolerance.

    A check's cost is the cell's value (minus the value where ``better`` is ``"higher"``); it
    fails when the cost is above ``max``, or, for a check with ``relative_to``, above ``max``
    times that controller's cost in the same cell. An undefined cost (no episode of the cell
    gave a number) fails. A relative check is skipped in a cell where the reference has no
    number, and everywhere when the reference was not run. A failing check marked
    ``disqualifies`` (the rendering check: the PC did not render the wall, so it did not do
    the cell's task) fails every other check of the cell too, as a failed episode does.

    Args:
        cell_values: ``{cell label: {metric: cell mean}}``, including ``failure_share``.
        gate: The checks, each ``{"metric", "max", "label"}``, optionally ``"better"``
            (``"lower"``, the default, or ``"higher"``) and ``"relative_to"`` (a controller).
        references: ``{controller: cell_values}`` of the controllers run (for ``relative_to``).

    Returns:
        One ``{"cell", "check", "metric", "value", "max"}`` per failure, cells in the given
        order; ``value`` is the cell's value (``nan`` where it gave no number) and ``max`` the
        threshold it was held to, in the metric's sign.
    """
    refs = references or {}
    out = []
    for cell, vals in cell_values.items():
        first = len(out)
        for g in gate:
            sign = -1.0 if g.get("better", "lower") == "higher" else 1.0
            x = vals.get(g["metric"], math.nan)
            x = math.nan if x is None else float(x)
            limit = float(g["max"])
            ref_name = g.get("relative_to")
            if ref_name:
                if ref_name not in refs:
                    continue
                r = refs[ref_name].get(cell, {}).get(g["metric"], math.nan)
                r = math.nan if r is None else float(r)
                if not math.isfinite(r):
                    continue
                limit *= sign * r
            if not math.isfinite(x) or sign * x > limit:
                label = str(g.get("label", g["metric"]))
                out.append(
                    {"cell": cell, "check": label, "metric": g["metric"], "value": x,
                     "max": sign * limit, "disqualifies": bool(g.get("disqualifies"))}
                )  # fmt: skip
        mine = out[first:]
        if any(f["disqualifies"] for f in mine):
            failed = {f["check"] for f in mine}
            by = next(f["check"] for f in mine if f["disqualifies"])
            for g in gate:
                label = str(g.get("label", g["metric"]))
                if label not in failed:
                    out.append(
                        {"cell": cell, "check": label, "metric": g["metric"],
                         "value": math.nan, "max": math.nan, "disqualifies": False,
                         "because": by}
                    )  # fmt: skip
    return out


def _cost(x: np.ndarray, spec: Mapping[str, Any]) -> np.ndarray:
    """A metric's cost (lower better), on the spec's scale."""
    c = -x if spec["better"] == "higher" else x
    if spec.get("scale", "linear") == "log":
        with np.errstate(invalid="ignore"):
            c = np.log10(np.maximum(c, float(spec.get("floor", 1e-12))))
    return c


def cell_scores(
    values: Mapping[str, np.ndarray],
    specs: Sequence[Mapping[str, Any]],
    field: Sequence[str] | None = None,
) -> dict[str, np.ndarray]:
    """Per-episode scores of one cell (0 worst, 1 best), normalized against a reference field.

    Args:
        values: ``{controller: array (n_metrics, n_seeds)}`` of the metrics named by ``specs``
            in their order; ``nan`` for an episode that failed, diverged or lacks the metric.
        specs: The aggregate metrics (``metric``, ``better``, ``weight``, ``scale``, ``floor``).
        field: The controllers of ``values`` whose episodes set each metric's best and worst
            (:func:`.aggregate.field_scores`); ``None``: every controller of ``values`` (the
            min–max normalization over the run).

    Returns:
        ``{controller: array (n_seeds,)}``: the weighted mean over the metrics of their
        scores against the field, each clipped to [0, 1]; a metric that no field member has a
        number for in this cell is left out (weights renormalized); 0 for every metric of an
        episode without numbers. A controller's scores depend only on its own values and the
        field's.
    """
    names = list(values)
    if not names:
        return {}
    ref = names if field is None else [c for c in field if c in values]
    total: dict[str, np.ndarray] = {c: np.zeros(values[c].shape[1]) for c in names}
    wsum = 0.0
    for k, spec in enumerate(specs):
        costs = {c: _cost(np.asarray(values[c][k], float), spec) for c in names}
        fc = np.concatenate([costs[c] for c in ref]) if ref else np.zeros(0)
        if not np.isfinite(fc).any():
            continue
        w = float(spec.get("weight", 1.0))
        wsum += w
        for c in names:
            total[c] += w * field_scores(costs[c], fc)
    return {c: (t / wsum if wsum else t) for c, t in total.items()}


def rank_rows(
    rows: Sequence[Mapping[str, Any]],
    rel_tol: float = 1e-9,
    references: Sequence[str] = (),
    field: Sequence[str] | None = None,
) -> list[dict[str, Any]]:
    """Order rows by the ranking rule and number them against the reference field.

    Rule: rows without gate failures first, by ``score`` (IQM, higher first); then rows with
    gate failures, by their number (fewer first), then by ``score``. A missing (``nan``) score
    comes after every number. Rows with the same number of gate failures and scores equal
    within ``rel_tol`` share a rank and are listed by name. The ``references`` (the controllers
    a gate check is measured against, ``none`` for passivity) are not ranked: they come last, by
    name, marked ``reference`` (their ``rank`` goes on counting the field's rows, for sorting
    only).

    Ranks are counted within the ``field``: a field member's rank is its place among the
    field's ranked rows only, and an entry outside the field (``in_field`` False) gets the rank
    it would take if it alone joined the field (``tied`` if a field row is equal to it). So no
    entry's rank moves when other entries join or leave. Rows are listed by the rule, a field
    row before an entry equal to it.

    Args:
        rows: Each with ``controller`` (str), ``n_gate`` (int) and ``iqm`` (float).
        rel_tol: Relative tolerance of a tie in ``iqm``.
        references: Controllers listed apart, unranked.
        field: The reference field; ``None``: every row (ranks count every row).

    Returns:
        Copies of the rows, best first, with ``rank`` (1-based, shared by ties), ``tied``,
        ``reference`` and ``in_field``.
    """
    refs = set(references)
    inf = set(r["controller"] for r in rows) if field is None else set(field)
    ranked = [r for r in rows if r["controller"] not in refs]
    members = _rank([r for r in ranked if r["controller"] in inf], rel_tol)
    out = [r | {"in_field": True} for r in members]
    for e in (r for r in ranked if r["controller"] not in inf):
        alone = _rank([*members, e], rel_tol)
        mine = next(x for x in alone if x["controller"] == e["controller"])
        out.append(mine | {"in_field": False})
    out.sort(key=lambda r: (*_key(r), not r["in_field"], str(r["controller"])))
    n = len(members)  # a reference's sorting rank counts the field only, like every rank
    apart = sorted((r for r in rows if r["controller"] in refs), key=lambda r: r["controller"])
    return out + [
        dict(r)
        | {"rank": n + k + 1, "tied": False, "reference": True, "in_field": r["controller"] in inf}
        for k, r in enumerate(apart)
    ]


def _key(r: Mapping[str, Any]) -> tuple[int, float]:
    s = float(r["iqm"])
    return int(r["n_gate"]), -s if math.isfinite(s) else math.inf


def _rank(rows: Sequence[Mapping[str, Any]], rel_tol: float) -> list[dict[str, Any]]:

    def key(r: Mapping[str, Any]) -> tuple[int, float, str]:
        return (*_key(r), str(r["controller"]))

    def same(a: Mapping[str, Any], b: Mapping[str, Any]) -> bool:
        sa, sb = float(a["iqm"]), float(b["iqm"])
        eq = (math.isnan(sa) and math.isnan(sb)) or math.isclose(sa, sb, rel_tol=rel_tol)
        return int(a["n_gate"]) == int(b["n_gate"]) and eq

    srt = sorted(rows, key=key)
    out: list[dict[str, Any]] = []
    for i, r in enumerate(srt):
        tied_prev = i > 0 and same(srt[i - 1], r)
        rank = out[-1]["rank"] if tied_prev else i + 1
        out.append(dict(r) | {"rank": rank, "tied": tied_prev, "reference": False})
    for i in range(len(out) - 1):
        if out[i + 1]["tied"]:
            out[i]["tied"] = True
    return out


# ----------------------------------------------------------------------------- scoring
@dataclass
class Scores:
    """Everything the reports show.

    Attributes:
        suite: The suite's JSON form.
        versions: Package versions the episodes were run with.
        ranking: Rows best first (:func:`rank_rows`): ``rank`` (shared by ties), ``tied``,
            ``controller``, ``score`` (Stat: the IQM with its stratified-bootstrap interval,
            ``n`` = episodes), ``gate`` (list of :func:`gate_failures`), ``n_gate``,
            ``metrics`` ({name: Stat}, overall), ``failure_share``, ``episodes``, ``failed``,
            ``diverged``, ``in_process`` (a plug-in a trusted run scored in-process).
        cells: ``{controller: {"scenario/device": {metric: Stat}}}``, incl. ``score`` (the
            cell's normalized score, mean across seeds) and ``failure_share``.
        episode_scores: ``{controller: {cell: [score per seed]}}``, the normalized scores the
            aggregate is computed from (suite order of cells and seeds).
        poi: ``{a: {b: P(a > b)}}``, the probability of improvement of every pair.
        errors: One ``{controller, scenario, device, seed, error, kind}`` per episode that
            raised (``kind="error"``), diverged (``"diverged"``) or is missing (``"missing"``).
        controller_errors: ``{controller: message}`` for controllers that could not be run.
        rule: The scoring parameters used (``gate``, ``aggregate``, interval settings) and
            ``notes`` (gate checks that could not be applied, e.g. their reference not run).
        environment: :func:`haptic_gym.provenance.environment` of the run (empty if unknown).
        reference_field: The reference field (:func:`score`): the controllers whose episodes every
            cell's scores are normalized against and whose ranks the ranking counts; empty when
            the run held none (scores then relative to the run, see ``rule.notes``).
    """

    suite: dict[str, Any]
    versions: dict[str, str]
    ranking: list[dict[str, Any]]
    cells: dict[str, dict[str, dict[str, Stat]]]
    errors: list[dict[str, Any]]
    controller_errors: dict[str, str] = field(default_factory=dict)
    episode_scores: dict[str, dict[str, list[float]]] = field(default_factory=dict)
    poi: dict[str, dict[str, float]] = field(default_factory=dict)
    rule: dict[str, Any] = field(default_factory=dict)
    environment: dict[str, Any] = field(default_factory=dict)
    reference_field: list[str] = field(default_factory=list)

    @property
    def entries(self) -> list[str]:
        """The ranked controllers outside the reference field, in ranking order."""
        return [r["controller"] for r in self.ranking if not r.get("in_field", True)]

    def table_numbers(self) -> list[tuple[str, str, float]]:
        """Every scored number as ``(controller, what, value)``, for comparing runs."""
        out: list[tuple[str, str, float]] = []
        for row in self.ranking:
            c = row["controller"]
            out.append((c, "rank", float(row["rank"])))
            out.append((c, "n_gate", float(row["n_gate"])))
            out.append((c, "failure_share", row["failure_share"]))
            for m, s in [("score", row["score"]), *sorted(row["metrics"].items())]:
                out += [(c, f"{m}.mean", s.mean), (c, f"{m}.low", s.low), (c, f"{m}.high", s.high)]
            for cell, ms in sorted(self.cells.get(c, {}).items()):
                for m, s in sorted(ms.items()):
                    out += [(c, f"{cell}:{m}.mean", s.mean), (c, f"{cell}:{m}.low", s.low)]
                    out.append((c, f"{cell}:{m}.high", s.high))
            out += [(c, f"poi:{b}", p) for b, p in sorted(self.poi.get(c, {}).items())]
        return out


def _metric_names(records: Sequence[Mapping[str, Any]]) -> list[str]:
    names: set[str] = set()
    for r in records:
        if r.get("metrics"):
            names.update(r["metrics"])
    return sorted(names - NONDETERMINISTIC)


def _episode_error(controller: str, entry: Any, seed: int, error: str, kind: str) -> dict:
    """One entry of :attr:`Scores.errors`: an episode that is missing, failed or diverged."""
    return {
        "controller": controller,
        "scenario": entry.scenario,
        "device": entry.device,
        "sensing": entry.sensing,
        "seed": seed,
        "error": error,
        "kind": kind,
    }


def _num(x: Any) -> float:
    return float(x) if isinstance(x, (int, float)) and not isinstance(x, bool) else math.nan


def score(
    records: Sequence[Mapping[str, Any]],
    suite: Any,
    controllers: Sequence[str],
    controller_errors: Mapping[str, str] | None = None,
    versions: Mapping[str, str] | None = None,
    environment: Mapping[str, Any] | None = None,
    field: Sequence[str] | None = None,
) -> Scores:
    """Score finished episodes.

    Args:
        records: Results records (see :mod:`.runner`): the key fields, ``metrics`` (a dict of
            floats or ``None``) and ``error`` (a message or ``None``); only those of ``suite``
            and ``controllers`` are used.
        suite: The :class:`~haptic_gym.leaderboard.suite.Suite` that was run.
        controllers: Controllers to rank (those in ``controller_errors`` are listed apart).
        controller_errors: Controllers that could not be resolved, with the reason.
        versions: Versions to report.
        environment: Where the episodes ran (:func:`haptic_gym.provenance.environment`).
        field: The reference field every cell's scores are normalized against and ranks are
            counted in (:func:`cell_scores`, :func:`rank_rows`); ``None``: the built-in PCs
            (:data:`haptic_gym.passivity.BUILTIN`) among ``controllers``. Controllers of the
            field that are not in ``controllers`` or could not be run are left out of it; an
            empty field falls back to every controller run (noted in ``rule.notes``).

    Returns:
        The :class:`Scores`.
    """
    import warnings

    p = scoring_params(suite.scoring)
    ci_kw = {
        "confidence_level": float(p["confidence_level"]),
        "n_resamples": int(p["n_resamples"]),
        "method": str(p["ci_method"]),
    }
    specs = list(p["aggregate"])
    cerr = dict(controller_errors or {})
    runnable = [c for c in controllers if c not in cerr]
    if field is None:
        from haptic_gym.passivity import BUILTIN

        field = BUILTIN
    ref_field = [c for c in dict.fromkeys(field) if c in runnable]
    by_key = {}
    for r in records:
        if r.get("suite") == getattr(suite, "record_name", suite.name) and (
            r.get("controller") in runnable
        ):
            key = (r["controller"], r["scenario"], r["device"], r.get("sensing", "ideal"))
            by_key[(*key, int(r["seed"]))] = r
    names = _metric_names(list(by_key.values()))
    seeds = sorted({s for e in suite.entries for s in e.seeds})
    errors: list[dict[str, Any]] = []
    cells: dict[str, dict[str, dict[str, Stat]]] = {}
    cubes: dict[str, np.ndarray] = {}
    counts: dict[str, dict[str, int]] = {}
    cell_fail: dict[str, dict[str, float]] = {}
    for c in runnable:
        # cube[m, e, s]: metric m of entry e at seed s (nan where missing, failed or diverged)
        cube = np.full((len(names), len(suite.entries), len(seeds)), np.nan)
        n = {"planned": 0, "failed": 0, "diverged": 0}
        cell_fail[c] = {}
        for ei, e in enumerate(suite.entries):
            bad = 0
            for s in e.seeds:
                si = seeds.index(s)
                n["planned"] += 1
                r = by_key.get((c, e.scenario, e.device, e.sensing, s))
                met = None if r is None else r.get("metrics")
                if r is None:
                    errors.append(_episode_error(c, e, s, "not run", "missing"))
                elif r.get("error") or not isinstance(met, Mapping):
                    errors.append(_episode_error(c, e, s, r.get("error") or "no metrics", "error"))
                elif met.get("diverged", 0.0):  # a diverged trace's numbers mean nothing
                    n["diverged"] += 1
                    bad += 1
                    msg = "diverged: " + (
                        r.get("reason") or "MuJoCo instability or non-finite state"
                    )
                    errors.append(_episode_error(c, e, s, msg, "diverged"))
                    continue
                else:
                    cube[:, ei, si] = [_num(met.get(m)) for m in names]
                    continue
                n["failed"] += 1
                bad += 1
            cell_fail[c][e.label] = bad / len(e.seeds)
        cubes[c], counts[c] = cube, n
    # normalized per-episode scores, every controller of a cell together
    ep: dict[str, dict[str, list[float]]] = {c: {} for c in runnable}
    for ei, e in enumerate(suite.entries):
        idx = [seeds.index(s) for s in e.seeds]
        vals = {}
        for c in runnable:
            rows_ = [
                cubes[c][names.index(sp["metric"]), ei, idx]
                if sp["metric"] in names
                else np.full(len(idx), np.nan)
                for sp in specs
            ]
            vals[c] = np.vstack(rows_) if rows_ else np.zeros((0, len(idx)))
        for c, sc in cell_scores(vals, specs, ref_field or None).items():
            ep[c][e.label] = [float(x) for x in sc]
    # plug-ins a trusted run scored in its own processes: marked on every report
    in_process = {r["controller"] for r in records if r.get("isolation") == "in-process"}
    rows: list[dict[str, Any]] = []
    for c in runnable:
        cube, n = cubes[c], counts[c]
        cells[c] = {}
        for ei, e in enumerate(suite.entries):
            idx = [seeds.index(s) for s in e.seeds]
            st = bootstrap_ci(np.vstack([cube[:, ei, idx], np.asarray(ep[c][e.label])]), **ci_kw)
            cells[c][e.label] = dict(zip([*names, "score"], st, strict=True))
            k = len(e.seeds)
            cells[c][e.label][FAILURE_SHARE] = Stat(cell_fail[c][e.label], math.nan, math.nan, k)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-nan columns
            per_seed = np.nanmean(cube, axis=1)  # (m, n_seeds)
        metrics = dict(zip(names, bootstrap_ci(per_seed, **ci_kw), strict=True))
        point, lo, hi = stratified_bootstrap_ci(
            [ep[c][e.label] for e in suite.entries],
            confidence_level=ci_kw["confidence_level"],
            n_resamples=ci_kw["n_resamples"],
        )
        planned = n["planned"]
        rows.append(
            {
                "controller": c,
                "iqm": point,
                "score": Stat(point, lo, hi, planned),
                "metrics": metrics,
                "failure_share": (n["failed"] + n["diverged"]) / planned if planned else 1.0,
                "episodes": planned,
                "failed": n["failed"],
                "diverged": n["diverged"],
                "in_process": c in in_process,
            }
        )
    cv = {
        c: {label: {m: s.mean for m, s in ms.items()} for label, ms in cells[c].items()}
        for c in runnable
    }  # cell means, incl. failure_share
    notes = [
        f"gate check {g.get('label', g['metric'])!r} not applied: its reference controller "
        f"{g['relative_to']!r} was not run"
        for g in p["gate"]
        if g.get("relative_to") and g["relative_to"] not in cv
    ]
    if not ref_field and runnable:
        notes.append(
            "no reference field in this run (none of its controllers is a field member): "
            "scores are normalized over the controllers run together and ranks count them all"
        )
    for r in rows:
        r["gate"] = gate_failures(cv[r["controller"]], p["gate"], cv)
        r["n_gate"] = len(r["gate"])
    references = sorted({g["relative_to"] for g in p["gate"] if g.get("relative_to")} & set(cv))
    ranking = rank_rows(rows, references=references, field=ref_field or None)
    for r in ranking:
        del r["iqm"]
    labels = [e.label for e in suite.entries]
    poi = {
        a: {b: probability_of_improvement([ep[a][x] for x in labels], [ep[b][x] for x in labels])
            for b in runnable}
        for a in runnable
    }  # fmt: skip
    return Scores(
        suite=suite.to_dict() | {"suite": suite.name},
        versions=dict(versions or {}),
        ranking=ranking,
        cells=cells,
        errors=errors,
        controller_errors=cerr,
        episode_scores=ep,
        poi=poi,
        rule={k: p[k] for k in ("confidence_level", "n_resamples", "ci_method", "gate",
                                "aggregate")} | {"notes": notes},
        environment=dict(environment or {}),
        reference_field=ref_field,
    )  # fmt: skip
