"""``haptic-gym leaderboard`` (and ``haptic-gym bench leaderboard``).

``haptic_gym.cli.build_parser`` calls :func:`add_leaderboard_parser` with its sub-parsers.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from haptic_gym.leaderboard.runner import DEFAULT_OUT
from haptic_gym.leaderboard.suite import DEFAULT_SUITE, MAX_DURATION_S, MAX_REFINE, SuiteError
from haptic_gym.validation import ConfigError, arg_float, arg_int, arg_out_dir


def _names(text: str, flag: str = "--controllers") -> list[str]:
    """``--controllers A,B`` (or ``--cells``): a non-empty list of non-empty names."""
    items = [x.strip() for x in text.split(",")]
    if not text.strip() or not all(items):
        raise ConfigError(f"{flag} must be comma-separated names, got {text!r}")
    return items


#: Largest ``--seeds`` (episodes per suite entry) and ``--jobs``.
MAX_SEEDS = 1000
MAX_JOBS = 1024


def run_cli(args: argparse.Namespace) -> int:
    """Run the leaderboard, print the Markdown table, write the reports.

    Returns:
        0 if at least one episode was scored, 1 if none was (every episode failed, diverged
        or was skipped), 2 for a bad suite or a results file in use, 130 if interrupted
        (finished episodes are kept).
    """
    from haptic_gym.leaderboard.report import (
        header_line,
        lock_note,
        markdown_table,
        problems_markdown,
        ranking_text,
        write_reports,
    )
    from haptic_gym.leaderboard.runner import run_leaderboard

    out = Path(args.out)
    if args.controllers is not None:
        _names(args.controllers)
    cells = None if args.cells is None else _names(args.cells, "--cells")
    if args.address is not None and args.backend != "ray":
        raise ConfigError(f"--address {args.address!r} needs --backend ray")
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
    print(header_line(scores))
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
        help="registry names or package.module:Class paths (default: every registered one)",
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
        help="smoke test: the suite's quick variant (0.5 s episodes, one seed)",
    )
    p.add_argument("--fresh", action="store_true", help="ignore stored results, run all again")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument(
        "--episode-fn",
        metavar="MOD:FUNC",
        help="advanced: replacement episode function (e.g. haptic_gym.leaderboard.testing:"
        "fake_episode for a physics-free dry run)",
    )
    p.set_defaults(func=run_cli)
    sub_lb = p.add_subparsers(dest="leaderboard_command", metavar="{verify}")
    v = sub_lb.add_parser(
        "verify",
        help="re-run a random sample of a results file's episodes and check its numbers",
        description=(
            "Re-run a seeded random sample of DIR/results.jsonl's episodes here and report, "
            "per metric, whether the stored values agree with the re-run within the suite's "
            "tolerances. Exit status 0 if everything agrees, 1 on any disagreement or a line "
            "that fails its CRC, 2 if there is no results file."
        ),
    )
    v.add_argument("dir", metavar="DIR", help="a leaderboard output folder (or results.jsonl)")
    v.add_argument(
        "--sample",
        type=arg_int(1, 1_000_000),
        default=10,
        metavar="N",
        help="episodes to re-run (default 10; all if fewer)",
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
    return p


def verify_cli(args: argparse.Namespace) -> int:
    """``haptic-gym leaderboard verify DIR``: 0 if the sample agrees, 1 if not, 2 no file."""
    from haptic_gym.leaderboard.verify import verify_cli_run

    code, text = verify_cli_run(
        args.dir,
        args.sample,
        args.seed,
        args.verify_suite,
        args.verify_episode_fn,
        args.verify_jobs,
    )
    print(text, file=sys.stderr if code == 2 else sys.stdout)
    return code


def bench_cli(args: argparse.Namespace) -> int:
    """``haptic-gym bench leaderboard``: episodes per minute with 1 and 2 processes."""
    from haptic_gym.leaderboard.bench import bench_leaderboard

    n = max(4, int(os.environ.get("HAPTIC_GYM_BENCH_EPISODES", "8")))
    print(bench_leaderboard(n_episodes=n, duration=args.seconds)["markdown"])
    return 0
