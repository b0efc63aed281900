"""The rendering-error counters of a run and the ``force_error`` reward term built on them.

The loop sums, over contact ticks, ``‖f_applied - ref_scale·f_wall‖²``
(:class:`haptic_gym.loop.RunStats`); its RMS must be the trace metric
``force_rms_error`` over the same ticks, in both ticks. The env's ``force_error`` term (off by
default, the stress ``force`` emphasis turns it on) is ``w · c · e / 10 N``.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import haptic_gym  # noqa: F401  (registers the envs)
from haptic_gym.envs.task import FORCE_ERROR_SCALE, REWARD_TERMS
from haptic_gym.loop import HapticLoop
from haptic_gym.metrics import transparency
from haptic_gym.passivity import make_controller
from haptic_gym.world.wall import Wall

WALL = -0.17


@pytest.mark.parametrize("tick", ["compiled", "python"])
@pytest.mark.parametrize("pc", ["prioritized-active-set", "tdpa", "none"])
def test_the_run_counters_are_the_traces_force_error(pc, tick) -> None:
    loop = HapticLoop(make_controller(pc), wall=Wall(height=WALL, active=True), tick=tick)
    loop.reset(position=(0.0, 0.0, WALL + 0.003), target=(0.0, 0.0, WALL - 0.05))
    loop.enable_trace(3000)
    err = 0.0
    contact = 0
    for k in range(150):
        if k == 75:
            loop.set_target_velocity((0.08, -0.03, 0.0))
        s = loop.run(20)
        err += s.force_error_sq
        contact += s.contact_ticks
    tr = loop.trace
    assert contact == int(np.sum(tr["contact"])) > 1000
    m = transparency(tr)
    assert math.sqrt(err / contact) == pytest.approx(m["force_rms_error"], rel=1e-9)
    if pc != "none":
        assert err > 0.0  # the PC took the force off the reference somewhere


def test_the_force_error_term_is_off_by_default_and_its_formula_when_on() -> None:
    def steps(weights):
        env = gym.make("HapticWall-v0", controller="prioritized-active-set",
                       reward_weights=weights)  # fmt: skip
        env.reset(seed=2)
        rows = []
        for _ in range(150):
            _o, r, term, trunc, info = env.step(np.array([0.0, 0.0, -1.0], dtype=np.float32))
            rows.append((r, info, env.unwrapped.loop.last_stats))
            if term or trunc:
                break
        env.close()
        return rows

    off = steps(None)
    assert all(info["reward_force_error"] == 0.0 for _r, info, _s in off)
    on = steps({"force_error": 4.0})
    paid = [info for _r, info, _s in on if info["reward_force_error"] > 0.0]
    assert len(paid) > 20  # pressing into the active wall: the PC moves the force
    for (r_off, i_off, _s), (r_on, i_on, run) in zip(off, on, strict=True):
        # the same motion (the term changes the reward, not the physics)
        assert i_on["energy_true"] == i_off["energy_true"]
        assert r_on == pytest.approx(r_off + i_on["reward_force_error"], rel=1e-12, abs=1e-15)
        assert r_on == pytest.approx(sum(i_on[f"reward_{k}"] for k in REWARD_TERMS), abs=1e-12)
        # the formula, from the step's own counters
        c = run.contact_ticks
        want = 0.0
        if c:
            want = 4.0 * (c / run.ticks) * math.sqrt(run.force_error_sq / c) / FORCE_ERROR_SCALE
        assert i_on["reward_force_error"] == pytest.approx(want, rel=1e-12, abs=1e-15)
