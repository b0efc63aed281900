"""The paper's failure cases of the baselines, and the case the published bound misses."""

import numpy as np
import pytest

from haptic_gym.passivity import make_controller

TS = 2e-4
BIG_DEMAND = -1.0  # J: far more than any command in the box can dissipate in one tick


def per_axis_ok(c, m):
    return bool(np.all(np.abs(c) <= m * (1 + 1e-12)))


CASES = {
    # velocity dominated by joint 1, equal limits (the paper's fig. 2)
    "anisotropic-velocity": (np.array([1.0, 0.05, 0.05]), np.array([2.0, 2.0, 2.0])),
    # joint 2 limited to a third of the others (the paper's second case)
    "weak-axis": (np.array([0.3, 1.0, 0.3]), np.array([2.0, 2.0 / 3.0, 2.0])),
}


@pytest.mark.parametrize("case", CASES)
def test_norm_limited_breaks_an_axis_while_the_norm_holds(case):
    v, m = CASES[case]
    f = 0.3 * m * np.array([1.0, -1.0, 1.0])
    r = make_controller("norm-limited", ts=TS).dissipate(f, v, BIG_DEMAND, m)
    d = r.f_cmd - f
    assert np.linalg.norm(d) <= np.linalg.norm(m) * (1 + 1e-12)  # the norm bound holds
    assert not per_axis_ok(r.f_cmd, m)  # but one axis is commanded past its own limit


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("name", ["prioritized", "prioritized-box"])
def test_prioritized_keeps_every_axis(case, name):
    v, m = CASES[case]
    f = 0.3 * m * np.array([1.0, -1.0, 1.0])
    assert float(f @ v) > 0 or name == "prioritized-box"
    r = make_controller(name, ts=TS).dissipate(f, v, BIG_DEMAND, m)
    assert per_axis_ok(r.f_cmd, m)
    assert r.dissipated > 0


def test_reference_direction_inverts_the_force():
    f, v = np.array([0.0, 0.0, 5.0]), np.array([0.0, 0.0, 0.2])
    r = make_controller("reference-direction", ts=TS).dissipate(f, v, -1e-3, np.full(3, 10.0))
    assert r.f_cmd[2] < 0  # pulls the operator into the wall


def test_published_prioritized_leaves_the_box_when_demand_carries_over():
    """With the displacement observer: tick 1 the operator leaves the wall and the held force
    generated more energy than the PC can remove in one tick (the reference drops to zero and
    the residual carries over); tick 2 the operator pushes back in (f_ref·v < 0). The published
    stage-1 bound then lets the command grow to 2 f_ref, past the 15 N limit; ours stops at it."""
    m = np.array([20.0, 20.0, 15.0])
    f_ref = np.array([0.0, 0.0, 10.0])
    out = {}
    for name in ("prioritized", "prioritized-box"):
        pc = make_controller(name, ts=TS, observer="displacement")
        pc.reset()
        r1 = pc.step(
            f_ref,
            np.array([0, 0, 0.5]),
            m,
            dx=np.array([0, 0, 1e-4]),
            f_held=np.array([0, 0, 14.0]),
        )
        assert r1.energy == pytest.approx(-1.4e-3)
        assert r1.residual > 0  # could not pay it all
        r2 = pc.step(f_ref, np.array([0, 0, -0.1]), m, dx=np.array([0, 0, -2e-5]))
        assert float(f_ref @ np.array([0, 0, -0.1])) < 0
        out[name] = r2.f_cmd.copy()
    assert out["prioritized"][2] == pytest.approx(20.0)  # 2 f_ref: outside the box
    assert not per_axis_ok(out["prioritized"], m)
    assert out["prioritized-box"][2] == pytest.approx(15.0)  # stops at the limit
    assert per_axis_ok(out["prioritized-box"], m)
