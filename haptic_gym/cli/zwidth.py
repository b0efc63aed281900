"""``haptic-gym zwidth`` (maps, areas, reports) and ``haptic-gym spectrum`` (the force spectrum
of each PC on one contact cell).

``haptic_gym.cli.build_parser`` calls :func:`add_zwidth_parsers` with its sub-parsers. Bad
values (grid, ranges, rate, PC names, estimator) raise ``ValueError``, which ``haptic-gym``
prints as one line and exits 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from haptic_gym.envs import check_env_id
from haptic_gym.studies.zwidth.grid import (
    DEFAULT_B_RANGE,
    DEFAULT_ENV,
    DEFAULT_GRID,
    DEFAULT_K_RANGE,
    DEFAULT_RATE,
    MAP_PRESET,
    parse_grid,
    parse_range,
)
from haptic_gym.validation import arg_int, arg_out_dir

#: Largest ``--jobs``.
MAX_JOBS = 1024


def _names(text: str) -> list[str]:
    items = [x.strip() for x in str(text).split(",")]
    if not str(text).strip() or not all(items):
        raise ValueError(f"--controllers must be comma-separated PC names, got {text!r}")
    return items


def refuse_device(value: str | None) -> None:
    """Refuse ``zwidth --device``: the env id is ``--env``, and a map's motor preset is fixed.

    Args:
        value: What was given to ``--device`` (``None``: the option was not used).

    Raises:
        ValueError: when ``--device`` was given, naming the option to use instead.
    """
    if value is None:
        return
    raise ValueError(
        f"--device {value!r}: zwidth takes the env id (such as HapticWall-v0) as --env; "
        f"--device names a motor preset in the other commands, and Z-width maps always run "
        f"on the {MAP_PRESET!r} preset"
    )


def run_zwidth_cli(args: argparse.Namespace) -> int:
    """Run the sweep, print the Markdown table, write JSON, Markdown and one map per PC.

    Returns:
        0, or 130 if interrupted (finished points are kept; the next run resumes).
    """
    from haptic_gym.studies.zwidth.sweep import run_zwidth, write_reports

    refuse_device(getattr(args, "refused_device", None))
    check_env_id(args.env)
    grid = parse_grid(args.grid)
    k_range = parse_range("--k-range", args.k_range, positive=True)
    b_range = parse_range("--b-range", args.b_range)
    names = _names(args.controllers)
    try:
        res = run_zwidth(
            names,
            grid=grid,
            k_range=k_range,
            b_range=b_range,
            rate=args.rate,
            velocity=args.velocity,
            env=args.env,
            seed=args.seed,
            out=args.out,
            jobs=args.jobs,
            progress=not args.no_progress,
            fresh=args.fresh,
            backend=args.backend,
            address=args.address,
        )
    except KeyboardInterrupt:
        print("haptic-gym zwidth: interrupted; finished points are kept", file=sys.stderr)
        return 130
    paths = write_reports(res, args.out)
    print(res.markdown())
    for pc, msg in res.errors.items():
        print(f"haptic-gym zwidth: warning: {pc}: points failed: {msg}", file=sys.stderr)
    print(
        f"{res.n_run} points run, {res.n_reused} reused, {res.wall_time_s:.1f} s with "
        f"{res.jobs} jobs; wrote {', '.join(str(p) for p in paths)}",
        file=sys.stderr,
    )
    return 0


def run_spectrum_cli(args: argparse.Namespace) -> int:
    """Write the force-spectrum figure of each PC on one cell and print each share > 100 Hz."""
    from haptic_gym.studies.zwidth.spectrum import force_spectra, write_spectrum_figure

    check_env_id(args.env)
    spectra = force_spectra(
        _names(args.controllers),
        stiffness=args.k,
        damping=args.b,
        operator=args.operator,
        seed=args.seed,
        env=args.env,
    )
    path = write_spectrum_figure(spectra, args.out, args.k, args.b, args.operator)
    print("| PC | power above 100 Hz | stable |\n|---|---:|---:|")
    for pc, s in spectra.items():
        print(f"| {pc} | {s['hf_power_share']:.3f} | {'yes' if s['stable'] else 'no'} |")
    print(f"figure: {path}", file=sys.stderr)
    return 0


def _number(name: str):
    def conv(s: str) -> float:
        import math

        try:
            x = float(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {s!r}") from None
        if not math.isfinite(x):
            raise argparse.ArgumentTypeError(f"{name} must be finite, got {s!r}")
        return x

    return conv


def add_zwidth_parsers(sub: argparse._SubParsersAction) -> None:
    """Add ``zwidth`` and ``spectrum`` to ``haptic-gym``'s sub-parsers."""
    from haptic_gym.device.options import VELOCITY_ESTIMATORS
    from haptic_gym.loop import LOOP_RATES
    from haptic_gym.studies.zwidth.episode import OPERATORS
    from haptic_gym.studies.zwidth.spectrum import DEFAULT_CELL

    z = sub.add_parser(
        "zwidth",
        help="Z-width map of each PC over wall stiffness × damping (docs/zwidth.md)",
    )
    z.add_argument(
        "--controllers", required=True, help="comma-separated PC names ('none' is always added)"
    )
    z.add_argument(
        "--grid",
        default=f"{DEFAULT_GRID[0]}x{DEFAULT_GRID[1]}",
        help="K points x B points (default %(default)s)",
    )
    z.add_argument(
        "--k-range",
        default=f"{DEFAULT_K_RANGE[0]:g}:{DEFAULT_K_RANGE[1]:g}",
        help="stiffness low:high, N/m, log-spaced (default %(default)s)",
    )
    z.add_argument(
        "--b-range",
        default=f"{DEFAULT_B_RANGE[0]:g}:{DEFAULT_B_RANGE[1]:g}",
        help="damping low:high, N·s/m, linear, < 0 active (default %(default)s)",
    )
    z.add_argument(
        "--rate",
        type=_number("--rate"),
        default=DEFAULT_RATE,
        help=f"haptic update rate, Hz: {', '.join(f'{r:g}' for r in LOOP_RATES)} "
        "(default %(default)g)",
    )
    z.add_argument(
        "--velocity",
        default="backward-difference",
        help=f"velocity estimator: {', '.join(VELOCITY_ESTIMATORS)} (default %(default)s)",
    )
    z.add_argument(
        "--env",
        default=DEFAULT_ENV,
        help="env id (default %(default)s; another env must take HapticWall-v0's keywords)",
    )
    # --device was once an alias of --env here, while everywhere else it names a motor preset:
    # refused with a message that says which option means what, never taken silently
    z.add_argument("--device", dest="refused_device", default=None, help=argparse.SUPPRESS)
    z.add_argument("--seed", type=arg_int(0, 2**31 - 1), default=0)
    z.add_argument(
        "--out",
        type=arg_out_dir,
        default=str(Path("haptic_gym_out") / "zwidth"),
        help="results, reports and figures (default %(default)s; resumes from its results)",
    )
    z.add_argument(
        "--jobs",
        type=arg_int(0, MAX_JOBS),
        default=None,
        help="worker processes (default one per core; 0 = in this process)",
    )
    z.add_argument(
        "--backend", default="local", choices=["local", "ray"], help="where points run (local)"
    )
    z.add_argument("--address", default=None, help="Ray cluster address (default: start one)")
    z.add_argument("--fresh", action="store_true", help="ignore stored points (kept)")
    z.add_argument("--no-progress", action="store_true", help="no progress bar")
    z.set_defaults(func=run_zwidth_cli)

    s = sub.add_parser(
        "spectrum", help="commanded-force spectrum of each PC on one contact cell (figure)"
    )
    s.add_argument("--controllers", required=True, help="comma-separated PC names")
    s.add_argument(
        "--k", type=_number("--k"), default=DEFAULT_CELL[0], help="K, N/m (default %(default)g)"
    )
    s.add_argument(
        "--b", type=_number("--b"), default=DEFAULT_CELL[1], help="B, N·s/m (default %(default)g)"
    )
    s.add_argument(
        "--operator",
        default="press",
        choices=[o[0] for o in OPERATORS],
        help="standard operator episode (default %(default)s)",
    )
    s.add_argument("--env", default=DEFAULT_ENV, help="env id (default %(default)s)")
    s.add_argument("--seed", type=arg_int(0, 2**31 - 1), default=0)
    s.add_argument(
        "--out",
        default=str(Path("haptic_gym_out") / "spectrum.png"),
        help="figure file (default %(default)s)",
    )
    s.set_defaults(func=run_spectrum_cli)
