"""Each metric on a small trace whose numbers are worked by hand."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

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
        "tau_applied": z3,
        "q": z3,
        "f_cmd": np.array([[0, 0, 0], [0, 0, 1.0], [0, 0, 1.0], [0, 0, 1.0]]),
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


def test_metric_names_are_what_summarize_returns():
    # METRIC_NAMES is what a suite's scoring may name (leaderboard.suite refuses the rest)
    assert tuple(metrics.summarize(trace4())) == metrics.METRIC_NAMES


# ---------------------------------------------------------------- chatter and conservatism
FS = 1.0 / TS  # 5 kHz


def force_trace(fz: np.ndarray) -> dict:
    """A trace whose commanded Cartesian force is ``fz`` along z (N), one row per tick."""
    f = np.zeros((len(fz), 3))
    f[:, 2] = fz
    return {"ts": TS, "f_cmd_cart": f}


@given(
    freq=st.floats(10.0, 60.0),
    amp=st.floats(0.1, 50.0),
    offset=st.floats(-20.0, 20.0),
)
@settings(max_examples=20, deadline=None)
def test_hf_power_share_of_a_slow_sine_is_near_zero(freq, amp, offset):
    """A sine below 100 Hz (with any offset) keeps almost all its power below the cut."""
    t = np.arange(5000) * TS
    m = metrics.force_spectrum_share(force_trace(offset + amp * np.sin(2 * np.pi * freq * t)))
    assert m["hf_power_share"] < 0.02


@given(freq=st.floats(200.0, 2000.0), amp=st.floats(0.1, 50.0))
@settings(max_examples=20, deadline=None)
def test_hf_power_share_of_a_fast_sine_is_near_one(freq, amp):
    t = np.arange(5000) * TS
    m = metrics.force_spectrum_share(force_trace(amp * np.sin(2 * np.pi * freq * t)))
    assert m["hf_power_share"] > 0.98


def test_hf_power_share_splits_equal_sines_in_half():
    """Equal-amplitude 30 Hz and 600 Hz sines: half the power on each side of 100 Hz."""
    t = np.arange(10000) * TS
    fz = np.sin(2 * np.pi * 30 * t) + np.sin(2 * np.pi * 600 * t)
    assert metrics.force_spectrum_share(force_trace(fz))["hf_power_share"] == pytest.approx(
        0.5, abs=0.02
    )
    assert metrics.force_spectrum_share(force_trace(np.full(100, 3.0)))["hf_power_share"] == 0.0
    freq, psd = metrics.force_spectrum(force_trace(fz))
    assert freq[np.argmax(psd)] == pytest.approx(30, abs=FS / metrics.WELCH_SEGMENT)


def action_trace(d: np.ndarray, f_ref: float = 2.0, f_max: float = 5.0) -> dict:
    """A trace whose PC action along port axis 1 is ``d`` over a constant reference."""
    n = len(d)
    fr = np.tile([f_ref, 0.0, 0.0], (n, 1))
    fc = fr.copy()
    fc[:, 0] += d
    return {"ts": TS, "f_ref": fr, "f_cmd": fc, "f_max": np.full((n, 3), f_max)}


@given(
    amp=st.floats(0.01, 3.0),
    half_period=st.integers(1, 50),
    periods=st.integers(2, 40),
)
@settings(max_examples=30, deadline=None)
def test_pc_activity_of_an_on_off_square_wave(amp, half_period, periods):
    """The PC damps with ``-amp`` for half of each period and is off for the other half:
    duty 1/2, and every switch moves the action by ``amp``: ``2·periods·amp`` over the trace
    (less the first switch off at t = 0, which is not a change)."""
    on = np.r_[np.full(half_period, -amp), np.zeros(half_period)]
    d = np.tile(on, periods)
    m = metrics.pc_activity(action_trace(d))
    assert m["pc_duty"] == pytest.approx(0.5)
    switches = 2 * periods - 1
    assert m["pc_tv_rate"] == pytest.approx(switches * amp / (len(d) * TS), rel=1e-9)


def test_pc_activity_of_no_action_and_of_rounding():
    d = np.zeros(200)
    assert metrics.pc_activity(action_trace(d)) == {"pc_tv_rate": 0.0, "pc_duty": 0.0}
    d[::2] = 1e-12  # below ACTION_TOL·f_max = 5e-9: rounding, not action
    assert metrics.pc_activity(action_trace(d))["pc_duty"] == 0.0


def energy_trace(tau_ref: float, tau_applied: np.ndarray, dq: np.ndarray) -> dict:
    """Joint 1 moves by ``dq[k]`` into tick k+1 under a held reference ``tau_ref`` (N·m) and
    the applied torques ``tau_applied``."""
    n = len(dq) + 1
    q = np.zeros((n, 3))
    q[1:, 0] = np.cumsum(dq)
    tr = np.zeros((n, 3))
    tr[:, 0] = tau_ref
    ta = np.zeros((n, 3))
    ta[:-1, 0] = tau_applied
    return {"ts": TS, "q": q, "tau_ref": tr, "tau_applied": ta}


@given(
    tau=st.floats(0.1, 2.0),
    step=st.floats(1e-5, 1e-3),
    n=st.integers(2, 200),
    over=st.floats(0.0, 2.0),
)
@settings(max_examples=30, deadline=None)
def test_conservatism_of_a_generating_reference(tau, step, n, over):
    """A reference pushing along the motion generates ``tau·n·step`` J. A PC that cancels it
    exactly is not conservative; one that applies ``-over·tau`` beyond cancelling dissipates
    ``over·tau·n·step`` J more than needed."""
    dq = np.full(n, step)
    need = tau * n * step
    exact = metrics.conservatism(energy_trace(tau, np.zeros(n), dq))
    assert exact["needed_dissipation"] == pytest.approx(need, rel=1e-9)
    assert exact["conservatism"] == pytest.approx(0.0, abs=1e-12 * need)
    heavy = metrics.conservatism(energy_trace(tau, np.full(n, -over * tau), dq))
    assert heavy["conservatism"] == pytest.approx(over * need, rel=1e-9, abs=1e-15)
    idle = metrics.conservatism(energy_trace(tau, np.full(n, tau), dq))  # no PC: deficit left
    assert idle["conservatism"] == pytest.approx(-need, rel=1e-9)


def test_conservatism_counts_only_the_deepest_deficit():
    """Out and back under a constant reference (a conservative force): 5 mJ generated going
    out come back going in, so passivity needs only the deepest deficit, 5 mJ. Without a PC
    the action is 0 and the deficit is left (-5 mJ); a PC that zeroes the force both ways
    dissipates 5 mJ going out and gives them back going in: also -5 mJ on balance."""
    tau, step = 1.0, 1e-3
    dq = np.r_[np.full(5, step), np.full(5, -step)]
    none = metrics.conservatism(energy_trace(tau, np.full(10, tau), dq))
    assert none["needed_dissipation"] == pytest.approx(5 * step)
    assert none["pc_dissipated_true"] == 0.0
    assert none["conservatism"] == pytest.approx(-5 * step)
    zero = metrics.conservatism(energy_trace(tau, np.zeros(10), dq))
    assert zero["pc_dissipated_true"] == pytest.approx(0.0, abs=1e-15)
    assert zero["conservatism"] == pytest.approx(-5 * step)
    # a PC that damps only on the way out, exactly the deficit, is the least one: 0
    least = metrics.conservatism(energy_trace(tau, np.r_[np.zeros(5), np.full(5, tau)], dq))
    assert least["conservatism"] == pytest.approx(0.0, abs=1e-15)


def test_summarize_carries_the_new_metrics():
    s = metrics.summarize(trace4())
    for k in ("hf_power_share", "pc_tv_rate", "pc_duty", "conservatism", "needed_dissipation"):
        assert k in s
