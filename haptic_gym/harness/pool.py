"""The local backend: episodes in ``spawn``-context worker processes (``jobs=0``: in this one).

Each worker builds its own MuJoCo objects and runs :func:`~haptic_gym.harness.episode.run_one`;
a worker that dies restarts the pool (see :func:`iter_local`). A worker ends when the process
that started it dies, SIGKILL included (:func:`follow_parent`).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing as mp
import os
import pickle
import signal
import sys
import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

from haptic_gym.harness.episode import EpisodeFn, crash_record, run_one


@contextlib.contextmanager
def _single_threaded_children() -> Iterator[None]:
    """Workers inherit one BLAS/OpenMP thread each: the processes are the parallelism."""
    keys = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
    old = {k: os.environ.get(k) for k in keys}
    for k in keys:
        os.environ.setdefault(k, "1")
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


#: Linux ``prctl`` option: the signal the kernel sends this process when its parent dies.
_PR_SET_PDEATHSIG = 1
#: How often the portable watchdog checks the parent (s).
WATCHDOG_PERIOD_S = 0.5


def follow_parent(parent_pid: int) -> None:
    """Make this (worker) process end when ``parent_pid`` dies; the pool's initializer.

    On Linux the kernel sends SIGKILL at the parent's death (``prctl(PR_SET_PDEATHSIG)``
    through ctypes: immediate, even while the worker is inside MuJoCo or a numba kernel that
    holds the GIL). Everywhere, a daemon thread also checks every
    :data:`WATCHDOG_PERIOD_S` s that the parent is still ours and exits otherwise (the
    fallback where ``prctl`` is missing, and the case of a parent that died before the call).

    Args:
        parent_pid: PID of the process that starts the pool.
    """
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover - a libc without prctl
            pass
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(WATCHDOG_PERIOD_S)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="haptic-gym-parent-watchdog", daemon=True).start()


def iter_local(
    episodes: Sequence[Mapping[str, Any]],
    episode_fn: str | EpisodeFn | None,
    jobs: int,
    max_restarts: int = 2,
) -> Iterator[dict[str, Any]]:
    """Run episodes in ``jobs`` spawn-context processes; yield records as they finish.

    ``jobs == 0`` runs them one after the other in this process. If a worker process dies
    (a crash in native code), the pool is restarted up to ``max_restarts`` times and the
    unfinished episodes resubmitted; after that they are yielded as transient errors.
    """
    if jobs <= 0:
        for ep in episodes:
            yield run_one(ep, episode_fn)
        return
    if episode_fn is not None and not isinstance(episode_fn, str):
        try:
            pickle.dumps(episode_fn)
        except Exception as exc:
            raise TypeError(
                "episode_fn must be a module-level function (picklable) or 'module:function'"
            ) from exc
    todo = list(episodes)
    ctx = mp.get_context("spawn")
    restarts = 0
    while todo:
        # spawn starts the workers inside submit(): keep the one-thread settings until then
        with _single_threaded_children():
            pool = cf.ProcessPoolExecutor(
                max_workers=min(jobs, len(todo)),
                mp_context=ctx,
                initializer=follow_parent,
                initargs=(os.getpid(),),
            )
            futs = {pool.submit(run_one, ep, episode_fn): i for i, ep in enumerate(todo)}
        left: set[int] = set(futs.values())
        broken = False
        try:
            for fut in cf.as_completed(futs):
                i = futs[fut]
                try:
                    rec = fut.result()
                except cf.process.BrokenProcessPool:
                    broken = True
                    continue
                left.discard(i)
                yield rec
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
        todo = [todo[i] for i in sorted(left)]
        if broken and todo:
            restarts += 1
            if restarts > max_restarts:
                for ep in todo:
                    yield crash_record(ep, "worker process died (BrokenProcessPool)")
                return
