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
    elif args.what == "leaderboard":
        from haptic_gym.leaderboard.cli import bench_cli

        return bench_cli(args)
    return 0


def _run(args: argparse.Namespace) -> int:
    """One scenario episode: metrics table (or JSON) and an optional figure."""
    import json

    from haptic_gym.metrics import summarize
    from haptic_gym.provenance import environment, loop_physics
    from haptic_gym.scenarios import make_scenario_env, rollout

    try:
        env, op = make_scenario_env(
            args.controller,
            args.scenario,
            device=args.device,
            duration=args.duration,
            observer=args.observer,
            port=args.port,
        )
        trace, info = rollout(env, op, args.seed, progress=not args.json, label=args.scenario)
    except ValueError as exc:
        print(f"haptic-gym run: error: {exc}", file=sys.stderr)
        return 2
    m = summarize(trace)
    m["diverged"] = float(bool(info.get("diverged", False)))
    if args.json:
        print(
            json.dumps(
                {
                    "controller": args.controller,
                    "scenario": args.scenario,
                    "seed": args.seed,
                    "metrics": m,
                    "environment": environment(physics=loop_physics(env.loop)),
                },
                indent=2,
            )
        )
    else:
        print(f"{args.controller} on {args.scenario} (seed {args.seed}, {len(trace['t'])} ticks)")
        print("| metric | value |\n|---|---:|")
        for k, v in m.items():
            print(f"| {k} | {v:.6g} |")
        if info.get("diverged"):
            print(f"diverged: {info.get('diverged_reason', '')}")
    if args.plot:
        from haptic_gym.plots import plot_episode

        path = plot_episode(trace, args.plot, f"{args.controller} — {args.scenario}")
        print(f"figure: {path}", file=sys.stderr)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``haptic-gym`` (exposed for tests and docs)."""
    p = argparse.ArgumentParser(prog="haptic-gym", description="Benchmark for haptic stabilizers.")
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser("bench", help="speed benchmarks (ratios against a same-run baseline)")
    b.add_argument("what", choices=["controllers", "env", "leaderboard"])
    b.add_argument("--ticks", type=int, default=10_000, help="controller ticks (default 10000)")
    b.add_argument("--seconds", type=float, default=2.0, help="simulated seconds per env run")
    b.add_argument("--seed", type=int, default=0)
    b.set_defaults(func=_bench)
    r = sub.add_parser("run", help="run one scenario episode and print its metrics")
    r.add_argument("--controller", default="prioritized-box", help="PC name or pkg.mod:Class")
    r.add_argument("--scenario", default="approach-hold")
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--device", default=None, help="device setting (default: the scenario's)")
    r.add_argument("--duration", type=float, default=None, help="episode length (s)")
    r.add_argument("--observer", default="displacement", choices=["displacement", "power"])
    r.add_argument("--port", default="joint", choices=["joint", "cartesian"])
    r.add_argument("--plot", default=None, help="write a figure in the paper's layout here")
    r.add_argument("--json", action="store_true", help="print the metrics as JSON")
    r.set_defaults(func=_run)
    from haptic_gym.leaderboard.cli import add_leaderboard_parser

    add_leaderboard_parser(sub)
    from haptic_gym.operators.cli import add_train_parser

    add_train_parser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``haptic-gym`` command."""
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
