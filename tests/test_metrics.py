"""Each metric on a small trace whose numbers are worked by hand."""

import numpy as np
import pytest

from haptic_gym import metrics

TS = 2e-4


def trace4():
    """Four ticks, τ_max = (1, 1, 0.5) N·m.

    τ_cmd: tick 0 inside; tick 1 joint 1 at 1.5 (excess 0.5); tick 2 joint 3 at -0.75
    (excess 0.25 = 50 % of its limit); tick 3 inside. Contact on ticks 1, 2 and 3 with a loss
    between none of them; applied normal forces 10, -2 (a pull), 12 N.
    """
    z3 = np.zeros((4, 3))
    return {
        "ts": TS,
        "t": np.arange(4) * TS,
        "tau_cmd": np.array([[0.5, 0, 0], [1.5, 0, 0], [0, 0, -0.75], [0.2, 0.2, 0.2]]),
        "tau_max": np.tile([1.0, 1.0, 0.5], (4, 1)),
        "ref_scale": np.array([1.0, 1.0, 0.5, 1.0]),
        "energy_true": np.array([0.0, -1e-3, -3e-3, -2e-3]),
        "energy_obs": np.array([0.0, -1e-3, -2e-3, 0.0]),
        "energy_obs_after": np.array([0.0, 0.0, -1e-3, 0.0]),
        "contact": np.array([False, True, True, True]),
        "f_applied": np.array([[0, 0, 0], [0, 0, 10.0], [0, 0, -2.0], [0, 0, 12.0]]),
        "f_wall": np.array([[0, 0, 0], [0, 0, 10.0], [0, 0, 8.0], [0, 0, 12.0]]),
        "penetration": np.array([-1e-3, 5e-4, 4e-4, 6e-4]),
        "dissipated": np.array([0.0, 1e-3, 1e-3, 0.0]),
        "f_ref": np.array([[0, 0, 0], [0, 0, 1.0], [0, 0, 1.0], [0, 0, 1.0]]),
        "v": np.array([[0, 0, 0], [0, 0, 1.0], [0, 0, -1.0], [0, 0, 1.0]]),
        "alpha": np.array([0.0, 4.0, 2.0, 0.0]),
        "alpha_o": np.array([0.0, 0.0, 1.0, 0.0]),
        "tau_ref": z3,
        "qdot": np.array([[0, 0, 0], [10.0, 0, 0], [0, 0, 10.0], [0, 0, 0]]),
    }


def test_limit_violation():
    """2 of 4 ticks exceed; peak 0.25/0.5 = 0.5; impulse (0.5 + 0.25)·Ts; one of 4 scaled."""
    m = metrics.limit_violation(trace4())
    assert m["violation_share"] == 0.5
    assert m["violation_peak"] == pytest.approx(0.5)
    assert m["violation_impulse"] == pytest.approx(0.75 * TS)
    assert m["violation_impulse_j1"] == pytest.approx(0.5 * TS)
    assert m["violation_impulse_j2"] == 0.0
    assert m["violation_impulse_j3"] == pytest.approx(0.25 * TS)
    assert m["ref_infeasible_share"] == 0.25


def test_amplifying_violations():
    """Violating ticks 1 and 2; tick 2 has f_ref·v = -1 < 0 with demand: 1 of 4 ticks, half of
    the violations."""
    m = metrics.amplifying_violations(trace4())
    assert m["amplifying_violation_share"] == 0.25
    assert m["amplifying_violation_fraction"] == 0.5


def test_passivity():
    """min true -3 mJ, final -2 mJ, min observed -2 mJ, residual left on 1 of 4 ticks."""
    m = metrics.passivity(trace4())
    assert m == pytest.approx(
        {
            "energy_true_min": -3e-3,
            "energy_true_final": -2e-3,
            "energy_obs_min": -2e-3,
            "residual_share": 0.25,
        }
    )


def test_transparency():
    """Contact ticks 1..3: errors 0, |-2 - 0.5·8| = 6, 0 -> RMS sqrt(36/3); mean force
    (10 - 2 + 12)/3; one pull in three; no loss (contact never ends)."""
    m = metrics.transparency(trace4())
    assert m["force_rms_error"] == pytest.approx(np.sqrt(12.0))
    assert m["contact_force_mean"] == pytest.approx(20.0 / 3.0)
    assert m["inversion_share"] == pytest.approx(1 / 3)
    assert m["contact_losses"] == 0.0
    assert m["contact_share"] == 0.75
    tr = trace4()
    tr["contact"] = np.array([True, False, True, False])
    assert metrics.transparency(tr)["contact_losses"] == 2.0


def test_dissipation():
    """Demands 1 and 2 mJ, 1 mJ dissipated on each: per-tick ratios 1 and 1/2, mean 3/4.
    Limits (τ_ref = 0): tick 1 Ts·1·10 = 2 mJ capped at the 1 mJ demand; tick 2 Ts·0.5·10 =
    1 mJ: ratios 1 and 1. Mean damping over the two active ticks (4 + 3)/2; tick 2 has
    f_ref·v < 0 with demand: 1 of 4."""
    m = metrics.dissipation(trace4())
    assert m["dissipation_vs_demand"] == pytest.approx(0.75)
    np.testing.assert_allclose(metrics.physical_limits(trace4()), [0, 1e-3, 1e-3, 0])
    assert m["dissipation_vs_limit"] == pytest.approx(1.0)
    assert m["damping_mean"] == pytest.approx(3.5)
    assert m["amplifying_share"] == 0.25


def test_stability():
    """Peak 0.6 mm; RMS over contact; with settle = 0 the oscillation is the std of the
    normal force from the first contact (10, -2, 12)."""
    m = metrics.stability(trace4(), settle=0.0)
    assert m["penetration_peak"] == pytest.approx(6e-4)
    assert m["penetration_rms"] == pytest.approx(np.sqrt((25 + 16 + 36) / 3) * 1e-4)
    assert m["oscillation"] == pytest.approx(np.std([10.0, -2.0, 12.0]))


def test_chatter():
    """Contact on ticks 1-3; the commanded torque jumps by 1.0, 1.5 and 1.9 of a limit (ticks
    0→1 joint 1; 1→2 joints 1 and 3; 2→3 joint 3: 0.95 of its 0.5 N·m): all over a half."""
    m = metrics.chatter(trace4())
    assert m["chatter_share"] == 1.0
    assert m["torque_jump_mean"] == pytest.approx((1.0 + 1.5 + 1.9) / 3)
    tr = trace4()
    tr["tau_cmd"] = np.tile([0.1, 0.2, 0.3], (4, 1))  # constant torque: no chatter
    assert metrics.chatter(tr) == {"chatter_share": 0.0, "torque_jump_mean": 0.0}
    tr["tau_cmd"][3] = [0.1, 0.2, 0.3 + 0.24]  # 0.48 of the 0.5 N·m limit: below a half
    assert metrics.chatter(tr)["chatter_share"] == 0.0


def test_summarize_is_flat_floats_and_no_contact_is_defined():
    s = metrics.summarize(trace4())
    assert all(isinstance(v, float) for v in s.values())
    tr = trace4()
    tr["contact"] = np.zeros(4, bool)
    s = metrics.summarize(tr)
    assert s["contact_force_mean"] == 0.0 and s["oscillation"] == 0.0
