"""What one worker runs for one map point: the standard operators on one wall, and the verdict.

The standard operator (:data:`OPERATORS`), each episode starting with the handle
:data:`START_GAP` above the wall (so the approach takes about 40 ms) and reset noise off:

* ``press``: the scripted ``approach-hold`` (reach the wall, press with a steady 10 N, hold),
  0.4 s;
* ``slide``: the scripted ``slide-anisotropic`` (press 10 N, then slide ±10 mm along x at
  2.5 Hz after 0.05 s), 0.6 s;
* ``tap``: the scripted ``tap`` (enter and leave the wall, 10 N at the bottom, 0.2 s period,
  10 mm lift: three taps), 0.6 s.

They run in that order and a point stops at its first unstable episode (the point is unstable
whatever the rest would show); an episode stops as soon as its true energy deficit at an
operator step passes :data:`~haptic_gym.studies.zwidth.criterion.ENERGY_TOL` (decided).

1.6 simulated seconds (8000 ticks) a point: short enough for a 20 × 20 map in about a minute
and a half on two cores (``docs/zwidth.md``), long enough for an unstable wall to pump tens of
mJ.

Operator parameters are drawn (±10 %) from the point's seed, as in every scenario.
"""

from __future__ import annotations

import time
from typing import Any

from haptic_gym.studies.zwidth.criterion import ENERGY_TOL, verdict
from haptic_gym.studies.zwidth.grid import DEFAULT_RATE, Point

#: Handle start above the wall surface (m).
START_GAP = 0.002
#: The standard operator: ``(name, scripted operator, its parameters, seconds, oscillation test)``.
OPERATORS: tuple[tuple[str, str, dict[str, Any], float, bool], ...] = (
    ("press", "approach-hold", {"force": 10.0}, 0.4, True),
    (
        "slide",
        "slide-anisotropic",
        {"amplitude": 0.01, "frequency": 2.5, "settle": 0.05, "force": 10.0},
        0.6,
        True,
    ),
    ("tap", "tap", {"period": 0.2, "lift": 0.01, "force": 10.0}, 0.6, False),
)
#: Metrics of every operator episode kept in a point's record (``<operator>_<metric>``).
KEPT_METRICS = ("hf_power_share", "pc_tv_rate", "pc_duty", "conservatism", "chatter_share")


def run_operator(
    controller: str,
    point: Point,
    operator: str,
    seed: int = 0,
    sensing: str = "ideal",
    device: str = "equal",
    early_stop: bool = False,
) -> tuple[dict, dict]:
    """One operator episode of a point: ``(trace, last info)``.

    Args:
        controller: PC name or import path.
        point: The point.
        operator: A name of :data:`OPERATORS`.
        seed: Episode seed.
        sensing: Sensing preset (the point's velocity estimator overrides its estimator).
        device: Device setting.
        early_stop: End the episode once ``-E_true`` at a step end passes ``ENERGY_TOL``.

    Raises:
        ValueError: for an unknown controller, operator, env or option.
    """
    import gymnasium as gym

    import haptic_gym  # noqa: F401  (registers the envs)
    from haptic_gym.device.settings import device_setting
    from haptic_gym.operators.rollout import rollout
    from haptic_gym.operators.scripted import make_operator

    table = {o[0]: o for o in OPERATORS}
    if operator not in table:
        raise ValueError(f"unknown zwidth operator {operator!r}; known: {', '.join(table)}")
    _name, scripted, okw, seconds, _osc = table[operator]
    sens: dict[str, Any] = {"preset": sensing}
    if point.velocity != "backward-difference" or sensing == "ideal":
        sens["velocity"] = point.velocity
    kw: dict[str, Any] = {
        "controller": controller,
        "record_trace": True,
        "active_wall": point.damping < 0.0,
        "wall_stiffness": point.stiffness,
        "wall_damping": abs(point.damping),
        "episode_seconds": seconds,
        "reset_noise": 0.0,
        "sensing": sens,
        "torque_scale": device_setting(device),
    }
    if point.rate != DEFAULT_RATE:
        kw["loop_rate"] = point.rate
    env = gym.make(point.env, **kw)
    base = env.unwrapped
    wall_z = base.loop.wall.height
    home = base.start_position
    base.start_position = (home[0], home[1], wall_z + START_GAP)
    op = make_operator(scripted, dt=base.dt, hand_stiffness=base.loop.hand.stiffness, **okw)
    stop = (lambda info: -info["energy_true"] > ENERGY_TOL) if early_stop else None
    return rollout(env, op, seed, stop=stop)


def zwidth_episode(
    controller: str = "none",
    scenario: str = "",
    seed: int = 0,
    device: str | None = None,
    duration: float | None = None,
    sensing: str = "ideal",
) -> dict[str, float]:
    """The episode function of a map point (the run harness's episode signature).

    Args:
        controller: PC name or import path.
        scenario: The point's string (:meth:`Point.spec`).
        seed: Seed of every operator episode.
        device: Device setting (``None``: ``"equal"``).
        duration: Ignored (each operator has its own length, :data:`OPERATORS`).
        sensing: Sensing preset the point's velocity estimator overrides.

    Returns:
        Per operator ``<op>_energy_deficit`` (J), ``<op>_oscillation_amplitude`` (m),
        ``<op>_oscillation_decay``, ``<op>_diverged``, ``<op>_stable`` and the
        :data:`KEPT_METRICS` (NaN for the operators not run after an unstable one); over
        the episodes run ``energy_deficit`` and ``oscillation_amplitude`` (the largest),
        ``stable`` (1 only if every operator episode is stable), ``operators_run``,
        ``ticks`` and ``wall_time_s`` (s).
    """
    from haptic_gym.metrics import summarize

    t0 = time.perf_counter()
    point = Point.parse(scenario)
    out: dict[str, float] = {}
    ticks = 0
    stable = 1.0
    worst_d = worst_a = 0.0
    n_run = 0
    for name, _scripted, _kw, _sec, osc in OPERATORS:
        if stable < 1.0:
            for k in (
                "energy_deficit",
                "oscillation_amplitude",
                "oscillation_decay",
                "diverged",
                "stable",
            ):
                out[f"{name}_{k}"] = float("nan")
            for k in KEPT_METRICS:
                out[f"{name}_{k}"] = float("nan")
            continue
        trace, info = run_operator(
            controller, point, name, seed, sensing, device or "equal", early_stop=True
        )
        n_run += 1
        v = verdict(trace, bool(info.get("diverged", False)), oscillation=osc)
        m = summarize(trace)
        for k, x in v.items():
            out[f"{name}_{k}"] = x
        for k in KEPT_METRICS:
            out[f"{name}_{k}"] = m[k]
        stable = min(stable, v["stable"])
        worst_d = max(worst_d, v["energy_deficit"])
        worst_a = max(worst_a, v["oscillation_amplitude"])
        ticks += len(trace["t"])
    out.update(
        stable=stable,
        energy_deficit=worst_d,
        oscillation_amplitude=worst_a,
        operators_run=float(n_run),
        ticks=float(ticks),
        wall_time_s=time.perf_counter() - t0,
    )
    return out
