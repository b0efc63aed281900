"""The leaderboard run: plan, run the pending episodes (processes or Ray), store, report progress.

Every finished episode becomes one line of ``<out>/results.jsonl``: the episode's key
(suite, controller, scenario, device, seed, duration, sensing), its metrics or its error, the
versions it ran with, and a SHA-256 of the record's canonical form. The file is flushed and
fsynced after every line, so a killed run loses at most the episodes that were still running. On
start the file is read back: a line that is not valid JSON, lacks a field or fails its digest (a
partial last line, for instance) is moved to ``results.jsonl.rejected``, the file is rewritten
without it, and its episode is run again. A record is reused only if it was produced with the
same haptic_gym (and source digest), MuJoCo and numpy versions and, for a plug-in PC, the same
plug-in source (:func:`~haptic_gym.harness.versions.controller_source`);
records of episodes that raised are run again (the code behind a controller may have been
fixed).

Episodes run in ``spawn``-context worker processes (each builds its own MuJoCo objects), longest
first, with a tqdm progress bar and time-left estimate on stderr; ``jobs=0`` runs them in the
calling process, ``backend="ray"`` as Ray tasks.

The leaderboard's own pieces are :mod:`.plan` (controllers, entries, order) and :mod:`.suite`;
the rest is the run harness every study shares (:mod:`haptic_gym.harness`): the episode and
what one worker runs (:mod:`~haptic_gym.harness.episode`), the backends
(:mod:`~haptic_gym.harness.pool`, :mod:`~haptic_gym.harness.ray_backend`), the results file
(:mod:`~haptic_gym.harness.store`), what a record was produced with
(:mod:`~haptic_gym.harness.versions`) and the resume-run-store loop
(:mod:`~haptic_gym.harness.run`).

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

import contextlib
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from haptic_gym.harness.episode import EpisodeFn, episode_physics, resolve_episode_fn
from haptic_gym.harness.run import check_backend, progress_bar, reusable, run_pending
from haptic_gym.harness.store import RESULTS_FILE, ResultsStore, record_key
from haptic_gym.harness.versions import package_versions
from haptic_gym.leaderboard.plan import (
    episode_cost,
    prepare_suite,
    reference_field,
    resolve_controllers,
)
from haptic_gym.leaderboard.suite import DEFAULT_SUITE, Suite, SuiteEntry
from haptic_gym.passivity.isolation import IsolationSettings, is_builtin, using
from haptic_gym.provenance import environment

#: Default output folder of ``haptic-gym leaderboard`` (relative to the working directory).
DEFAULT_OUT = Path("haptic_gym_out") / "leaderboard"


@dataclass
class RunResult:
    """What a leaderboard run produced.

    Attributes:
        suite: The suite as run (variant applied, broken entries dropped).
        controllers: Controllers run: the reference field, then the entries asked for that
            are not in it, in order.
        field: The reference field every cell is scored against (:func:`.plan.reference_field`
            unless the caller gave another), run or reused like any other controller.
        controller_errors: ``{controller: message}`` for those that could not be run.
        entry_errors: ``{"scenario/device": message}`` for suite entries that could not be run.
        skipped: ``{label: reason}`` for cells this environment cannot run (an optional extra
            is missing); they are left out of the suite as run, so no controller is charged.
        records: One record per planned episode of the runnable controllers, in plan order.
        results_path: The results file.
        n_reused: Episodes taken from the results file.
        n_run: Episodes run now.
        repaired: Bad lines dropped from the results file.
        n_scored: Episodes that finished without error or divergence (0: nothing was scored).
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
    skipped: dict[str, str] = field(default_factory=dict)
    n_reused: int = 0
    n_run: int = 0
    repaired: int = 0
    n_scored: int = 0
    wall_time_s: float = 0.0
    versions: dict[str, str] = field(default_factory=dict)
    environment: dict[str, Any] = field(default_factory=dict)
    backend: str = "local"
    jobs: int = 0
    field: list[str] = field(default_factory=list)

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
            field=self.field,
        )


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
    sensing: str | None = None,
    duration: float | None = None,
    cells: Sequence[str] | None = None,
    refine: int | None = None,
    field: Sequence[str] | None = None,
    isolation: IsolationSettings | None = None,
    agents: Sequence[str] | None = None,
) -> RunResult:
    """Run every controller over a suite, resuming from ``<out>/results.jsonl``.

    The reference field (``field``, by default every built-in PC) is always run with the
    controllers asked for: its episodes are reused from ``<out>/results.jsonl`` where they are
    stored with the same versions, else run, so a run of one plug-in scores it against the same
    field as a run of everything, gated against ``none``.

    Args:
        controllers: Names or ``"package.module:Class"`` paths (``all``: every built-in);
            ``None`` for all registered. They are added to the field's run.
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
        sensing: The device's sensing preset in every episode (``None``: the suite's, ideal
            for the shipped suites); another preset names the suite ``<name>+<sensing>``
            (suite-v2, which holds both, keeps that preset's cells).
        duration: Every episode this long (s); names the suite ``<name>+<duration>s``.
        cells: Only the cells any of these names or globs selects
            (:meth:`~haptic_gym.leaderboard.suite.SuiteEntry.matches`); ``<name>+cells``.
        refine: Run on the suite's physics refined this many times
            (:meth:`~haptic_gym.leaderboard.suite.Suite.with_refinement`);
            ``<name>+refine<N>``, stored under that name.
        field: The reference field (``None``: :func:`.plan.reference_field`); for tests and
            custom studies.
        isolation: How plug-in PCs run (:class:`~haptic_gym.passivity.isolation.
            IsolationSettings`); ``None``: each in a process of its own with the default
            deadlines, its output in ``<out>/plugin-logs/``. Built-in PCs always run here,
            compiled.
        agents: Trained operators' card files to add as cells (``agent:<card>``, see
            :meth:`~haptic_gym.leaderboard.suite.Suite.with_agents`); ``<name>+agents``.

    Returns:
        The :class:`RunResult`; ``.scores()`` scores it.

    Raises:
        SuiteError: if the suite cannot be loaded.
        ValueError: for an unknown backend.
        RuntimeError: if another run holds the results file.
    """
    check_backend(backend, address)
    if isinstance(episode_fn, str):
        resolve_episode_fn(episode_fn)  # a bad path is refused before anything runs
    t0 = time.perf_counter()
    s, entry_errors, skipped = prepare_suite(
        suite, seeds, quick, sensing, duration, cells, refine, agents
    )
    if isolation is None:
        isolation = IsolationSettings(log_dir=str(Path(out) / "plugin-logs"))
    isolate = isolation.mode == "process"
    ref = list(reference_field() if field is None else dict.fromkeys(field))
    with using(isolation):
        asked, cerr = resolve_controllers(controllers, isolate=isolate)
        names, more_err = resolve_controllers([*ref, *asked], isolate=isolate)
    cerr |= more_err
    ref = [c for c in ref if c not in cerr]
    runnable = [c for c in names if c not in cerr]
    plan = s.episodes(runnable)
    versions = package_versions(episode_fn)
    if jobs is None:
        jobs = os.cpu_count() or 1
    store = ResultsStore(Path(out) / RESULTS_FILE)
    with store.lock():
        done = reusable(store, versions, fresh)
        # a plug-in's records are reused only from a run that isolated it the same way
        done = {
            k: r
            for k, r in done.items()
            if is_builtin(r["controller"]) or r.get("isolation") == isolation.mode
        }
        pending = sorted(
            (ep for ep in plan if ep.key() not in done), key=lambda e: (-episode_cost(e), e)
        )
        n_reused = len(plan) - len(pending)
        results: dict[tuple, dict[str, Any]] = {}
        skipped_now: dict[str, str] = {}
        bar = progress_bar(len(plan), n_reused, "ep", s.name, enabled=progress)
        phys = {"physics": dict(s.physics)} if s.physics else {}
        iso = {"isolation": isolation.to_dict()}
        eps = [ep.to_dict() | phys | ({} if is_builtin(ep.controller) else iso) for ep in pending]
        run = run_pending(
            store,
            eps,
            episode_fn,
            jobs,
            backend,
            address,
            bar,
            label=lambda rec: f"{rec['controller']} {rec['scenario']}",
        )
        with contextlib.closing(run):
            for rec in run:
                if rec.get("skipped"):  # a worker without an optional extra: no failure
                    skipped_now[_label(rec)] = rec["skipped"]
                else:
                    results[record_key(rec)] = rec
    if skipped_now:
        s = s.without(skipped_now)
        skipped.update(skipped_now)
    keep = {(e.scenario, e.device, e.sensing) for e in s.entries}
    got = [results.get(ep.key()) or done.get(ep.key()) for ep in plan]
    records = [r for r in got if r is not None and _cell(r) in keep]
    return RunResult(
        suite=s,
        controllers=names,
        controller_errors=cerr,
        entry_errors=entry_errors,
        records=records,
        results_path=store.path,
        skipped=skipped,
        n_reused=n_reused,
        n_run=len(pending) - sum(1 for ep in pending if _cell(ep.to_dict()) not in keep),
        repaired=store.repaired,
        n_scored=sum(1 for r in records if is_scored(r)),
        wall_time_s=time.perf_counter() - t0,
        versions=versions,
        environment=environment(physics=episode_physics(s.sensing, s.physics)),
        backend=backend,
        jobs=jobs,
        field=ref,
    )


def _cell(rec: dict[str, Any]) -> tuple[str, str, str]:
    return (rec["scenario"], rec["device"], rec.get("sensing", "ideal"))


def _label(rec: dict[str, Any]) -> str:
    """The cell label of a record (:attr:`SuiteEntry.label`)."""
    sc, dev, sn = _cell(rec)
    return SuiteEntry(sc, dev, 0.0, (), sn).label


def is_scored(rec: dict[str, Any]) -> bool:
    """Whether a record counts as a scored episode: metrics, no error, not diverged."""
    met = rec.get("metrics")
    return bool(isinstance(met, dict) and not rec.get("error") and not met.get("diverged"))
