"""The physical-limit oracle: closed form against the LP."""

import numpy as np
import pytest
from hypothesis import given
from pc_strategies import TS, ticks

from haptic_gym.passivity import make_controller, physical_limit, physical_limit_lp


@given(tick=ticks(max_n=5))
def test_closed_form_equals_lp_on_the_box(tick):
    f, v, e, m = tick
    n = len(f)
    lp = physical_limit_lp(f, v, e, np.diag(1.0 / m), np.ones(n), TS)
    assert physical_limit(f, v, e, m, TS) == pytest.approx(lp, rel=1e-7, abs=1e-13)


@given(tick=ticks(n=3))
def test_cartesian_port_lp_equals_joint_port_closed_form(tick):
    """Cartesian force f with joint limits |Jᵀ f| <= τ_max: the LP in Cartesian coordinates
    equals the closed form in joint coordinates (τ = Jᵀ f, q̇ = J⁻¹ ẋ)."""
    tau_ref, qd, e, tau_max = tick
    j = np.array([[1.0, 0.3, -0.2], [0.1, 0.8, 0.4], [-0.3, 0.2, 1.2]])
    f_cart = np.linalg.solve(j.T, tau_ref)
    xd = j @ qd
    lp = physical_limit_lp(f_cart, xd, e, j.T, tau_max, TS)
    assert lp == pytest.approx(physical_limit(tau_ref, qd, e, tau_max, TS), rel=1e-6, abs=1e-12)


@pytest.mark.parametrize("name", ["norm-limited", "prioritized", "prioritized-box", "qp"])
@given(tick=ticks(max_n=4))
def test_no_box_command_dissipates_more_than_the_limit(name, tick):
    f, v, e, m = tick
    r = make_controller(name, ts=TS).dissipate(f, v, e, m)
    if np.all(np.abs(r.f_cmd) <= m * (1 + 1e-12)):
        assert r.dissipated <= physical_limit(f, v, e, m, TS) * (1 + 1e-7) + 1e-15


def test_limit_is_capped_at_the_demand_and_zero_without_demand():
    f, v, m = np.array([0.0, 0, 1]), np.array([0.0, 0, 1]), np.ones(3)
    assert physical_limit(f, v, 1.0, m, TS) == 0.0
    assert physical_limit(f, v, -1e-9, m, TS) == pytest.approx(1e-9)
    assert physical_limit(f, v, -1.0, m, TS) == pytest.approx(TS * 2.0)


def test_benchmark_inputs_carry_the_oracles_limit():
    from haptic_gym.passivity.inputs import controller_inputs

    d = controller_inputs(200, seed=3)
    for k in range(200):
        expect = physical_limit(d["f_ref"][k], d["v"][k], d["energy"][k], d["f_max"][k], TS)
        assert d["limit"][k] == pytest.approx(expect, rel=1e-12, abs=1e-18)
