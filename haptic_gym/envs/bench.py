"""Speed benchmark of the haptic loop, and the drop test (a physics check of the integrator).

``bench_env`` is what ``haptic-gym bench env`` prints. ``drop_test`` drops the free device on an
undamped wall: under a torque held over each tick, continuous physics rebounds higher than the
drop (the sampled spring generates energy). It was the first wave's criterion for the substep
count; the default physics is now chosen by the convergence study (:mod:`haptic_gym.convergence`),
and the drop test checks that the default agrees with a refined run (``docs/env.md``).
"""

from __future__ import annotations

import time

import mujoco

from haptic_gym.device.model import DeltaDevice
from haptic_gym.loop import DEFAULT_INTEGRATOR, DEFAULT_SUBSTEPS, LOOP_RATE, TS, HapticLoop
from haptic_gym.passivity import BUILTIN
from haptic_gym.world.hand import HandImpedance
from haptic_gym.world.wall import Wall

__all__ = ["CLOSED_FORM", "bench_env", "drop_table", "drop_test"]

#: The closed-form (non-QP) controllers the benchmark times.
CLOSED_FORM = tuple(n for n in BUILTIN if n not in ("none", "qp"))


def drop_test(
    substeps: int,
    drop: float = 0.010,
    wall_height: float = -0.17,
    device_damping: bool = False,
    max_seconds: float = 1.0,
    integrator: str = DEFAULT_INTEGRATOR,
) -> float:
    """Drop the free device onto an undamped wall; return the rebound height (m).

    The device starts at rest with its handle ``drop`` m above the wall, falls under gravity
    (not balanced, no hand), hits the wall (``K = 20000 N/m``, ``b = 0``, no controller) and
    rebounds; the apex of the first rebound is measured from the wall surface. With the
    torque held over each 0.2 ms tick and continuous physics the rebound exceeds ``drop``
    (a sampled spring generates energy); an integrator that hides this leak does not.

    Args:
        substeps: Physics substeps per tick.
        drop: Drop height above the wall (m).
        integrator: MuJoCo integrator.
        wall_height: Wall height (m, base frame).
        device_damping: Keep the joints' viscous damping (default off: integrator effect only).
        max_seconds: Give up after this much simulated time (s).
    """
    from haptic_gym.passivity import make_controller

    dev = DeltaDevice(gravity_balanced=False)
    if not device_damping:
        dev.model.dof_damping[:] = 0.0
    loop = HapticLoop(
        make_controller("none", ts=TS),
        device=dev,
        wall=Wall(height=wall_height, damping=0.0),
        hand=HandImpedance.none(),
        substeps=substeps,
        integrator=integrator,
    )
    if not device_damping:
        dev.model.dof_damping[:] = 0.0  # configure() reset the slide damping only
    loop.reset(position=(0.0, 0.0, wall_height + drop))
    touched = False
    apex = -1.0
    prev = wall_height + drop
    for _ in range(int(max_seconds / TS)):
        loop.run(1)
        z = loop.last_x[2]
        if z < wall_height:
            touched = True
        elif touched:
            if z < prev:
                break
            apex = z - wall_height
        prev = z
    return apex


def drop_table(
    settings: tuple[tuple[str, int], ...] = (
        ("Euler", 1),
        ("Euler", 2),
        ("Euler", 20),
        ("RK4", 1),
        ("RK4", 2),
        ("RK4", 4),
    ),
    drops: tuple[float, ...] = (0.005, 0.010, 0.020),
    device_damping: bool = False,
) -> str:
    """Markdown table of rebound heights (mm) per (integrator, substeps) and drop height."""
    head = "| physics | " + " | ".join(f"drop {d * 1e3:.0f} mm" for d in drops) + " |"
    lines = [head, "|---|" + "---:|" * len(drops)]
    for integ, k in settings:
        cells = [
            f"{drop_test(k, d, device_damping=device_damping, integrator=integ) * 1e3:.3f}"
            for d in drops
        ]
        lines.append(f"| {integ}×{k} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _bare_rate(seconds: float, substeps: int) -> float:
    dev = DeltaDevice()
    dev.set_timestep(TS / substeps)
    dev.set_integrator(DEFAULT_INTEGRATOR)
    dev.assemble((0.0, 0.0, -0.165))
    m, d = dev.model, dev.data
    n = int(seconds * LOOP_RATE)
    step = mujoco.mj_step
    t0 = time.perf_counter()
    for _ in range(n):
        step(m, d, substeps)
    return n / (time.perf_counter() - t0)


def _loop_rate(controller: str, seconds: float, substeps: int, active: bool) -> tuple[float, int]:
    from haptic_gym.passivity import make_controller

    loop = HapticLoop(
        make_controller(controller, ts=TS),
        wall=Wall(active=active),
        substeps=substeps,
    )
    # Held contact: the hand target 60 mm below the wall pushes the handle onto it (~18 N).
    loop.reset(position=(0.0, 0.0, -0.168), target=(0.0, 0.0, -0.23))
    n = int(seconds * LOOP_RATE)
    per = 20  # operator rate 250 Hz
    contact = 0
    t0 = time.perf_counter()
    for _ in range(n // per):
        contact += loop.run(per).contact_ticks
    dt = time.perf_counter() - t0
    return (n // per) * per / dt, contact


def bench_env(seconds: float = 2.0, substeps: int = DEFAULT_SUBSTEPS, active: bool = True) -> str:
    """Real-time factors of bare MuJoCo stepping and of the haptic loop per controller.

    Every row simulates ``seconds`` s of a held contact on the (by default active) wall at
    5 kHz with ``substeps`` physics substeps per tick, in this process, one core.

    Returns:
        A Markdown table: ticks/s, real-time factor (× 5000 ticks/s), share of the bare rate,
        µs per tick, and the share of ticks in contact.
    """
    bare = _bare_rate(seconds, substeps)
    rows = [("bare mj_step (same substeps)", bare, None)]
    for name in ("none", *CLOSED_FORM):
        rate, contact = _loop_rate(name, seconds, substeps, active)
        rows.append((f"loop + {name}", rate, contact / (seconds * LOOP_RATE)))
    lines = [
        f"Env benchmark: {seconds:g} s simulated per row, 5 kHz loop, {substeps} substeps/tick, "
        f"{'active' if active else 'passive'} wall, held contact, one process",
        "",
        "| run | ticks/s | × real time | share of bare | µs/tick | contact |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for name, rate, contact in rows:
        c = "" if contact is None else f"{contact:.0%}"
        lines.append(
            f"| {name} | {rate:,.0f} | {rate / LOOP_RATE:.1f} | {rate / bare:.0%} "
            f"| {1e6 / rate:.1f} | {c} |"
        )
    return "\n".join(lines)
