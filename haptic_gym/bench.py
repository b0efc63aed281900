"""Benchmarks that print ratios against a baseline run in the same process."""

from __future__ import annotations

import time

import numpy as np

from haptic_gym.passivity import BUILTIN, make_controller
from haptic_gym.passivity.inputs import controller_inputs


def _empty_call_ns(reps: int = 200_000) -> float:
    def f() -> None:
        return None

    t0 = time.perf_counter()
    for _ in range(reps):
        f()
    return (time.perf_counter() - t0) / reps * 1e9


def bench_controllers(n_ticks: int = 10_000, seed: int = 0, qp_ticks: int | None = None) -> str:
    """Time every built-in controller's ``step`` and score its dissipation on a fixed input set.

    Returns:
        A Markdown table: µs per ``step`` (3-DoF), the speed ratio to ``qp``, the mean share of
        the physical limit dissipated, and the shares of ticks leaving the box or pulling.
    """
    data = controller_inputs(n_ticks, seed)
    f_ref, v, energy, f_max = data["f_ref"], data["v"], data["energy"], data["f_max"]
    limits = data["limit"]
    rows = []
    timings = {}
    for name in BUILTIN:
        pc = make_controller(name)
        # Timing: step() over the recorded sequence (observer runs, outputs reused).
        reps = n_ticks if name != "qp" else (qp_ticks or min(n_ticks, 1000))
        fr = [f_ref[k] for k in range(reps)]
        vv = [v[k] for k in range(reps)]
        fm = [f_max[k] for k in range(reps)]
        best = np.inf
        for _ in range(3 if name != "qp" else 1):
            pc.reset()
            step = pc.step
            t0 = time.perf_counter()
            for k in range(reps):
                step(fr[k], vv[k], fm[k])
            best = min(best, (time.perf_counter() - t0) / reps)
        timings[name] = best
        # The float kernel alone (what a loop holding plain floats pays), 3-DoF.
        kern = pc._k3
        args = [
            (*f_ref[k].tolist(), *v[k].tolist(), float(energy[k]), *f_max[k].tolist())
            for k in range(reps)
        ]
        t0 = time.perf_counter()
        for a in args:
            kern(*a)
        t_kernel = (time.perf_counter() - t0) / reps
        # Quality: pure dissipate() on the fixed energies.
        share = np.zeros(n_ticks)
        out = np.zeros(n_ticks, bool)
        pull = np.zeros(n_ticks, bool)
        for k in range(n_ticks):
            r = pc.dissipate(f_ref[k], v[k], energy[k], f_max[k])
            share[k] = r.dissipated / limits[k] if limits[k] > 0 else 1.0
            out[k] = bool(np.any(np.abs(r.f_cmd) > f_max[k] * (1 + 1e-9)))
            pull[k] = float(r.f_cmd @ f_ref[k]) < -1e-9 * float(f_ref[k] @ f_ref[k])
        rows.append((name, best * 1e6, t_kernel * 1e6, share.mean(), out.mean(), pull.mean()))
    t_qp = timings["qp"]
    lines = [
        f"PC benchmark: {n_ticks} seeded 3-DoF ticks (seed {seed}); time = best of runs of step()",
        "",
        "| controller | µs/step | µs/kernel (floats) | × faster than qp "
        "| mean share of physical limit | ticks outside box | ticks pulling |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name, us, uk, share, out, pull in rows:
        lines.append(
            f"| {name} | {us:.2f} | {uk:.2f} | {t_qp * 1e6 / us:.0f} | {share:.3f} "
            f"| {out:.1%} | {pull:.1%} |"
        )
    lines += [
        "",
        f"machine reference: one empty Python call = {_empty_call_ns():.0f} ns "
        "(the figures scale with it)",
    ]
    return "\n".join(lines)
