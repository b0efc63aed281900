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


_started: Any = None  # the worker's end of the pool's "started" queue (set by _init_worker)


def _init_worker(parent_pid: int, started: Any) -> None:
    """A worker's initializer: follow the parent, keep the queue it reports starts on."""
    global _started
    follow_parent(parent_pid)
    _started = started


def _run_marked(i: int, ep: Mapping[str, Any], episode_fn: str | EpisodeFn | None) -> dict:
    """:func:`run_one`, after telling the parent that episode ``i`` started in this worker."""
    if _started is not None:
        _started.put(i)
    return run_one(ep, episode_fn)


def iter_local(
    episodes: Sequence[Mapping[str, Any]],
    episode_fn: str | EpisodeFn | None,
    jobs: int,
    max_restarts: int = 2,
) -> Iterator[dict[str, Any]]:
    """Run episodes in ``jobs`` spawn-context processes; yield records as they finish.

    ``jobs == 0`` runs them one after the other in this process. If a worker process dies
    (a crash in native code, or a trusted in-process plug-in that exits), only the episodes
    that had started and not finished are suspects: each is run again alone, in a pool of
    one, and the one that kills its worker again comes back as a transient error ("worker
    process died"); every other episode is resubmitted as if nothing happened. A pool that
    breaks more than ``max_restarts`` times with no suspect to blame fails what is left.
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
    todo = list(range(len(episodes)))
    ctx = mp.get_context("spawn")
    restarts = 0
    solo: list[int] = []  # suspects, each to be run alone once
    while todo or solo:
        batch, workers = ([solo.pop(0)], 1) if solo else (todo, jobs)
        started = ctx.SimpleQueue()
        # spawn starts the workers inside submit(): keep the one-thread settings until then
        with _single_threaded_children():
            pool = cf.ProcessPoolExecutor(
                max_workers=min(workers, len(batch)),
                mp_context=ctx,
                initializer=_init_worker,
                initargs=(os.getpid(), started),
            )
            futs = {pool.submit(_run_marked, i, episodes[i], episode_fn): i for i in batch}
        left: set[int] = set(batch)
        begun: set[int] = set()
        broken = False
        try:
            for fut in cf.as_completed(futs):
                while not started.empty():  # drained as it goes: a full pipe would block
                    begun.add(started.get())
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
        while not started.empty():
            begun.add(started.get())
        suspects = sorted(left & begun)
        if workers == 1 and batch is not todo:  # a suspect run alone
            if broken and left:
                yield crash_record(
                    episodes[batch[0]], "worker process died (BrokenProcessPool) running it alone"
                )
            continue
        todo = [i for i in todo if i in left and i not in suspects]
        if broken:
            if suspects:
                solo.extend(suspects)
                continue
            restarts += 1
            if restarts > max_restarts:
                for i in todo:
                    yield crash_record(episodes[i], "worker process died (BrokenProcessPool)")
                return
