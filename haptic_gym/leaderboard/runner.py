"""The leaderboard runner: episodes in parallel processes, appended to a resumable results file.

Every finished episode becomes one line of ``<out>/results.jsonl``: the episode's key
(suite, controller, scenario, device, seed, duration), its metrics or its error, the versions it
ran with, the worker's :func:`haptic_gym.provenance.environment` (platform, library versions,
git commit, differences from the lock), and a CRC-32 of the line's content. The file is flushed
and fsynced after every line, so a killed run loses at most the episodes that were still
running. On start the file is read
back: a line that is not valid JSON, lacks a field or fails its CRC (a partial last line, for
instance) is dropped, the file is rewritten without it, and its episode is run again. A record
is reused only if it was produced with the same haptic_gym, MuJoCo and numpy versions; records
of episodes that raised are run again (the code behind a controller may have been fixed).

Episodes run in ``spawn``-context worker processes (each builds its own MuJoCo objects), longest
first, with a tqdm progress bar and time-left estimate on stderr; ``jobs=0`` runs them in the
calling process, ``backend="ray"`` as Ray tasks (:mod:`.ray_backend`).

Example:
    >>> from haptic_gym.leaderboard.runner import run_leaderboard
    >>> from haptic_gym.leaderboard.testing import fake_episode
    >>> import tempfile
    >>> res = run_leaderboard(["tdpa"], quick=True, out=tempfile.mkdtemp(), jobs=0,
    ...                       episode_fn=fake_episode, progress=False)
    >>> res.n_run == len(res.records), res.controller_errors
    (True, {})
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import functools
import hashlib
import json
import math
import multiprocessing as mp
import os
import pickle
import sys
import time
import traceback
import zlib
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path
from typing import Any

from haptic_gym.leaderboard.suite import DEFAULT_SUITE, Episode, Suite, load_suite
from haptic_gym.provenance import environment, package_version

#: Default output folder of ``haptic-gym leaderboard`` (relative to the working directory).
DEFAULT_OUT = Path("haptic_gym_out") / "leaderboard"
#: Name of the results file inside the output folder.
RESULTS_FILE = "results.jsonl"
#: Versions that must match for a stored record to be reused.
MATCHED_VERSIONS = ("haptic_gym", "source", "mujoco", "numpy", "episode_fn")
#: Relative cost of an episode per simulated second, for longest-first scheduling.
CONTROLLER_COST = {"qp": 8.0}

EpisodeFn = Callable[..., Mapping[str, float]]


# ----------------------------------------------------------------------------- versions
@functools.cache
def source_digest() -> str:
    """SHA-256 (16 hex digits) of the installed package's code and data files.

    A stored result is reused only when this matches, so editing a controller, the loop or a
    model file re-runs its episodes even though the version number did not change.
    """
    import haptic_gym

    root = Path(haptic_gym.__file__).resolve().parent
    h = hashlib.sha256()
    from importlib.resources import files as res_files

    # the data packages may live outside root (editable install maps envs/ and agents/)
    bases = [root] + [
        Path(str(res_files(pkg))) for pkg in ("haptic_gym.assets", "haptic_gym.agent_zoo")
    ]
    for base in bases:
        for f in sorted(base.rglob("*")):
            if f.suffix in (".py", ".xml", ".json", ".pth") and "__pycache__" not in f.parts:
                h.update(str(f.relative_to(base)).encode())
                h.update(f.read_bytes())
    return h.hexdigest()[:16]


def episode_fn_spec(episode_fn: str | EpisodeFn | None) -> str:
    """The ``module:function`` name of an episode function (the real one when ``None``)."""
    if episode_fn is None:
        return "haptic_gym.scenarios:run_episode"
    if isinstance(episode_fn, str):
        return episode_fn
    return f"{episode_fn.__module__}:{episode_fn.__qualname__}"


def package_versions(episode_fn: str | EpisodeFn | None = None) -> dict[str, str]:
    """Versions recorded with every result: haptic_gym (and its source digest), mujoco, numpy,
    scipy, python, and the episode function that produced it."""
    import haptic_gym

    out = {"haptic_gym": str(haptic_gym.__version__), "source": source_digest()}
    for dist in ("mujoco", "numpy", "scipy"):
        out[dist] = package_version(dist) or "missing"
    out["python"] = ".".join(map(str, sys.version_info[:3]))
    out["episode_fn"] = episode_fn_spec(episode_fn)
    return out


# ----------------------------------------------------------------------------- episode fns
def default_episode(**kwargs: Any) -> Mapping[str, float]:
    """The real episode: :func:`haptic_gym.scenarios.run_episode`, imported in the worker."""
    from haptic_gym.scenarios import run_episode

    return run_episode(**kwargs)


def resolve_episode_fn(spec: str | EpisodeFn | None) -> EpisodeFn:
    """An episode function from a callable, a ``"module:function"`` path, or ``None`` (real).

    Raises:
        ValueError: for a path that cannot be imported or does not name a callable (one
            line, from :func:`haptic_gym.validation.load_attr`).
    """
    if spec is None:
        return default_episode
    if callable(spec):
        return spec
    from haptic_gym.validation import load_attr

    return load_attr(
        str(spec),
        "episode function",
        _takes_episode_kwargs,
        "a function taking controller, scenario, seed, device and duration keywords",
    )


def _takes_episode_kwargs(fn: object) -> bool:
    import inspect

    if not callable(fn):
        return False
    try:
        inspect.signature(fn).bind(controller="", scenario="", seed=0, device="", duration=1.0)
    except (TypeError, ValueError):
        return False
    return True


def _clean_metrics(m: Any) -> dict[str, float | None]:
    if not isinstance(m, Mapping):
        raise TypeError(f"episode function must return a dict of floats, got {type(m).__name__}")
    out: dict[str, float | None] = {}
    for k, v in m.items():
        x = float(v)
        out[str(k)] = x if math.isfinite(x) else None
    return out


def run_one(episode: Mapping[str, Any], episode_fn: str | EpisodeFn | None = None) -> dict:
    """Run one episode and return its record; never raises for a failing episode.

    Args:
        episode: :meth:`Episode.to_dict` fields.
        episode_fn: See :func:`resolve_episode_fn`.

    Returns:
        The record: the key fields, ``metrics`` (non-finite values as ``None``) or ``None``,
        ``error`` (``"Type: message"``) and ``traceback`` or ``None``, ``versions``,
        ``environment`` (:func:`haptic_gym.provenance.environment`, no physics: the episode's
        env is built inside the episode function), ``wall_time_s`` (s) and ``finished`` (UTC,
        ISO 8601).
    """
    ep = Episode.from_dict(episode)
    t0 = time.perf_counter()
    metrics: dict[str, float | None] | None = None
    error = tb = None
    try:
        fn = resolve_episode_fn(episode_fn)
        metrics = _clean_metrics(
            fn(
                controller=ep.controller,
                scenario=ep.scenario,
                seed=ep.seed,
                device=ep.device,
                duration=ep.duration,
            )
        )
    except Exception as exc:  # the runner records it and goes on
        error = f"{type(exc).__name__}: {exc}"
        tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__)[-6:])
    return {
        **ep.to_dict(),
        "metrics": metrics,
        "error": error,
        "traceback": tb,
        "versions": package_versions(episode_fn),
        "environment": environment(),
        "wall_time_s": time.perf_counter() - t0,
        "finished": datetime.now(timezone.utc).isoformat(timespec="seconds"),
    }


# ----------------------------------------------------------------------------- store
def _crc(rec: Mapping[str, Any]) -> str:
    body = {k: v for k, v in rec.items() if k != "crc"}
    s = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return f"{zlib.crc32(s.encode()):08x}"


def record_key(rec: Mapping[str, Any]) -> tuple[str, str, str, str, int, float]:
    """The key of a stored record (see :meth:`Episode.key`)."""
    return Episode.from_dict(rec).key()


class ResultsStore:
    """The append-only results file (JSON lines, one finished episode each).

    Args:
        path: The ``.jsonl`` file; created with its folder if missing.
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self.repaired = 0  #: bad lines dropped by the last :meth:`load`
        self._fh: Any = None

    def load(self) -> list[dict[str, Any]]:
        """Read every valid record, and rewrite the file without the invalid lines.

        Returns:
            The valid records in file order.
        """
        self.repaired = 0
        if not self.path.exists():
            return []
        raw = self.path.read_bytes()
        good: list[dict[str, Any]] = []
        lines: list[bytes] = []
        for line in raw.split(b"\n"):
            if not line.strip():
                continue
            try:
                rec = json.loads(line)
                if not isinstance(rec, dict) or rec.get("crc") != _crc(rec):
                    raise ValueError("bad checksum")
                record_key(rec)
                if "metrics" not in rec or "error" not in rec:
                    raise ValueError("missing fields")
            except (ValueError, KeyError, TypeError):
                self.repaired += 1
                continue
            good.append(rec)
            lines.append(line)
        if self.repaired or (raw and not raw.endswith(b"\n")):
            tmp = self.path.with_suffix(".jsonl.tmp")
            with open(tmp, "wb") as f:
                f.write(b"".join(ln + b"\n" for ln in lines))
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.path)
        return good

    def append(self, rec: Mapping[str, Any]) -> None:
        """Append one record as a line, then flush and fsync."""
        if self._fh is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = open(self.path, "a", encoding="utf-8")
        body = dict(rec)
        body.pop("crc", None)
        body["crc"] = _crc(body)
        self._fh.write(json.dumps(body, sort_keys=True, allow_nan=False) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        """Close the file (appending reopens it)."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    @contextlib.contextmanager
    def lock(self) -> Iterator[None]:
        """Hold an exclusive lock on ``<path>.lock`` so two runs never write one file.

        Raises:
            RuntimeError: if another process holds it.
        """
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not on POSIX
            yield
            return
        with open(self.path.with_suffix(".lock"), "w") as lf:
            try:
                fcntl.flock(lf, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                raise RuntimeError(
                    f"another leaderboard run is writing {self.path}; wait for it or use --out"
                ) from None
            try:
                yield
            finally:
                fcntl.flock(lf, fcntl.LOCK_UN)


# ----------------------------------------------------------------------------- controllers
def resolve_controllers(names: Sequence[str] | None) -> tuple[list[str], dict[str, str]]:
    """The controllers to run and the ones that cannot be run.

    Args:
        names: Registry names or ``"package.module:Class"`` paths; ``None`` for every registered
            controller (plug-ins that fail to load are reported as broken).

    Returns:
        ``(controllers, errors)``: all names, in order, and ``{name: message}`` for the broken.
    """
    from haptic_gym.passivity import ENTRY_POINT_GROUP, controller_class, list_controllers

    if names is None:
        names = list(list_controllers())
        for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
            if ep.name not in names:
                names.append(ep.name)  # a plug-in that failed to load: report it
    out: list[str] = []
    errors: dict[str, str] = {}
    for n in names:
        n = n.strip()
        if not n or n in out:
            continue
        out.append(n)
        try:
            controller_class(n)
        except Exception as exc:
            errors[n] = f"{type(exc).__name__}: {exc}"
    return out, errors


def check_entries(suite: Suite) -> tuple[Suite, dict[str, str]]:
    """Drop the entries that name an unknown scenario or device setting.

    Returns:
        ``(suite without them, {"scenario/device": message})``; unchanged if
        :mod:`haptic_gym.scenarios` cannot be imported.
    """
    try:
        from haptic_gym.scenarios import DEVICE_SETTINGS, SCENARIOS
    except ImportError:
        return suite, {}
    keep, errors = [], {}
    for e in suite.entries:
        if e.scenario not in SCENARIOS:
            errors[e.label] = f"unknown scenario {e.scenario!r}; known: {', '.join(SCENARIOS)}"
        elif e.device not in DEVICE_SETTINGS:
            errors[e.label] = (
                f"unknown device setting {e.device!r}; known: {', '.join(DEVICE_SETTINGS)}"
            )
        else:
            keep.append(e)
    return replace(suite, entries=tuple(keep)), errors


# ----------------------------------------------------------------------------- backends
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


def _crash_record(ep: Mapping[str, Any], msg: str) -> dict[str, Any]:
    return {
        **ep,
        "metrics": None,
        "error": msg,
        "traceback": None,
        "versions": package_versions(),
        "environment": environment(),
        "wall_time_s": 0.0,
        "finished": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "transient": True,  # not stored: the next run tries again
    }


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
            pool = cf.ProcessPoolExecutor(max_workers=min(jobs, len(todo)), mp_context=ctx)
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
                    yield _crash_record(ep, "worker process died (BrokenProcessPool)")
                return


# ----------------------------------------------------------------------------- run
@dataclass
class RunResult:
    """What a leaderboard run produced.

    Attributes:
        suite: The suite as run (variant applied, broken entries dropped).
        controllers: Controllers asked for, in order.
        controller_errors: ``{controller: message}`` for those that could not be run.
        entry_errors: ``{"scenario/device": message}`` for suite entries that could not be run.
        records: One record per planned episode of the runnable controllers, in plan order.
        results_path: The results file.
        n_reused: Episodes taken from the results file.
        n_run: Episodes run now.
        repaired: Bad lines dropped from the results file.
        wall_time_s: Duration of the run (s).
        versions: :func:`package_versions` of this run.
        environment: :func:`haptic_gym.provenance.environment` of the process that ran it.
        backend: ``"local"`` or ``"ray"``.
        jobs: Worker processes used (0: in-process).
    """

    suite: Suite
    controllers: list[str]
    controller_errors: dict[str, str]
    entry_errors: dict[str, str]
    records: list[dict[str, Any]]
    results_path: Path
    n_reused: int = 0
    n_run: int = 0
    repaired: int = 0
    wall_time_s: float = 0.0
    versions: dict[str, str] = field(default_factory=dict)
    environment: dict[str, Any] = field(default_factory=dict)
    backend: str = "local"
    jobs: int = 0

    def scores(self) -> Any:
        """Score the records (:func:`haptic_gym.leaderboard.scoring.score`)."""
        from haptic_gym.leaderboard.scoring import score

        return score(
            self.records,
            self.suite,
            self.controllers,
            self.controller_errors,
            self.versions,
            self.environment,
        )


def prepare_suite(
    suite: str | Suite = DEFAULT_SUITE, seeds: int | None = None, quick: bool = False
) -> tuple[Suite, dict[str, str]]:
    """Load a suite, apply ``--quick`` / ``--seeds``, drop (and report) broken entries."""
    s = suite if isinstance(suite, Suite) else load_suite(suite, check_names=False)
    if quick:
        s = s.quick_variant()
    if seeds is not None:
        s = s.with_seeds(seeds)
    return check_entries(s)


def _cost(ep: Episode) -> float:
    return ep.duration * CONTROLLER_COST.get(ep.controller, 1.0)


def run_leaderboard(
    controllers: Sequence[str] | None = None,
    suite: str | Suite = DEFAULT_SUITE,
    seeds: int | None = None,
    out: str | os.PathLike = DEFAULT_OUT,
    jobs: int | None = None,
    backend: str = "local",
    address: str | None = None,
    quick: bool = False,
    episode_fn: str | EpisodeFn | None = None,
    progress: bool = True,
    fresh: bool = False,
) -> RunResult:
    """Run every controller over a suite, resuming from ``<out>/results.jsonl``.

    Args:
        controllers: Names or ``"package.module:Class"`` paths; ``None`` for all registered.
        suite: Suite name (``suite-v0``), path to a suite ``.json``, or a :class:`Suite`.
        seeds: Seeds per entry (see :meth:`Suite.with_seeds`); ``None`` keeps the suite's.
        out: Output folder; the results file lives there.
        jobs: Worker processes (``None``: one per core; 0: in this process); Ray: CPUs of a
            local instance.
        backend: ``"local"`` or ``"ray"``.
        address: Ray cluster address (``backend="ray"``); ``None`` starts a local instance.
        quick: Run the suite's ``--quick`` variant (short, one seed; a smoke test).
        episode_fn: The episode function (see :func:`resolve_episode_fn`); for tests and
            custom studies. Must be picklable (module level) for worker processes.
        progress: Show a tqdm progress bar with the time left on stderr.
        fresh: Ignore (but keep) the stored results and run everything again.

    Returns:
        The :class:`RunResult`; ``.scores()`` scores it.

    Raises:
        SuiteError: if the suite cannot be loaded.
        ValueError: for an unknown backend.
        RuntimeError: if another run holds the results file.
    """
    if backend not in ("local", "ray"):
        raise ValueError(f"backend must be 'local' or 'ray', got {backend!r}")
    if isinstance(episode_fn, str):
        resolve_episode_fn(episode_fn)  # a bad path is refused before anything runs
    if backend == "ray":
        from haptic_gym.leaderboard.ray_backend import check_ray

        check_ray(address)
    t0 = time.perf_counter()
    s, entry_errors = prepare_suite(suite, seeds, quick)
    names, cerr = resolve_controllers(controllers)
    runnable = [c for c in names if c not in cerr]
    plan = s.episodes(runnable)
    versions = package_versions(episode_fn)
    if jobs is None:
        jobs = os.cpu_count() or 1
    store = ResultsStore(Path(out) / RESULTS_FILE)
    with store.lock():
        done: dict[tuple, dict[str, Any]] = {}
        for rec in store.load():
            same = all(rec.get("versions", {}).get(k) == versions[k] for k in MATCHED_VERSIONS)
            if same and not fresh and not rec.get("error"):
                done[record_key(rec)] = rec
        pending = sorted((ep for ep in plan if ep.key() not in done), key=lambda e: (-_cost(e), e))
        n_reused = len(plan) - len(pending)
        results: dict[tuple, dict[str, Any]] = {}
        bar = None
        if progress and plan:
            from tqdm import tqdm

            bar = tqdm(
                total=len(plan),
                initial=n_reused,
                unit="ep",
                desc=f"{s.name}",
                dynamic_ncols=True,
                file=sys.stderr,
            )
        try:
            eps = [ep.to_dict() for ep in pending]
            if backend == "ray":
                from haptic_gym.leaderboard.ray_backend import iter_ray

                it = iter_ray(eps, episode_fn, address=address, num_cpus=jobs or None)
            else:
                it = iter_local(eps, episode_fn, jobs)
            for rec in it:
                if not rec.get("transient"):
                    store.append(rec)
                results[record_key(rec)] = rec
                if bar is not None:
                    bar.set_postfix_str(f"{rec['controller']} {rec['scenario']}", refresh=False)
                    bar.update()
        finally:
            store.close()
            if bar is not None:
                bar.close()
    got = [results.get(ep.key()) or done.get(ep.key()) for ep in plan]
    records = [r for r in got if r is not None]
    return RunResult(
        suite=s,
        controllers=names,
        controller_errors=cerr,
        entry_errors=entry_errors,
        records=records,
        results_path=store.path,
        n_reused=n_reused,
        n_run=len(pending),
        repaired=store.repaired,
        wall_time_s=time.perf_counter() - t0,
        versions=versions,
        environment=environment(),
        backend=backend,
        jobs=jobs,
    )
