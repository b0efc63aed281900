"""Aggregate statistics over cells and seeds, as RL benchmarks recommend (Agarwal et al. 2021).

The three tools of "Deep reinforcement learning at the edge of the statistical precipice"
(NeurIPS 2021), on a controller's normalized per-episode scores grouped by cell (the paper's
"task"; a cell's seeds are its "runs"):

* :func:`iqm`: the interquartile mean, the mean of the middle 50 % of all scores (robust to a
  few outlying cells, less noisy than the median);
* :func:`stratified_bootstrap_ci`: its confidence interval from a bootstrap that resamples the
  seeds within each cell (the stratum), percentile method;
* :func:`probability_of_improvement`: ``P(X > Y)``, the Mann-Whitney statistic of two
  controllers' scores in each cell, averaged over the cells;
* :func:`performance_profile`: the share of a controller's scores above each threshold.

Written with numpy/scipy rather than the ``rliable`` package, which provides the same three
functions but is distributed as an sdist only (1.2.0, last released 2024) and pulls arch,
pandas, seaborn and absl.

A score here is dimensionless, 0 to 1: min–max normalized over a cell's costs
(:func:`min_max_scores`), or against a fixed reference field's costs of the cell, clipped to
[0, 1] (:func:`field_scores`, what the leaderboard ranks by).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy import stats

#: Share of scores cut from each end by the interquartile mean.
IQM_TRIM = 0.25


def iqm(scores: Sequence[float] | np.ndarray, axis: int | None = None) -> float | np.ndarray:
    """Interquartile mean: the mean after cutting ``floor(n/4)`` scores from each end.

    Args:
        scores: Finite scores (flattened when ``axis`` is ``None``).
        axis: Axis along which to take it.

    Returns:
        The IQM (``nan`` for an empty input).

    Raises:
        ValueError: if a score is not finite.
    """
    a = np.asarray(scores, dtype=float)
    if a.size == 0:
        return float("nan")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"iqm needs finite scores, got {a[~np.isfinite(a)][0]!r}")
    out = stats.trim_mean(a, IQM_TRIM, axis=axis)
    return float(out) if np.ndim(out) == 0 else np.asarray(out)


def _check_cells(cells: Sequence[Sequence[float] | np.ndarray]) -> list[np.ndarray]:
    out = [np.asarray(c, dtype=float).ravel() for c in cells]
    if not out or any(c.size == 0 for c in out):
        raise ValueError("expected one non-empty array of seed scores per cell")
    for c in out:
        if not np.all(np.isfinite(c)):
            raise ValueError(f"scores must be finite, got {c[~np.isfinite(c)][0]!r}")
    return out


def stratified_resamples(
    cells: Sequence[Sequence[float] | np.ndarray], n_resamples: int, seed: int = 0
) -> np.ndarray:
    """Bootstrap resamples of all scores, each cell's seeds drawn with replacement apart.

    Args:
        cells: One array of seed scores per cell (cells may have different numbers of seeds).
        n_resamples: Number of resamples.
        seed: Generator seed (fixed: the same scores give the same resamples).

    Returns:
        Shape ``(n_resamples, total scores)``: row ``b`` holds, cell after cell, as many
        draws from each cell as it has seeds.
    """
    arr = _check_cells(cells)
    rng = np.random.default_rng(seed)
    parts = [c[rng.integers(0, c.size, size=(n_resamples, c.size))] for c in arr]
    return np.concatenate(parts, axis=1)


def stratified_bootstrap_ci(
    cells: Sequence[Sequence[float] | np.ndarray],
    confidence_level: float = 0.95,
    n_resamples: int = 9999,
    seed: int = 0,
) -> tuple[float, float, float]:
    """The IQM of all scores with its stratified-bootstrap percentile interval.

    Args:
        cells: One array of seed scores per cell.
        confidence_level: Two-sided level of the interval.
        n_resamples: Bootstrap resamples.
        seed: Generator seed.

    Returns:
        ``(iqm, low, high)``.
    """
    arr = _check_cells(cells)
    point = float(iqm(np.concatenate(arr)))
    boot = np.asarray(iqm(stratified_resamples(arr, n_resamples, seed), axis=1))
    a = (1.0 - confidence_level) / 2.0
    low, high = np.quantile(boot, [a, 1.0 - a])
    return point, float(low), float(high)


def probability_of_improvement(
    x_cells: Sequence[Sequence[float] | np.ndarray],
    y_cells: Sequence[Sequence[float] | np.ndarray],
) -> float:
    """``P(X > Y)``: how likely X scores above Y on a random seed of a random cell.

    Per cell ``P_m = (1/(N·K)) Σ_i Σ_j S(x_i, y_j)`` with ``S = 1`` if ``x_i > y_j``, 1/2 if
    equal, 0 otherwise (the Mann-Whitney U statistic over ``N·K``); then the mean over cells.

    Args:
        x_cells: X's seed scores, one array per cell.
        y_cells: Y's, the same cells in the same order.

    Returns:
        A probability in [0, 1]; ``P(X > X) = 0.5`` and ``P(X > Y) + P(Y > X) = 1``.

    Raises:
        ValueError: if the two do not have the same number of cells.
    """
    xs, ys = _check_cells(x_cells), _check_cells(y_cells)
    if len(xs) != len(ys):
        raise ValueError(f"both controllers need the same cells, got {len(xs)} and {len(ys)}")
    per_cell = []
    for x, y in zip(xs, ys, strict=True):
        d = x[:, None] - y[None, :]
        per_cell.append(((d > 0).sum() + 0.5 * (d == 0).sum()) / d.size)
    return float(np.mean(per_cell))


def performance_profile(
    scores: Sequence[float] | np.ndarray, thresholds: Sequence[float] | np.ndarray
) -> np.ndarray:
    """Share of scores strictly above each threshold (the score distribution's tail).

    Args:
        scores: All of a controller's scores (every cell and seed).
        thresholds: Thresholds ``τ``.

    Returns:
        ``P(score > τ)`` per threshold: non-increasing in ``τ``.
    """
    s = np.sort(np.asarray(scores, dtype=float).ravel())
    t = np.asarray(thresholds, dtype=float)
    if s.size == 0:
        return np.full(t.shape, np.nan)
    return 1.0 - np.searchsorted(s, t, side="right") / s.size


def min_max_scores(costs: np.ndarray) -> np.ndarray:
    """Min–max normalization of one cell's costs (lower is better) into scores.

    ``score = (worst - cost) / (worst - best)`` with ``best``/``worst`` the smallest/largest
    finite cost in the array (every controller's seeds of the cell); 1 where all finite costs
    are equal; 0 for a non-finite cost (an episode that failed, diverged or gave no number).

    Args:
        costs: Costs of every (controller, seed) of one cell, any shape.

    Returns:
        Scores in [0, 1], the shape of ``costs``.
    """
    c = np.asarray(costs, dtype=float)
    ok = np.isfinite(c)
    out = np.zeros(c.shape)
    if not ok.any():
        return out
    best, worst = c[ok].min(), c[ok].max()
    if worst == best:
        out[ok] = 1.0
    else:
        out[ok] = (worst - c[ok]) / (worst - best)
    return out


def field_scores(costs: np.ndarray, field_costs: np.ndarray) -> np.ndarray:
    """Costs (lower is better) scored against a fixed reference field's costs of one cell.

    ``score = clip((worst - cost) / (worst - best), 0, 1)`` with ``best``/``worst`` the smallest
    /largest finite cost of ``field_costs`` (the reference field's seeds of the cell): a cost
    at or below the field's best scores 1, at or above its worst 0. Where every finite field
    cost is equal, a cost at or below it scores 1 and one above it 0. A non-finite cost scores
    0; so does every cost when the field has no finite cost (the caller leaves such a metric
    out). A field member's own scores are :func:`min_max_scores` of the field's costs, so a
    run of the field alone scores exactly as before, and nothing but ``costs`` and the field
    enters an entry's score: adding or removing other entries cannot move it.

    Args:
        costs: Costs to score, any shape.
        field_costs: The reference field's costs of the cell, any shape.

    Returns:
        Scores in [0, 1], the shape of ``costs``.
    """
    c = np.asarray(costs, dtype=float)
    f = np.asarray(field_costs, dtype=float)
    f = f[np.isfinite(f)]
    ok = np.isfinite(c)
    out = np.zeros(c.shape)
    if not f.size or not ok.any():
        return out
    best, worst = f.min(), f.max()
    if worst == best:
        out[ok] = (c[ok] <= best).astype(float)
    else:
        out[ok] = np.clip((worst - c[ok]) / (worst - best), 0.0, 1.0)
    return out
