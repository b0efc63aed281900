"""``haptic-gym stress PC``: stress-test a PC with learned operators within a budget.

``haptic_gym.cli.build_parser`` calls :func:`add_stress_parser` with its sub-parsers. Bad values
raise ``ValueError`` (``ConfigError``), which ``haptic-gym`` prints as one line and exits 2.
"""

from __future__ import annotations

import argparse
import sys

from haptic_gym.validation import arg_int, arg_out_dir, require_extra

#: Largest ``--jobs`` and ``--eval-seeds``.
MAX_JOBS = 1024
MAX_EVAL_SEEDS = 100


def _list(text: str, flag: str) -> list[str]:
    items = [x.strip() for x in str(text).split(",")]
    if not str(text).strip() or not all(items):
        raise ValueError(f"{flag} must be comma-separated names, got {text!r}")
    return items


def _seeds(text: str) -> list[int]:
    try:
        out = [int(x) for x in _list(text, "--seeds")]
    except ValueError:
        raise ValueError(f"--seeds must be comma-separated integers >= 0, got {text!r}") from None
    if any(s < 0 for s in out) or len(set(out)) != len(out):
        raise ValueError(f"--seeds must be distinct integers >= 0, got {text!r}")
    return out


def run_stress_cli(args: argparse.Namespace) -> int:
    """Run the stress test and print its table.

    Returns:
        0 (the report was written), 2 for a refusal (one line on stderr).
    """
    require_extra("rl", "haptic-gym stress")
    from haptic_gym.passivity.isolation import IsolationSettings
    from haptic_gym.studies.stress import parse_budget, run_stress

    budget = parse_budget(args.budget)
    iso = IsolationSettings(mode="in-process" if args.trusted_plugins else "process")
    try:
        res = run_stress(
            args.pc,
            budget_s=budget,
            motors=_list(args.motors, "--motors"),
            sensing=args.sensing,
            emphases=None if args.emphases is None else _list(args.emphases, "--emphases"),
            seeds=_seeds(args.seeds),
            eval_seeds=args.eval_seeds,
            jobs=args.jobs,
            out=args.out,
            against_builtins=not args.target_only,
            progress=not args.no_progress,
            fresh=args.fresh,
            isolation=iso,
            backend=args.backend,
            address=args.address,
            figure=not args.no_figure,
            steps=args.steps,
            video=args.video,
        )
    except KeyboardInterrupt:
        print(
            f"\ninterrupted: trained operators and finished episodes are kept in {args.out}; "
            "run the same command again to resume",
            file=sys.stderr,
        )
        return 130
    except RuntimeError as exc:
        print(f"haptic-gym stress: {exc}", file=sys.stderr)
        return 2
    text = res.paths["md"].read_text(encoding="utf-8")
    print(text.split("## The operators")[0].rstrip())
    names = ", ".join(p.name for p in res.paths.values())
    print(f"\nreports in {res.paths['md'].parent}/ ({names}); {res.wall_time_s:.0f} s")
    return 0


def add_stress_parser(sub: argparse._SubParsersAction) -> None:
    """Add ``stress`` to the ``haptic-gym`` sub-parsers."""
    from haptic_gym.studies.stress.plan import EMPHASES

    s = sub.add_parser(
        "stress",
        help="stress-test a PC with learned operators within a budget (rl extra)",
        description="Train a population of RL operators against one PC (reward emphases x "
        "motor presets x seeds) within a wall-clock budget, on every core; evaluate them on "
        "seeds they never trained on beside the reference suite's scripted cells; report per "
        "metric the worst case found against the worst scripted cell, with intervals, the worst "
        "episode's figure and the agents (safe card + weights) for leaderboard --agents. "
        "Running the same command again resumes.",
    )
    s.add_argument("pc", help="the PC: a built-in name, package.module:Class or an entry point")
    s.add_argument(
        "--budget",
        default="10m",
        help="wall-clock budget for measuring, training and evaluating: 10m, 90s, 1h30m or "
        "seconds (default 10m); too small for one evaluation is refused with the minimum",
    )
    s.add_argument(
        "--motors",
        default="equal,weak-j2",
        help="motor presets of the population (default equal,weak-j2)",
    )
    s.add_argument(
        "--sensing", default="ideal", choices=["ideal", "realistic"], help="sensing preset"
    )
    s.add_argument(
        "--emphases",
        default=None,
        help=f"reward emphases (default all: {','.join(EMPHASES)})",
    )
    s.add_argument("--seeds", default="0", help="training seeds (default 0)")
    s.add_argument(
        "--steps",
        type=arg_int(1, 10**9),
        default=None,
        help="env steps per operator (whole PPO rollouts of 2048) instead of what the budget "
        "pays: the same operators on any machine; the budget must still pay them",
    )
    s.add_argument(
        "--eval-seeds",
        type=arg_int(1, MAX_EVAL_SEEDS),
        default=4,
        help="evaluation episodes per operator and cell, seeds from 1000 (default 4)",
    )
    s.add_argument(
        "--jobs",
        type=arg_int(1, MAX_JOBS),
        default=None,
        help="worker processes (default: one per core)",
    )
    s.add_argument(
        "--out", type=arg_out_dir, default="haptic_gym_out/stress", help="the run's folder"
    )
    s.add_argument(
        "--target-only",
        action="store_true",
        help="do not replay the worst operators against the other built-in PCs",
    )
    s.add_argument("--fresh", action="store_true", help="plan and train again in --out")
    s.add_argument("--no-figure", action="store_true", help="no worst-episode figure")
    s.add_argument(
        "--video",
        action="store_true",
        help="also render the worst learned episode to <out>/worst.mp4 (the video extra)",
    )
    s.add_argument("--no-progress", action="store_true", help="no progress bars")
    s.add_argument(
        "--trusted-plugins",
        action="store_true",
        help="score a plug-in PC in-process (your own code only; training always is)",
    )
    s.add_argument("--backend", default="local", choices=["local", "ray"])
    s.add_argument("--address", default=None, help="Ray cluster address (--backend ray)")
    s.set_defaults(func=run_stress_cli)
