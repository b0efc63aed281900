"""``haptic-gym leaderboard`` (and ``haptic-gym bench leaderboard``).

``haptic_gym.cli.build_parser`` calls :func:`add_leaderboard_parser` with its sub-parsers.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

from haptic_gym.leaderboard.runner import DEFAULT_OUT
from haptic_gym.leaderboard.suite import (
    DEFAULT_SUITE,
    MAX_DURATION_S,
    MAX_REFINE,
    MAX_SEEDS,
    SuiteError,
)
from haptic_gym.passivity.isolation import IsolationSettings
from haptic_gym.validation import ConfigError, arg_float, arg_int, arg_out_dir


def _names(text: str, flag: str = "--controllers") -> list[str]:
    """``--controllers A,B`` (or ``--cells``): a non-empty list of non-empty names."""
    items = [x.strip() for x in text.split(",")]
    if not text.strip() or not all(items):
        raise ConfigError(f"{flag} must be comma-separated names, got {text!r}")
    return items


#: Largest ``--jobs`` (``--seeds``, episodes per suite entry, is capped at the suite files'
#: ``MAX_SEEDS``).
MAX_JOBS = 1024

#: The report whose suite name says which suite a folder's reports are of.
REPORT_JSON = "leaderboard.json"


def reports_suite(out: Path) -> str | None:
    """The suite (its base name, without ``+variant`` suffixes) whose reports ``out`` holds
    (``out/leaderboard.json``'s ``suite.records_as``); ``None`` if it holds none, or none
    that can be read."""
    import json

    path = out / REPORT_JSON
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    block = data.get("suite") if isinstance(data, dict) else None
    if not isinstance(block, dict):
        return None
    name = block.get("records_as") or block.get("suite")
    return name.split("+")[0] if isinstance(name, str) and name else None


def check_out_suite(out: Path, suite: str, force: bool) -> None:
    """Refuse to write ``suite``'s reports over another suite's in ``out``.

    Raises:
        ConfigError: naming the suite the folder holds and the two ways on (another
            ``--out``, or ``--force`` to overwrite them).
    """
    from haptic_gym.leaderboard.suite import load_suite

    held = reports_suite(out)
    if held is None or force:
        return
    want = load_suite(suite, check_names=False).record_name.split("+")[0]
    if held != want:
        raise ConfigError(
            f"--out {str(out)!r} holds the reports of {held}, not {want}: give another "
            f"--out for {want} (its records would share that results.jsonl), or --force to "
            "overwrite those reports"
        )


def _isolation(args: argparse.Namespace, out: Path) -> Any:
    """The plug-in isolation settings of ``--trusted-plugins``, ``--plugin-call-timeout``,
    ``--plugin-episode-timeout``; the children's output goes to ``<out>/plugin-logs/``."""
    from haptic_gym.passivity.isolation import IsolationSettings

    return IsolationSettings(
        mode="in-process" if args.trusted_plugins else "process",
        call_timeout=args.plugin_call_timeout,
        episode_timeout=args.plugin_episode_timeout,
        log_dir=str(out / "plugin-logs"),
    )


def run_cli(args: argparse.Namespace) -> int:
    """Run the leaderboard, print the Markdown table, write the reports.

    Returns:
        0 if at least one episode was scored, 1 if none was (every episode failed, diverged
        or was skipped), 2 for a bad suite or a results file in use, 130 if interrupted
        (finished episodes are kept).
    """
    from haptic_gym.leaderboard.report import (
        field_text,
        header_line,
        lock_note,
        markdown_table,
        problems_markdown,
        quick_note,
        ranking_text,
        write_reports,
    )
    from haptic_gym.leaderboard.runner import run_leaderboard

    out = Path(args.out)
    if args.controllers is not None:
        _names(args.controllers)
    cells = None if args.cells is None else _names(args.cells, "--cells")
    agents = None if args.agents is None else _names(args.agents, "--agents")
    if args.address is not None and args.backend != "ray":
        raise ConfigError(f"--address {args.address!r} needs --backend ray")
    check_out_suite(out, args.suite, args.force)
    try:
        res = run_leaderboard(
            controllers=None if args.controllers is None else _names(args.controllers),
            suite=args.suite,
            seeds=args.seeds,
            out=out,
            jobs=args.jobs,
            backend=args.backend,
            address=args.address,
            quick=args.quick,
            episode_fn=args.episode_fn,
            progress=not args.no_progress,
            fresh=args.fresh,
            sensing=args.sensing,
            duration=args.duration,
            cells=cells,
            refine=args.refine,
            isolation=_isolation(args, out),
            agents=agents,
        )
    except (SuiteError, RuntimeError) as exc:
        print(f"haptic-gym leaderboard: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            f"\ninterrupted: finished episodes are kept in {out / 'results.jsonl'}; "
            "run the same command again to resume",
            file=sys.stderr,
        )
        return 130
    if not res.suite.entries:  # every cell skipped or broken: nothing to score
        for label, why in {**res.entry_errors, **res.skipped}.items():
            print(f"cell {label} {why}", file=sys.stderr)
        print("haptic-gym leaderboard: nothing was scored (no cell can run)", file=sys.stderr)
        return 1
    scores = res.scores()
    run = {
        "episodes run": res.n_run,
        "episodes reused from results.jsonl": res.n_reused,
        "bad lines repaired": res.repaired,
        "cells skipped": len(res.skipped),
        "episodes scored": res.n_scored,
        "wall time (s)": round(res.wall_time_s, 1),
        "backend": res.backend,
        "processes": res.jobs,
        "python": res.versions.get("python", "?"),
        "scipy": res.versions.get("scipy", "?"),
    }
    if lock_note(scores):
        print(lock_note(scores))
    if quick_note(scores):
        print(quick_note(scores))
        print()
    print(header_line(scores))
    print()
    print(field_text(scores))
    print()
    print(markdown_table(scores))
    print()
    print(ranking_text(scores))
    probs = problems_markdown(scores, res.entry_errors)
    if probs:
        print("\nBroken entries:\n" + probs)
    for label, why in res.skipped.items():
        print(f"cell {label} {why}", file=sys.stderr)
    paths = write_reports(scores, out, res.entry_errors, run, figures=not args.no_figures)
    if res.repaired:
        print(
            f"{res.results_path}: {res.repaired} damaged line{'s' * (res.repaired != 1)} moved "
            f"to {res.results_path.name}.rejected (with the time and the reason), not deleted",
            file=sys.stderr,
        )
    print(
        f"\n{res.results_path}: {res.repaired} bad line{'s' * (res.repaired != 1)} repaired, "
        f"{res.n_reused} episodes reused, {res.n_run} run, {len(res.skipped)} cells skipped; "
        f"{res.n_scored} episodes scored; {res.wall_time_s:.1f} s; "
        f"reports in {out}/ ({', '.join(p.name for p in paths.values())})",
        file=sys.stderr,
    )
    if not res.n_scored:
        print(
            "haptic-gym leaderboard: nothing was scored (every episode failed, diverged or "
            "was skipped)",
            file=sys.stderr,
        )
        return 1
    return 0


def add_leaderboard_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``leaderboard`` sub-command (and ``bench leaderboard`` if ``bench`` exists).

    Args:
        sub: The ``add_subparsers()`` object of ``haptic-gym``'s parser.

    Returns:
        The ``leaderboard`` parser.
    """
    p = sub.add_parser(
        "leaderboard",
        help="rank passivity controllers on a versioned scenario suite",
        description=(
            "Run every registered controller (or those named) over a scenario suite, several "
            "seeds each, in parallel processes; print a ranked Markdown table and write CSV, "
            "JSON and figures. Finished episodes go to OUT/results.jsonl as they finish; run "
            "the same command again to resume an interrupted run."
        ),
    )
    p.add_argument(
        "--controllers",
        metavar="A,B,...",
        help="registry names or package.module:Class paths, added to the reference field "
        "(every built-in PC, always run or reused from OUT); 'all' names every built-in "
        "(default: every registered one)",
    )
    p.add_argument(
        "--suite", default=DEFAULT_SUITE, help=f"suite name or .json path (default {DEFAULT_SUITE})"
    )
    p.add_argument(
        "--seeds",
        type=arg_int(1, MAX_SEEDS),
        metavar="N",
        help=f"seeds per entry, 1 to {MAX_SEEDS} (default: the suite's)",
    )
    p.add_argument(
        "--out",
        type=arg_out_dir,
        default=str(DEFAULT_OUT),
        metavar="DIR",
        help=f"output folder (default {DEFAULT_OUT})",
    )
    p.add_argument(
        "--jobs",
        type=arg_int(0, MAX_JOBS),
        metavar="N",
        help="worker processes (default: one per core; 0: none)",
    )
    p.add_argument("--backend", choices=["local", "ray"], default="local")
    p.add_argument(
        "--address",
        help="Ray cluster address, host:port or ray://host:port (--backend ray; default: "
        "local Ray); refused if it does not answer within 10 s",
    )
    p.add_argument(
        "--sensing",
        choices=["ideal", "realistic"],
        default=None,
        help="a suite with one preset (v0, v1): every cell under this one, as <name>+<preset>; "
        "suite-v2, which holds both: only this preset's cells (default: the suite's)",
    )
    p.add_argument(
        "--cells",
        metavar="PAT,...",
        help="only the cells these scenario, device or sensing names or globs select "
        "(a pattern with / matches scenario/device/sensing, e.g. 'agent:*', "
        "'approach-hold/equal', '*/*/realistic'); the suite runs as <name>+cells",
    )
    p.add_argument(
        "--agents",
        metavar="CARD,...",
        help="add a cell agent:<card> for each trained operator's card file (.json with its "
        ".pth; what haptic-gym stress and train-operator write), on the card's motor preset "
        "and length, under each sensing preset of the suite; the suite runs as <name>+agents",
    )
    p.add_argument(
        "--duration",
        type=arg_float(lo=0.0, hi=MAX_DURATION_S, lo_open=True, unit="s"),
        metavar="S",
        help=f"every episode this long, in s: whole 4 ms operator steps, at most "
        f"{MAX_DURATION_S:g} s; the suite runs as <name>+<S>s",
    )
    p.add_argument(
        "--refine",
        type=arg_int(1, MAX_REFINE),
        metavar="N",
        help="run on the suite's physics refined N times (substeps x N per tick, at most "
        f"{MAX_REFINE}): the check that a ranking holds on finer physics; the suite runs as "
        "<name>+refine<N>, stored under that name",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="smoke test: the suite's quick variant (0.5 s episodes, one seed); its cells and "
        "gate verdicts are not the full suite's, and its reports say so",
    )
    p.add_argument("--fresh", action="store_true", help="ignore stored results, run all again")
    p.add_argument(
        "--force",
        action="store_true",
        help="write this suite's reports over another suite's in --out (refused without it)",
    )
    defaults = IsolationSettings()
    p.add_argument(
        "--plugin-call-timeout",
        type=arg_float(0.0, 3600.0, lo_open=True, unit="s"),
        default=defaults.call_timeout,
        metavar="S",
        help="a plug-in PC's deadline per call (reset or tick), in seconds; one that misses "
        f"it fails its episode (default {defaults.call_timeout:g})",
    )
    p.add_argument(
        "--plugin-episode-timeout",
        type=arg_float(0.0, 86400.0, lo_open=True, unit="s"),
        default=defaults.episode_timeout,
        metavar="S",
        help="a plug-in PC's wall-clock limit per episode, in seconds (default "
        f"{defaults.episode_timeout:g})",
    )
    p.add_argument(
        "--trusted-plugins",
        action="store_true",
        help="run plug-in PCs in the scoring processes instead of one process each (your own "
        "code only: faster, not isolated; their rows are marked in-process on every report)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument(
        "--episode-fn",
        metavar="MOD:FUNC",
        help="advanced: replacement episode function (e.g. haptic_gym.leaderboard.testing:"
        "fake_episode for a physics-free dry run)",
    )
    p.set_defaults(func=run_cli)
    sub_lb = p.add_subparsers(dest="leaderboard_command", metavar="{verify,crosscheck}")
    v = sub_lb.add_parser(
        "verify",
        help="re-run a random sample of a results file's episodes and check its numbers",
        description=(
            "Re-run a seeded random sample of DIR/results.jsonl's episodes here and report, "
            "per metric, whether the stored values agree with the re-run within the suite's "
            "tolerances. With --against REFERENCE instead of DIR: re-run the reference's "
            "(controller, cell) pairs here and judge each one episode by episode where the "
            "suite measured it deterministic across libm paths, by its seed mean where it is "
            "chaotic (docs/leaderboard.md, 'Reproducing the published numbers'). DIR's file is "
            "checked first: every line's SHA-256 and the file's SHA-256 against the header of "
            "DIR/leaderboard.json (or --sha256); a file that fails is refused without re-running. "
            "Exit status 0 if everything agrees, 1 on a refused file or any disagreement, 2 if "
            "there is no results file."
        ),
    )
    v.add_argument(
        "dir", metavar="DIR", nargs="?", help="a leaderboard output folder (or results.jsonl)"
    )
    v.add_argument(
        "--against",
        metavar="REFERENCE",
        help="a reference results file (.jsonl or .jsonl.gz, e.g. the committed "
        "docs/reference/suite-v3.jsonl.gz) to reproduce here, instead of DIR",
    )
    v.add_argument(
        "--controllers",
        dest="verify_controllers",
        metavar="A,B,...",
        help="with --against: only these controllers' pairs",
    )
    v.add_argument(
        "--sample",
        type=arg_int(1, 1_000_000),
        default=None,
        metavar="N",
        help="episodes to re-run (default 10; all if fewer); with --against, (controller, "
        "cell) pairs, every seed of each (default: every pair)",
    )
    v.add_argument(
        "--all",
        dest="verify_all",
        action="store_true",
        help="re-run every episode of DIR (instead of a sample; docs/leaderboard.md says what "
        "it costs)",
    )
    v.add_argument(
        "--sha256",
        dest="verify_sha256",
        metavar="HEX",
        help="the SHA-256 the results file must have (e.g. published with a submission)",
    )
    v.add_argument(
        "--seed", type=arg_int(0, 2**32 - 1), default=0, metavar="S", help="sample seed (0)"
    )
    v.add_argument(
        "--suite",
        dest="verify_suite",
        default=None,
        metavar="SUITE",
        help="suite whose tolerances apply (default: the installed suite the records name)",
    )
    v.add_argument(
        "--jobs",
        dest="verify_jobs",
        type=arg_int(0, MAX_JOBS),
        default=0,
        metavar="N",
        help="worker processes (default 0: in this process)",
    )
    v.add_argument(
        "--episode-fn",
        dest="verify_episode_fn",
        metavar="MOD:FUNC",
        help="advanced: the episode function the results were made with",
    )
    v.set_defaults(func=verify_cli)
    x = sub_lb.add_parser(
        "crosscheck",
        help="compare two runs of one suite (e.g. under two libm paths): chaotic cells, "
        "ranking, gate verdicts",
        description=(
            "Compare two leaderboard runs of one suite, typically the same command on two "
            "libm paths (run B under GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA): which "
            "(controller, cell) pairs are chaotic (an episode moved beyond the suite's verify "
            "tolerances), how far their cell means moved against their intervals, and whether "
            "the ranking and every gate verdict are the same. Exit status 0 if they are, 1 if "
            "not, 2 for a missing file."
        ),
    )
    x.add_argument("run_a", metavar="A", help="run A: a leaderboard folder or results file")
    x.add_argument("run_b", metavar="B", help="run B, likewise")
    x.add_argument(
        "--write-suite",
        metavar="SUITE.json",
        help="record the chaotic pairs in this suite file (key libm_chaotic)",
    )
    x.add_argument("--out", dest="crosscheck_out", metavar="FILE.md", help="also write the report")
    x.set_defaults(func=crosscheck_cli)
    return p


def verify_cli(args: argparse.Namespace) -> int:
    """``haptic-gym leaderboard verify DIR`` or ``verify --against REFERENCE``: 0 if it agrees,
    1 if not, 2 no file."""
    from haptic_gym.leaderboard.verify import verify_against_cli_run, verify_cli_run

    if (args.dir is None) == (args.against is None):
        raise ConfigError("leaderboard verify needs either DIR or --against REFERENCE, not both")
    if args.against is not None:
        if args.verify_all or args.verify_sha256:
            raise ConfigError("--all and --sha256 apply to verify DIR only")
        ctrls = None if args.verify_controllers is None else _names(args.verify_controllers)
        code, text = verify_against_cli_run(
            args.against,
            args.sample,
            args.seed,
            args.verify_suite,
            args.verify_episode_fn,
            args.verify_jobs,
            ctrls,
        )
    else:
        if args.verify_controllers is not None:
            raise ConfigError("--controllers applies to verify --against only")
        if args.verify_all and args.sample is not None:
            raise ConfigError("verify takes --sample N or --all, not both")
        code, text = verify_cli_run(
            args.dir,
            None if args.verify_all else 10 if args.sample is None else args.sample,
            args.seed,
            args.verify_suite,
            args.verify_episode_fn,
            args.verify_jobs,
            args.verify_sha256,
        )
    print(text, file=sys.stderr if code == 2 else sys.stdout)
    return code


def crosscheck_cli(args: argparse.Namespace) -> int:
    """``haptic-gym leaderboard crosscheck A B``: 0 same ranking and gates, 1 not, 2 no file."""
    from haptic_gym.leaderboard.crosscheck import compare_runs, write_suite_block

    try:
        check = compare_runs(args.run_a, args.run_b)
    except (FileNotFoundError, SuiteError, ValueError) as exc:
        print(f"haptic-gym leaderboard crosscheck: {exc}", file=sys.stderr)
        return 2
    text = check.markdown()
    print(text)
    if args.crosscheck_out:
        Path(args.crosscheck_out).write_text(text + "\n", encoding="utf-8")
    if args.write_suite:
        write_suite_block(check, args.write_suite)
        print(f"\n{args.write_suite}: libm_chaotic written", file=sys.stderr)
    return 0 if check.ok else 1


def bench_cli(args: argparse.Namespace) -> int:
    """``haptic-gym bench leaderboard``: episodes per minute with 1 and 2 processes."""
    from haptic_gym.leaderboard.bench import bench_leaderboard

    n = max(4, int(os.environ.get("HAPTIC_GYM_BENCH_EPISODES", "8")))
    print(bench_leaderboard(n_episodes=n, duration=args.seconds)["markdown"])
    return 0
