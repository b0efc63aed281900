"""The ``haptic-gym`` command."""

from __future__ import annotations

import argparse
import sys


def _bench(args: argparse.Namespace) -> int:
    if args.what == "controllers":
        from haptic_gym.bench import bench_controllers

        print(bench_controllers(n_ticks=args.ticks, seed=args.seed))
    elif args.what == "env":
        from haptic_gym.envs.bench import bench_env

        print(bench_env(seconds=args.seconds))
    return 0


def _main_job(args: argparse.Namespace) -> int:
    """The README's main command: the most complete evaluation that exists."""
    from haptic_gym.bench import bench_controllers

    print(bench_controllers())
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``haptic-gym`` (exposed for tests and docs)."""
    p = argparse.ArgumentParser(prog="haptic-gym", description="Benchmark for haptic stabilizers.")
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser("bench", help="speed benchmarks (ratios against a same-run baseline)")
    b.add_argument("what", choices=["controllers", "env"])
    b.add_argument("--ticks", type=int, default=10_000, help="controller ticks (default 10000)")
    b.add_argument("--seconds", type=float, default=2.0, help="simulated seconds per env run")
    b.add_argument("--seed", type=int, default=0)
    b.set_defaults(func=_bench)
    m = sub.add_parser("main", help="the main job (what ./dev.sh main runs)")
    m.set_defaults(func=_main_job)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``haptic-gym`` command."""
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
