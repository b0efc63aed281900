"""Sensing and actuation options: each model checked against an independent offline computation
on the trace it produced (encoder quantum, the three velocity estimators, delay, amplifier lag),
plus friction and the two presets."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from haptic_gym.device.options import PRESETS, DeviceOptions, device_options
from haptic_gym.loop import TS, HapticLoop
from haptic_gym.passivity import make_controller
from haptic_gym.world.wall import Wall

WALL = -0.17


def run(sensing, controller="prioritized-box", ticks=3000, active=True, target_dz=-0.06):
    """Approach and press on the wall: the hand target below the wall pulls the handle in."""
    loop = HapticLoop(
        make_controller(controller, ts=TS), wall=Wall(height=WALL, active=active), sensing=sensing
    )
    loop.reset(position=(0.0, 0.0, WALL + 0.004), target=(0.0, 0.0, WALL + target_dz))
    loop.enable_trace(ticks)
    assert loop.run(ticks).ticks == ticks
    assert not loop.diverged, loop.diverged_reason
    return loop, loop.trace


def test_presets_and_overrides() -> None:
    assert device_options() is PRESETS["ideal"]
    real = device_options("realistic")
    assert real.quantum == pytest.approx(2 * math.pi / 40960)  # 1.53e-4 rad
    assert real.quantum == pytest.approx(1.534e-4, rel=1e-3)
    custom = device_options({"preset": "realistic", "delay_ticks": 3})
    assert custom.delay_ticks == 3 and custom.encoder_cpr == 4096
    assert custom.name == "realistic+custom"
    assert device_options({"velocity": "lsq"}).name == "ideal+custom"
    with pytest.raises(ValueError, match="unknown sensing option"):
        device_options({"encoder_lines": 1024})
    with pytest.raises(ValueError, match="velocity must be one of"):
        DeviceOptions(velocity="kalman")
    with pytest.raises(ValueError, match="amplifier_bandwidth"):
        DeviceOptions(amplifier_bandwidth=float("nan"))
    with pytest.raises(ValueError, match="delay_ticks"):
        DeviceOptions(delay_ticks=1.5)  # type: ignore[arg-type]


def test_encoder_angles_are_whole_counts() -> None:
    _loop, tr = run({"encoder_cpr": 4096})
    quantum = 2 * math.pi / 40960
    counts = tr["q"] / quantum
    assert np.allclose(counts, np.round(counts), rtol=0, atol=1e-6)
    # backward difference of quantized angles: velocities are whole multiples of q/Ts
    steps = tr["qdot"] * TS / quantum
    assert np.allclose(steps, np.round(steps), rtol=0, atol=1e-6)
    assert np.ptp(tr["q"][:, 0]) > 10 * quantum  # the device did move


def test_lowpass_velocity_matches_an_offline_filter() -> None:
    _loop, tr = run({"velocity": "lowpass", "velocity_cutoff": 300.0})
    a = math.exp(-2 * math.pi * 300.0 * TS)
    dq = np.diff(tr["q"], axis=0, prepend=tr["q"][:1]) / TS
    expect = signal.lfilter([1 - a], [1, -a], dq, axis=0)
    assert np.allclose(tr["qdot"], expect, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("window", [2, 5, 8])
def test_lsq_velocity_is_the_slope_of_a_line_fit(window: int) -> None:
    _loop, tr = run({"velocity": "lsq", "velocity_window": window})
    q = tr["q"]
    t = np.arange(window) * TS
    for k in range(window, len(q), 97):
        slope = np.polyfit(t, q[k - window + 1 : k + 1], 1)[0]
        assert np.allclose(tr["qdot"][k], slope, rtol=1e-7, atol=1e-9), k
    # the window starts filled with the rest angle: the first samples see a device at rest
    assert np.allclose(tr["qdot"][0], 0.0)


def test_delay_holds_the_command_of_earlier_ticks() -> None:
    for d in (1, 3):
        _loop, tr = run({"delay_ticks": d}, controller="norm-limited")
        sat = np.clip(tr["tau_cmd"], -tr["tau_max"], tr["tau_max"])
        assert np.allclose(tr["tau_applied"][d:], sat[:-d], rtol=0, atol=1e-12)
        assert np.all(tr["tau_applied"][:d] == 0.0)


def test_amplifier_lag_applies_the_mean_of_a_first_order_response() -> None:
    bw = 1000.0
    _loop, tr = run({"amplifier_bandwidth": bw})
    lam = 2 * math.pi * bw * TS
    a = math.exp(-lam)
    sat = np.clip(tr["tau_cmd"], -tr["tau_max"], tr["tau_max"])
    y = np.zeros(3)
    for k in range(len(sat)):
        # mean over the tick of y(t) = u + (y0 - u) e^{-λ t/Ts}: integrate it numerically
        s = np.linspace(0.0, 1.0, 2001)
        resp = sat[k][None, :] + (y - sat[k])[None, :] * np.exp(-lam * s)[:, None]
        mean = np.trapezoid(resp, s, axis=0)
        assert np.allclose(tr["tau_applied"][k], mean, rtol=1e-6, atol=1e-9), k
        y = sat[k] + (y - sat[k]) * a
        if k > 400:
            break
    # the lag never leaves the box
    assert np.all(np.abs(tr["tau_applied"]) <= tr["tau_max"] * (1 + 1e-12))


def test_true_energy_books_the_applied_torque_under_delay_and_lag() -> None:
    """E_true is the work of the torque really applied, whatever delayed or filtered it."""
    _loop, tr = run({"delay_ticks": 1, "amplifier_bandwidth": 2000.0}, controller="none")
    # encoders are exact here: the displacement observer books the same energy from the
    # torque it was told was held (the applied one)
    assert np.allclose(tr["energy_obs"], tr["energy_true"], rtol=0, atol=1e-12)
    work = -np.cumsum(np.sum(tr["tau_applied"][:-1] * np.diff(tr["q"], axis=0), axis=1))
    assert np.allclose(tr["energy_true"][1:], work, rtol=1e-9, atol=1e-12)


def test_coulomb_friction_holds_a_small_torque() -> None:
    """Out of contact, no hand: a constant joint torque below the Coulomb level moves nothing,
    above it the joint turns."""
    from haptic_gym.world.hand import HandImpedance

    class Const:
        name = "const"
        energy = 0.0

        def __init__(self, tau):
            self.res = type("R", (), {})()
            self.res.f_cmd = np.array(tau, dtype=float)
            self.res.dissipated = self.res.alpha = self.res.alpha_o = self.res.energy = 0.0

        def reset(self):
            pass

        def step(self, f_ref, v, f_max, dx=None, f_held=None):
            return self.res

    moved = {}
    for tau in (0.03, 0.12):
        loop = HapticLoop(
            Const((tau, 0.0, 0.0)),
            hand=HandImpedance.none(),
            sensing={"coulomb_friction": 0.065},
        )
        loop.reset()
        q0 = loop.encoder_angles
        loop.run(2000)
        moved[tau] = abs(loop.encoder_angles[0] - q0[0])
    assert moved[0.03] < 3e-5  # 0.4 s of creep: a fifth of an encoder count (1.53e-4 rad)
    assert moved[0.12] > 1e-3


@pytest.mark.parametrize("preset", list(PRESETS))
def test_presets_run_the_active_wall_stably(preset: str) -> None:
    loop, tr = run(preset, ticks=5000)
    assert loop.physics["sensing"] == preset
    assert np.all(np.isfinite(tr["tau_applied"]))
    assert np.all(np.abs(tr["tau_applied"]) <= tr["tau_max"] * (1 + 1e-12))
    assert tr["contact"][2500:].mean() > 0.5  # pressed on the wall
    assert tr["energy_true"].min() > -0.05  # the PC keeps the active wall in check (J)


def test_damper_inertia_takes_the_loops_known_delay_into_account() -> None:
    """Hulin's delayed sampled damper: the stable damping shrinks from 2m/Ts to 2m/(Ts+2Td); the
    loop hands geometry PCs m·Ts/(Ts+2Td) with Td its computation delay, the velocity filter's
    group delay and the amplifier's lag (0.2 + 0.318 + 0.080 ms for ``realistic``)."""
    from haptic_gym.loop.tick import damper_inertia, loop_delay, port_inertia

    ideal = HapticLoop(make_controller("none"))
    assert loop_delay(ideal) == 0.0
    np.testing.assert_allclose(damper_inertia(ideal), port_inertia(ideal), rtol=1e-15)
    real = HapticLoop(make_controller("none"), sensing="realistic")
    td = 2e-4 + 1 / (2 * math.pi * 500.0) + 1 / (2 * math.pi * 2000.0)
    assert loop_delay(real) == pytest.approx(td, rel=1e-12)
    np.testing.assert_allclose(
        damper_inertia(real), port_inertia(real) * TS / (TS + 2 * td), rtol=1e-12
    )
    lsq = HapticLoop(make_controller("none"), sensing={"velocity": "lsq", "velocity_window": 9})
    assert loop_delay(lsq) == pytest.approx(4 * TS)
