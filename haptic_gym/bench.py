"""Benchmarks that print ratios against a baseline run in the same process."""

from __future__ import annotations

import time
from collections.abc import Callable
from functools import partial

import numpy as np

from haptic_gym.passivity import BUILTIN, PassivityController, kernels, make_controller
from haptic_gym.passivity.inputs import controller_inputs

#: The clock of every timing here: this thread's CPU time. On a loaded machine the wall clock
#: also counts the turns other processes take on the core; idle, the two agree.
_clock = time.thread_time


def _empty_call_ns(reps: int = 200_000) -> float:
    def f() -> None:
        return None

    t0 = _clock()
    for _ in range(reps):
        f()
    return (_clock() - t0) / reps * 1e9


def _compiled_step_s(
    pc: PassivityController,
    f_ref: np.ndarray,
    v: np.ndarray,
    f_max: np.ndarray,
    pull_dir: np.ndarray | None = None,
    inertia: np.ndarray | None = None,
) -> float | None:
    """Seconds per ``pc_step`` inside a compiled loop, best of 3; None without a kernel.

    The replay starts from a reset PC, as the timed Python ``step`` runs do; a PC with
    ``uses_geometry`` gets each tick's ``pull_dir`` and ``inertia`` (``kernels.pc_run_geometry``,
    the rows derived through the PC's own ``set_geometry`` outside the timing), as the Python
    runs do. Leaves ``pc`` reset.
    """
    pc.reset()
    spec = kernels.kernel_spec(pc) if kernels.AVAILABLE else None
    if spec is None:
        return None
    pc_id, params, state = spec
    n = f_ref.shape[0]
    outs = np.zeros((n, kernels.OUT_SIZE))
    if pc.uses_geometry and pull_dir is not None and inertia is not None:
        geom = np.zeros((n, kernels.GEOMETRY_SIZE))
        row = params.copy()
        for k in range(n):
            pc.set_geometry(pull_dir[k], inertia[k])
            kernels.geometry_into(pc, row)
            geom[k] = row[kernels.P_PULL : kernels.P_DRAIN]

        def run(st: np.ndarray, k: int) -> None:
            kernels.pc_run_geometry(pc_id, params, st, f_ref[:k], v[:k], f_max[:k], geom[:k], outs)

    else:

        def run(st: np.ndarray, k: int) -> None:
            kernels.pc_run(pc_id, params, st, f_ref[:k], v[:k], f_max[:k], outs)

    run(state.copy(), 1)  # compile / load
    best = np.inf
    for _ in range(3):
        st = state.copy()
        t0 = _clock()
        run(st, n)
        best = min(best, (_clock() - t0) / n)
    return best


def _geo_loop(
    pc: PassivityController,
    gs: list,
    ms: list,
    call: Callable[..., object] | None,
    call_args: list | None,
) -> None:
    """``set_geometry`` for each tick, then ``call(*call_args[k])`` when given (``step`` runs
    from a reset PC, so every round follows the same energy sequence)."""
    set_geometry = pc.set_geometry
    if call is None:
        for k in range(len(gs)):
            set_geometry(gs[k], ms[k])
        return
    pc.reset()
    for k, a in enumerate(call_args or ()):
        set_geometry(gs[k], ms[k])
        call(*a)


#: Interleaved rounds of the geometry PCs' timing (:func:`_paired`).
GEOMETRY_ROUNDS = 7


def _paired(
    base: Callable[[], None], both: Callable[[], None], rounds: int, reps: int
) -> tuple[float, float]:
    """Per-call seconds of ``base`` and of what ``both`` adds to it.

    ``base`` and ``both`` each run ``reps`` calls; they alternate ``rounds`` times and the
    added cost is the median of the per-round differences (robust to a slow stretch of a
    shared machine, which a difference of two separately taken minima is not).

    Returns:
        ``(median seconds per call of base, median added seconds per call)``.
    """
    alone, added = [], []
    for _ in range(rounds):
        t0 = _clock()
        base()
        t1 = _clock()
        both()
        t2 = _clock()
        alone.append((t1 - t0) / reps)
        added.append(((t2 - t1) - (t1 - t0)) / reps)
    return float(np.median(alone)), float(np.median(added))


def bench_controllers(n_ticks: int = 10_000, seed: int = 0, qp_ticks: int | None = None) -> str:
    """Time every built-in controller's ``step`` and score its dissipation on a fixed input set.

    PCs with ``uses_geometry`` get each tick's geometry (:func:`controller_inputs`) through
    ``set_geometry`` before ``step`` / ``dissipate``, as the loop will hand it; their µs/step
    excludes that call, whose cost the footer gives. ``qp`` is scored twice: without geometry
    (in-port no-pull, the yardstick of the other PCs) and with each tick's pull direction (the
    yardstick of the geometry PCs: the same problem without the damper bound).

    Returns:
        A Markdown table: µs per ``step`` (3-DoF), the speed ratio to ``qp``, the mean share of
        the physical limit dissipated, that share over ``qp``'s on the same problem, and the
        shares of ticks leaving the box, pulling in port coordinates, and pulling along the
        tick's ``g`` (the Cartesian wall force, for a joint-port PC).
    """
    data = controller_inputs(n_ticks, seed)
    f_ref, v, energy, f_max = data["f_ref"], data["v"], data["energy"], data["f_max"]
    limits, pull_dir, inertia = data["limit"], data["pull_dir"], data["inertia"]
    rows = []
    timings = {}
    shares = {}
    t_set = 0.0
    for name in (*BUILTIN, "qp-geometry"):
        pc = (
            make_controller("qp", geometry=True) if name == "qp-geometry" else make_controller(name)
        )
        geometric = pc.uses_geometry
        is_qp = name.startswith("qp")
        # Timing: step() over the recorded sequence (observer runs, outputs reused).
        reps = n_ticks if not is_qp else (qp_ticks or min(n_ticks, 1000))
        fr = [f_ref[k] for k in range(reps)]
        vv = [v[k] for k in range(reps)]
        fm = [f_max[k] for k in range(reps)]
        gs = [pull_dir[k] for k in range(reps)]
        ms = [inertia[k] for k in range(reps)]
        step = pc.step
        if geometric:
            # set_geometry (3-4 µs) is as large as the step: time it in rounds interleaved with
            # set_geometry + step and take the median of the per-round differences, so that a
            # slow stretch of the machine cancels
            geo_only = partial(_geo_loop, pc, gs, ms, None, None)
            geo_step = partial(_geo_loop, pc, gs, ms, step, list(zip(fr, vv, fm, strict=True)))
            rounds = GEOMETRY_ROUNDS if not is_qp else 1
            t_geo, best = _paired(geo_only, geo_step, rounds, reps)
            if not is_qp:
                t_set = t_geo
        else:
            best = np.inf
            for _ in range(3 if not is_qp else 1):
                pc.reset()
                t0 = _clock()
                for k in range(reps):
                    step(fr[k], vv[k], fm[k])
                best = min(best, (_clock() - t0) / reps)
        timings[name] = best
        t_compiled = _compiled_step_s(
            pc, f_ref[:reps], v[:reps], f_max[:reps], pull_dir[:reps], inertia[:reps]
        )
        # Quality: pure dissipate() on the fixed energies.
        share = np.zeros(n_ticks)
        out = np.zeros(n_ticks, bool)
        pull = np.zeros(n_ticks, bool)
        pull_g = np.zeros(n_ticks, bool)
        for k in range(n_ticks):
            if geometric:
                pc.set_geometry(pull_dir[k], inertia[k])
            r = pc.dissipate(f_ref[k], v[k], energy[k], f_max[k])
            share[k] = r.dissipated / limits[k] if limits[k] > 0 else 1.0
            out[k] = bool(np.any(np.abs(r.f_cmd) > f_max[k] * (1 + 1e-9)))
            pull[k] = float(r.f_cmd @ f_ref[k]) < -1e-9 * float(f_ref[k] @ f_ref[k])
            g = pull_dir[k]
            pull_g[k] = float(r.f_cmd @ g) < -1e-9 * float(f_ref[k] @ g)
        shares[name] = share.mean()
        rows.append(
            (name, geometric, best * 1e6, t_compiled, share.mean(), out.mean(), pull.mean(),
             pull_g.mean())
        )  # fmt: skip
    t_qp = timings["qp"]
    lines = [
        f"PC benchmark: {n_ticks} seeded 3-DoF ticks (seed {seed}); time = best of runs of step(), "
        "in the thread's CPU time",
        "",
        "| controller | µs/step | ns/step compiled | × faster than qp "
        "| mean share of physical limit | share of qp | ticks outside box | ticks pulling "
        "| ticks pulling along g |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name, geometric, us, tc, share, out, pull, pull_g in rows:
        yard = shares["qp-geometry"] if geometric else shares["qp"]
        label = (
            name
            if not geometric
            else (f"{name} (g)" if name.startswith("qp") else f"{name} (g, M)")
        )
        ns = "n/a" if tc is None else f"{tc * 1e9:.0f}"
        lines.append(
            f"| {label} | {us:.2f} | {ns} | {t_qp * 1e6 / us:.0f} | {share:.3f} "
            f"| {share / yard:.3f} | {out:.1%} | {pull:.1%} | {pull_g:.1%} |"
        )
    lines += [
        "",
        "(g, M): the PC gets each tick's pull direction g = (JᵀJ)⁻¹ f_ref and inertia M through "
        f"set_geometry, {t_set * 1e6:.2f} µs a call (not in µs/step); its share of qp is against "
        "qp-geometry (qp with the same g; no damper bound), the others' against qp. "
        "'ticks pulling' is f_ref·c < 0 in port coordinates, 'along g' the Cartesian wall force.",
        f"machine reference: one empty Python call = {_empty_call_ns():.0f} ns "
        "(the figures scale with it)",
        "µs/step: the PC's Python step(), which runs its compiled form (the same source as the "
        "loop's) when numba is installed; plain Python without it",
    ]
    if kernels.AVAILABLE:
        lines.append(
            "ns/step compiled: the step kernel replayed in compiled code from a reset PC, as "
            "step() above (kernels.pc_run; pc_run_geometry with each tick's g and M for the "
            "(g, M) rows), timed after its first call (compilation, or loading the on-disk cache)"
        )
    return "\n".join(lines)
