"""The run every study shares: reuse the stored records, run the rest on a backend, store them.

A study (the leaderboard, the Z-width sweep, the convergence study) plans its episodes as
:class:`~haptic_gym.harness.episode.Episode` keys; :func:`reusable` reads the results file back
and keeps the records made by the same code (:data:`~haptic_gym.harness.versions.MATCHED_VERSIONS`)
that did not raise; :func:`run_pending` runs the others on the chosen backend
(:func:`~haptic_gym.harness.pool.iter_local` or :func:`~haptic_gym.harness.ray_backend.iter_ray`),
appends each finished record to the store (transient ones, a dead worker's, are not stored, so
the next run tries again) and moves a tqdm progress bar.

Example:
    >>> import tempfile
    >>> from pathlib import Path
    >>> from haptic_gym.harness.episode import Episode
    >>> from haptic_gym.harness.store import ResultsStore
    >>> store = ResultsStore(Path(tempfile.mkdtemp()) / "results.jsonl")
    >>> def episode(**kw):  # a physics-free stand-in
    ...     return {"x": float(kw["seed"])}
    >>> ep = Episode("demo", "none", "approach-hold", "equal", 3, 0.1)
    >>> (rec,) = run_pending(store, [ep.to_dict()], episode, jobs=0)
    >>> rec["metrics"], len(reusable(store, rec["versions"]))
    ({'x': 3.0}, 1)
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

from haptic_gym.harness.episode import EpisodeFn
from haptic_gym.harness.store import ResultsStore, record_key
from haptic_gym.harness.versions import (
    AGENT_SOURCE,
    CONTROLLER_SOURCE,
    MATCHED_VERSIONS,
    agent_source,
    controller_versions,
)

#: The backends :func:`run_pending` knows.
BACKENDS = ("local", "ray")


def check_backend(backend: str, address: str | None = None) -> None:
    """Refuse a backend that is unknown or cannot start, before any work.

    Args:
        backend: ``"local"`` (worker processes) or ``"ray"`` (Ray tasks).
        address: Ray cluster address (``None``: a local instance).

    Raises:
        ValueError: for an unknown backend.
        ConfigError: for Ray missing or an unreachable address
            (:func:`~haptic_gym.harness.ray_backend.check_ray`).
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be 'local' or 'ray', got {backend!r}")
    if backend == "ray":
        from haptic_gym.harness.ray_backend import check_ray

        check_ray(address)


def reusable(
    store: ResultsStore, versions: Mapping[str, str], fresh: bool = False
) -> dict[tuple, dict[str, Any]]:
    """The stored records a run may reuse, by key: same :data:`MATCHED_VERSIONS`, the same
    plug-in source (:data:`CONTROLLER_SOURCE`, digested now: an edited plug-in's records are
    not reused; a built-in's record has none and needs none), the same agent card files
    (:data:`AGENT_SOURCE`, likewise), no error.

    Reading the store repairs it (:meth:`ResultsStore.load`); the caller holds its lock.

    Args:
        store: The results file.
        versions: :func:`~haptic_gym.harness.versions.package_versions` of this run.
        fresh: Reuse nothing (the file is kept).

    Returns:
        ``{record key: record}``.
    """
    done: dict[tuple, dict[str, Any]] = {}
    plugin: dict[str, str | None] = {}  # controller -> its source digest now (once per call)
    agents: dict[str, str | None] = {}  # agent card cell -> its files' digest now
    for rec in store.load():
        got = rec.get("versions") or {}
        same = all(got.get(k) == versions[k] for k in MATCHED_VERSIONS)
        if same and not fresh and not rec.get("error"):
            c, sc = str(rec.get("controller")), str(rec.get("scenario"))
            if c not in plugin:
                plugin[c] = controller_versions(c).get(CONTROLLER_SOURCE)
            if sc not in agents:
                agents[sc] = agent_source(sc)
            if got.get(CONTROLLER_SOURCE) == plugin[c] and got.get(AGENT_SOURCE) == agents[sc]:
                done[record_key(rec)] = rec
    return done


def progress_bar(total: int, initial: int, unit: str, desc: str, enabled: bool = True) -> Any:
    """A tqdm bar on stderr (``None`` when disabled or there is nothing to count)."""
    if not enabled or total <= 0:
        return None
    from tqdm import tqdm

    return tqdm(
        total=total, initial=initial, unit=unit, desc=desc, dynamic_ncols=True, file=sys.stderr
    )


def run_pending(
    store: ResultsStore,
    episodes: Sequence[Mapping[str, Any]],
    episode_fn: str | EpisodeFn | None,
    jobs: int,
    backend: str = "local",
    address: str | None = None,
    bar: Any = None,
    label: Callable[[Mapping[str, Any]], str] | None = None,
) -> Iterator[dict[str, Any]]:
    """Run episodes on a backend and yield each record once it is stored.

    A record marked ``transient`` (a dead worker, a missing optional extra) is yielded but not
    stored. The store is closed when the iteration ends, the bar too.

    Args:
        store: The results file (the caller holds its lock).
        episodes: :meth:`~haptic_gym.harness.episode.Episode.to_dict` forms, optionally with
            ``physics``.
        episode_fn: See :func:`~haptic_gym.harness.episode.resolve_episode_fn`.
        jobs: Worker processes (0: in this process); with Ray, the CPUs of a local instance
            (0: all).
        backend: ``"local"`` or ``"ray"``.
        address: Ray cluster address (``backend="ray"``).
        bar: A :func:`progress_bar` (or ``None``).
        label: The bar's postfix for a record (``None``: its controller).

    Yields:
        The records, as they finish.
    """
    if backend == "ray":
        from haptic_gym.harness.ray_backend import iter_ray

        it = iter_ray(episodes, episode_fn, address=address, num_cpus=jobs or None)
    else:
        from haptic_gym.harness.pool import iter_local

        it = iter_local(episodes, episode_fn, jobs)
    try:
        for rec in it:
            if not rec.get("transient"):
                store.append(rec)
            if bar is not None:
                text = label(rec) if label is not None else str(rec.get("controller", ""))
                bar.set_postfix_str(text, refresh=False)
                bar.update()
            yield rec
    finally:
        store.close()
        if bar is not None:
            bar.close()
