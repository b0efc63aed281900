"""The Z-width sweep: every (PC, K, B) point through the run harness's pool and results store.

Each point is one record of ``<out>/results.jsonl`` (the run harness's
:class:`~haptic_gym.harness.store.ResultsStore`: JSON lines with a CRC, fsynced, repaired
on load, locked per run), keyed by ``(suite="zwidth", controller, scenario=<point string>,
device, seed, duration=0)``; a killed sweep resumes without redoing the stored points (a
record is reused only with the same haptic_gym source, MuJoCo and numpy versions, as in the
leaderboard). Points run in ``spawn`` worker processes
(:func:`~haptic_gym.harness.pool.iter_local`), or as Ray tasks (``backend="ray"``), with a tqdm
progress bar (:func:`~haptic_gym.harness.run.run_pending`).
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from haptic_gym.harness.episode import Episode, EpisodeFn
from haptic_gym.harness.run import check_backend, progress_bar, reusable, run_pending
from haptic_gym.harness.store import RESULTS_FILE, ResultsStore, record_key
from haptic_gym.harness.versions import package_versions
from haptic_gym.studies.zwidth.grid import (
    DEFAULT_B_RANGE,
    DEFAULT_ENV,
    DEFAULT_GRID,
    DEFAULT_K_RANGE,
    DEFAULT_RATE,
    MAP_PRESET,
    Point,
    axes,
    check_rate,
    stable_area,
)

#: The episode function of a point.
EPISODE_FN = "haptic_gym.studies.zwidth.episode:zwidth_episode"
#: Suite name of the records.
SUITE = "zwidth"
#: The reference map every PC's area is divided by.
REFERENCE = "none"
#: Default output folder.
DEFAULT_OUT = Path("haptic_gym_out") / "zwidth"


@dataclass
class ZwidthResult:
    """What a sweep produced.

    Attributes:
        controllers: PCs mapped (``none`` first, added when not asked for).
        ks: Stiffness values (N/m).
        bs: Damping values (N·s/m).
        maps: ``{pc: (nK, nB) array}`` of 1 (stable), 0 (unstable) or NaN (the point raised).
        records: ``{pc: {(i, j): record}}``.
        rate: Update rate (Hz). velocity: velocity estimator. env: env id.
        n_reused: Points taken from the results file. n_run: points run now.
        wall_time_s: Duration (s). jobs: worker processes.
        errors: ``{pc: first error message}`` of points that raised.
    """

    controllers: list[str]
    ks: np.ndarray
    bs: np.ndarray
    maps: dict[str, np.ndarray]
    records: dict[str, dict[tuple[int, int], dict[str, Any]]]
    rate: float = DEFAULT_RATE
    velocity: str = "backward-difference"
    env: str = DEFAULT_ENV
    seed: int = 0
    n_reused: int = 0
    n_run: int = 0
    wall_time_s: float = 0.0
    jobs: int = 0
    results_path: Path | None = None
    errors: dict[str, str] = field(default_factory=dict)

    def area(self, pc: str) -> float:
        """Stable area of ``pc``'s map in log10 K × B (decades·N·s/m; failed points count as
        unstable)."""
        return stable_area(np.nan_to_num(self.maps[pc], nan=0.0), self.ks, self.bs)

    def ratio(self, pc: str) -> float:
        """``area(pc) / area("none")`` (NaN when ``none``'s area is 0)."""
        ref = self.area(REFERENCE)
        return self.area(pc) / ref if ref > 0 else float("nan")

    def to_json(self) -> dict[str, Any]:
        """Plain-JSON report: the grid, each PC's map, area and ratio to ``none``."""
        from haptic_gym.provenance import environment
        from haptic_gym.studies.zwidth.criterion import (
            DECAY_RATIO,
            ENERGY_TOL,
            LATE_SHARE,
            OSCILLATION_TOL,
            OSCILLATION_WINDOW,
        )
        from haptic_gym.studies.zwidth.episode import OPERATORS, START_GAP

        k_span = float(np.log10(self.ks[-1] / self.ks[0]))
        return {
            "env": self.env,
            "rate_hz": self.rate,
            "velocity": self.velocity,
            "seed": self.seed,
            "stiffness_n_per_m": self.ks.tolist(),
            "damping_ns_per_m": self.bs.tolist(),
            "grid_area": k_span * float(self.bs[-1] - self.bs[0]),
            "criterion": {
                "energy_tol_j": ENERGY_TOL,
                "oscillation_tol_m": OSCILLATION_TOL,
                "oscillation_window_s": OSCILLATION_WINDOW,
                "late_share": LATE_SHARE,
                "decay_ratio": DECAY_RATIO,
            },
            "operators": [
                {"name": n, "scripted": s, "params": kw, "seconds": sec, "oscillation_test": o}
                for n, s, kw, sec, o in OPERATORS
            ],
            "start_gap_m": START_GAP,
            "controllers": {
                pc: {
                    "stable": [[None if np.isnan(v) else int(v) for v in row] for row in m],
                    "stable_area": self.area(pc),
                    "ratio_to_none": _finite(self.ratio(pc)),
                    "error": self.errors.get(pc),
                }
                for pc, m in self.maps.items()
            },
            "wall_time_s": self.wall_time_s,
            "points_run": self.n_run,
            "points_reused": self.n_reused,
            "jobs": self.jobs,
            "environment": environment(),
        }

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> ZwidthResult:
        """A result back from :meth:`to_json`'s report (maps, grid and settings; no records),
        to redraw the figures and tables of a finished sweep."""
        maps = {
            pc: np.array([[np.nan if v is None else float(v) for v in row] for row in c["stable"]])
            for pc, c in doc["controllers"].items()
        }
        return cls(
            controllers=list(maps),
            ks=np.asarray(doc["stiffness_n_per_m"], dtype=float),
            bs=np.asarray(doc["damping_ns_per_m"], dtype=float),
            maps=maps,
            records={pc: {} for pc in maps},
            rate=float(doc["rate_hz"]),
            velocity=str(doc["velocity"]),
            env=str(doc["env"]),
            seed=int(doc.get("seed", 0)),
            n_reused=int(doc.get("points_reused", 0)),
            n_run=int(doc.get("points_run", 0)),
            wall_time_s=float(doc.get("wall_time_s", 0.0)),
            jobs=int(doc.get("jobs", 0)),
            errors={pc: c["error"] for pc, c in doc["controllers"].items() if c.get("error")},
        )

    def markdown(self) -> str:
        """The table of stable areas and ratios to ``none``."""
        k0, k1 = self.ks[0], self.ks[-1]
        b0, b1 = self.bs[0], self.bs[-1]
        lines = [
            f"Z-width on {self.env} at {self.rate:g} Hz ({self.velocity} velocity): "
            f"{len(self.ks)} × {len(self.bs)} grid, K {k0:g}–{k1:g} N/m (log), "
            f"B {b0:g}–{b1:g} N·s/m; area in decades·N·s/m "
            f"(the whole grid: {np.log10(k1 / k0) * (b1 - b0):.4g}).",
            "",
            "| PC | stable points | stable area | ratio to none |",
            "|---|---:|---:|---:|",
        ]
        for pc, m in self.maps.items():
            n_ok = int(np.nansum(m))
            r = self.ratio(pc)
            lines.append(
                f"| {pc} | {n_ok}/{m.size} | {self.area(pc):.4g} | "
                f"{'—' if not np.isfinite(r) else f'{r:.2f}'} |"
            )
        return "\n".join(lines)


def _finite(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def check_controllers(controllers: Sequence[str]) -> list[str]:
    """The PCs to map, ``none`` first (added when missing), each checked.

    Raises:
        ValueError: for an unknown name (the registry's message lists the known ones), or an
            empty list.
    """
    from haptic_gym.passivity import controller_class

    names = [c.strip() for c in controllers if c and c.strip()]
    if not names:
        raise ValueError("--controllers needs at least one PC name, got none")
    for n in names:
        controller_class(n)  # ValueError naming it and listing the known ones
    out = [REFERENCE] + [n for n in dict.fromkeys(names) if n != REFERENCE]
    return out


def plan(
    controllers: Sequence[str],
    ks: np.ndarray,
    bs: np.ndarray,
    rate: float,
    velocity: str,
    env: str,
    seed: int,
    sensing: str = "ideal",
) -> dict[tuple[str, int, int], Episode]:
    """Every (PC, i, j) point as a results-store :class:`Episode`."""
    out = {}
    for pc in controllers:
        for i, k in enumerate(ks):
            for j, b in enumerate(bs):
                p = Point(float(k), float(b), rate, velocity, env)
                out[(pc, i, j)] = Episode(SUITE, pc, p.spec(), MAP_PRESET, seed, 0.0, sensing)
    return out


def run_zwidth(
    controllers: Sequence[str],
    grid: tuple[int, int] = DEFAULT_GRID,
    k_range: tuple[float, float] = DEFAULT_K_RANGE,
    b_range: tuple[float, float] = DEFAULT_B_RANGE,
    rate: float = DEFAULT_RATE,
    velocity: str = "backward-difference",
    env: str = DEFAULT_ENV,
    seed: int = 0,
    out: str | os.PathLike = DEFAULT_OUT,
    jobs: int | None = None,
    progress: bool = True,
    fresh: bool = False,
    episode_fn: str | EpisodeFn = EPISODE_FN,
    backend: str = "local",
    address: str | None = None,
) -> ZwidthResult:
    """Map every PC over the K × B grid, resuming from ``<out>/results.jsonl``.

    Args:
        controllers: PC names (``none`` is always mapped too: the reference).
        grid: ``(K points, B points)``.
        k_range: Stiffness range (N/m), log-spaced.
        b_range: Damping range (N·s/m), linear; < 0 active.
        rate: Update rate (Hz), one of :data:`haptic_gym.loop.LOOP_RATES`.
        velocity: Velocity estimator (``haptic_gym.device.options.VELOCITY_ESTIMATORS``).
        env: Env id (``HapticWall-v0``; another env must take the same keywords).
        seed: Seed of every point's operator episodes.
        out: Output folder (results file, reports, figures).
        jobs: Worker processes (``None``: one per core; 0: in this process).
        progress: tqdm bar on stderr.
        fresh: Ignore (but keep) stored points.
        episode_fn: The point's episode function (tests pass a fast stand-in).
        backend: ``"local"`` (worker processes) or ``"ray"`` (Ray tasks, for big grids: the
            run harness's :mod:`~haptic_gym.harness.ray_backend`).
        address: Ray cluster address (``backend="ray"``); ``None`` starts a local instance
            with ``jobs`` CPUs.

    Returns:
        The :class:`ZwidthResult`.

    Raises:
        ValueError: for an unknown PC, velocity estimator or backend, or a bad rate or grid.
        RuntimeError: if another sweep holds the results file.
    """
    from haptic_gym.device.options import VELOCITY_ESTIMATORS

    t0 = time.perf_counter()
    check_backend(backend, address)
    names = check_controllers(controllers)
    rate = check_rate(rate)
    if velocity not in VELOCITY_ESTIMATORS:
        raise ValueError(
            f"velocity estimator must be one of {', '.join(VELOCITY_ESTIMATORS)}, got {velocity!r}"
        )
    from haptic_gym.envs import check_env_id

    check_env_id(env, "env")
    ks, bs = axes(grid, k_range, b_range)
    eps = plan(names, ks, bs, rate, velocity, env, seed)
    versions = package_versions(episode_fn)
    if jobs is None:
        jobs = os.cpu_count() or 1
    store = ResultsStore(Path(out) / RESULTS_FILE)
    with store.lock():
        results = reusable(store, versions, fresh)
        pending = [ep for ep in eps.values() if ep.key() not in results]
        n_reused = len(eps) - len(pending)
        bar = progress_bar(len(eps), n_reused, "pt", "zwidth", enabled=progress)
        todo = [ep.to_dict() for ep in pending]
        run = run_pending(store, todo, episode_fn, jobs, backend, address, bar)
        with contextlib.closing(run):
            for rec in run:
                results[record_key(rec)] = rec
    maps = {pc: np.full((len(ks), len(bs)), np.nan) for pc in names}
    recs: dict[str, dict[tuple[int, int], dict[str, Any]]] = {pc: {} for pc in names}
    errors: dict[str, str] = {}
    for (pc, i, j), ep in eps.items():
        rec = results.get(ep.key())
        if rec is None:
            continue
        recs[pc][(i, j)] = rec
        if rec.get("metrics") and rec["metrics"].get("stable") is not None:
            maps[pc][i, j] = float(rec["metrics"]["stable"])
        elif rec.get("error"):
            errors.setdefault(pc, str(rec["error"]))
    return ZwidthResult(
        controllers=names,
        ks=ks,
        bs=bs,
        maps=maps,
        records=recs,
        rate=rate,
        velocity=velocity,
        env=env,
        seed=seed,
        n_reused=n_reused,
        n_run=len(pending),
        wall_time_s=time.perf_counter() - t0,
        jobs=jobs,
        results_path=store.path,
        errors=errors,
    )


def write_reports(res: ZwidthResult, out: str | os.PathLike) -> list[Path]:
    """Write ``zwidth.json``, ``zwidth.md``, one ``zwidth-<pc>.png`` map per PC and
    ``zwidth-maps.png`` with all of them.

    Returns:
        The written paths.
    """
    import json

    from haptic_gym.plots import plot_zwidth_map, plot_zwidth_maps

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "zwidth.json", out / "zwidth.md"]
    paths[0].write_text(json.dumps(res.to_json(), indent=1, allow_nan=False) + "\n")
    paths[1].write_text(res.markdown() + "\n")
    ref = res.maps[REFERENCE]
    for pc, m in res.maps.items():
        r = res.ratio(pc)
        title = (
            f"{pc}: stable area {res.area(pc):.3g} dec·N·s/m"
            + (f", {r:.2f}× none" if np.isfinite(r) else "")
            + f" ({res.rate:g} Hz)"
        )
        paths.append(
            plot_zwidth_map(
                res.ks,
                res.bs,
                m,
                out / f"zwidth-{pc}.png",
                title,
                reference=None if pc == REFERENCE else ref,
            )
        )
    titles = {}
    for pc in res.maps:
        r = res.ratio(pc)
        titles[pc] = f"{pc} ({r:.2f}× none)" if np.isfinite(r) else pc
    paths.append(
        plot_zwidth_maps(res.ks, res.bs, res.maps, out / "zwidth-maps.png", REFERENCE, titles)
    )
    return paths
