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
    elif args.what == "convergence":
        return _bench_convergence(args)
    return 0


def _bench_convergence(args: argparse.Namespace) -> int:
    """``haptic-gym bench convergence``: every suite cell under each physics setting."""
    import json
    import os

    from haptic_gym.convergence import convergence_markdown, run_study
    from haptic_gym.leaderboard.suite import load_suite
    from haptic_gym.passivity import list_controllers

    suite = load_suite(args.suite)
    cells = [
        {
            "scenario": e.scenario,
            "device": e.device,
            "duration_s": e.duration,
            "seeds": list(e.seeds),
        }
        for e in suite.entries
    ]
    if args.seeds is not None:
        for c in cells:
            c["seeds"] = list(range(args.seeds))
    controllers = args.controllers.split(",") if args.controllers else list(list_controllers())
    study = run_study(
        cells,
        controllers,
        sensing=args.sensing,
        workers=args.workers or min(2, os.cpu_count() or 1),
        progress=True,
    )
    text = convergence_markdown(study, cells_table=not args.summary)
    print(text)
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        with open(os.path.join(args.out, "convergence.json"), "w", encoding="utf-8") as f:
            json.dump(study, f, indent=1)
        with open(os.path.join(args.out, "convergence.md"), "w", encoding="utf-8") as f:
            f.write(convergence_markdown(study) + "\n")
        print(f"wrote {args.out}/convergence.json and convergence.md", file=sys.stderr)
    return 0


def _run(args: argparse.Namespace) -> int:
    """One scenario episode: metrics table (or JSON) and an optional figure."""
    import json

    from haptic_gym.metrics import summarize
    from haptic_gym.scenarios import run_scenario

    try:
        trace, info = run_scenario(
            args.controller,
            args.scenario,
            seed=args.seed,
            device=args.device,
            duration=args.duration,
            observer=args.observer,
            progress=not args.json,
            port=args.port,
            sensing=args.sensing,
        )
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
    b.add_argument("what", choices=["controllers", "env", "leaderboard", "convergence"])
    b.add_argument("--ticks", type=int, default=10_000, help="controller ticks (default 10000)")
    b.add_argument("--seconds", type=float, default=2.0, help="simulated seconds per env run")
    b.add_argument("--seed", type=int, default=0)
    c = b.add_argument_group("convergence")
    c.add_argument("--suite", default="suite-v0", help="suite whose cells are studied")
    c.add_argument("--controllers", default=None, help="comma-separated (default: all built-in)")
    c.add_argument("--sensing", default="ideal", help="sensing preset (ideal or realistic)")
    c.add_argument("--seeds", type=int, default=None, help="seeds 0..N-1 (default: the suite's)")
    c.add_argument("--workers", type=int, default=None, help="processes (default 2)")
    c.add_argument("--summary", action="store_true", help="print only the summary table")
    c.add_argument("--out", default=None, help="also write convergence.json/.md here")
    b.set_defaults(func=_bench)
    r = sub.add_parser("run", help="run one scenario episode and print its metrics")
    r.add_argument("--controller", default="prioritized-box", help="PC name or pkg.mod:Class")
    r.add_argument("--scenario", default="approach-hold")
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--device", default=None, help="device setting (default: the scenario's)")
    r.add_argument("--duration", type=float, default=None, help="episode length (s)")
    r.add_argument("--observer", default="displacement", choices=["displacement", "power"])
    r.add_argument("--port", default="joint", choices=["joint", "cartesian"])
    r.add_argument("--sensing", default="ideal", choices=["ideal", "realistic"])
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
