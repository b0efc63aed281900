"""Runner throughput: episodes per minute with 1 and 2 worker processes, and the scaling ratio."""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

from haptic_gym.harness.episode import Episode, EpisodeFn
from haptic_gym.harness.pool import iter_local
from haptic_gym.leaderboard.suite import load_suite


def bench_leaderboard(
    jobs: Sequence[int] = (1, 2),
    controllers: Sequence[str] = ("prioritized-box",),
    n_episodes: int = 8,
    duration: float = 1.0,
    episode_fn: str | EpisodeFn | None = None,
    suite: str = "suite-v0",
) -> dict[str, Any]:
    """Time the same episodes with each number of worker processes.

    The episodes cycle through the suite's cells (seed 0, then 1, ...) and the controllers,
    each ``duration`` s long. The wall time includes starting the worker pool, as a user sees it.

    Args:
        jobs: Numbers of worker processes to time.
        controllers: Controllers to cycle through.
        n_episodes: Episodes per timing.
        duration: Simulated length of each episode (s).
        episode_fn: Episode function (``None``: the real one).
        suite: Suite whose cells are used.

    Returns:
        ``{"rows": [{"jobs", "episodes", "wall_s", "episodes_per_min", "errors"}],
        "scaling": episodes/min at the largest ``jobs`` over that at the smallest,
        "markdown": the table}``.
    """
    cells = load_suite(suite).entries
    eps = [
        Episode(
            "bench",
            controllers[i % len(controllers)],
            cells[i % len(cells)].scenario,
            cells[i % len(cells)].device,
            i // len(cells),
            float(duration),
        ).to_dict()
        for i in range(n_episodes)
    ]
    rows = []
    for j in jobs:
        t0 = time.perf_counter()
        recs = list(iter_local(eps, episode_fn, j))
        wall = time.perf_counter() - t0
        rows.append(
            {
                "jobs": j,
                "episodes": len(recs),
                "wall_s": wall,
                "episodes_per_min": 60.0 * len(recs) / wall,
                "errors": sum(1 for r in recs if r.get("error")),
            }
        )
    lo = min(rows, key=lambda r: r["jobs"])
    hi = max(rows, key=lambda r: r["jobs"])
    scaling = hi["episodes_per_min"] / lo["episodes_per_min"]
    lines = [
        f"Leaderboard runner: {n_episodes} episodes of {duration:g} s "
        f"({', '.join(controllers)}), worker start-up included",
        "",
        "| processes | wall (s) | episodes/min | errors |",
        "|---:|---:|---:|---:|",
    ]
    lines += [
        f"| {r['jobs']} | {r['wall_s']:.1f} | {r['episodes_per_min']:.1f} | {r['errors']} |"
        for r in rows
    ]
    lines += ["", f"Scaling {lo['jobs']} → {hi['jobs']} processes: {scaling:.2f}×"]
    return {"rows": rows, "scaling": scaling, "markdown": "\n".join(lines)}
