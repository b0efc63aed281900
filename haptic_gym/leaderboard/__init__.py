"""The leaderboard: score passivity controllers on a versioned scenario suite.

Modules: :mod:`.suite` (suites as data in ``envs/``), :mod:`.plan` (controllers, entries,
order), :mod:`.runner` (the run, on :mod:`haptic_gym.harness`'s process pool or Ray backend and
its resumable results file), :mod:`.scoring` (bootstrap intervals,
safety gate, normalized score, one ranking), :mod:`.aggregate` (IQM, stratified bootstrap,
probability of improvement, performance profiles), :mod:`.report` (Markdown, CSV, JSON),
:mod:`.report_text` (the text every report shares), :mod:`.figures` (PNG figures),
:mod:`.page` (the self-contained HTML results page), :mod:`.bench` (episodes per minute),
:mod:`.verify` (re-run a sample of a results file and compare within the suite's tolerances),
:mod:`.crosscheck` (two runs on two libm paths) and :mod:`.testing` (a physics-free episode and
misbehaving controllers for tests).
The command line is :mod:`haptic_gym.cli.leaderboard`. See ``docs/leaderboard.md``.

Example:
    >>> from haptic_gym.leaderboard import load_suite
    >>> load_suite("suite-v0").version
    0
"""

from haptic_gym.harness.episode import Episode
from haptic_gym.leaderboard.runner import RunResult, run_leaderboard
from haptic_gym.leaderboard.suite import Suite, SuiteEntry, SuiteError, load_suite

__all__ = [
    "Episode",
    "RunResult",
    "Suite",
    "SuiteEntry",
    "SuiteError",
    "load_suite",
    "run_leaderboard",
]
