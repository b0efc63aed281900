"""The two observer forms, on a sampled-data point mass pressed into an active wall."""

import numpy as np
import pytest

from haptic_gym.passivity import EnergyObserver, make_controller

TS = 2e-4
SUB = 10  # physics substeps per tick (20 µs), force held over the tick
K, B = 20000.0, -130.0  # active wall: damping b = -130 N·s/m (sign flipped)


def simulate(name, observer, ticks=3000, seed=0):
    """A 0.2 kg point mass held by a hand spring that presses into z < 0 and slides along x.

    Returns per-tick arrays: f_ref, f_cmd, alpha_o and the true port energy (J, from the held
    force and the true displacement)."""
    rng = np.random.default_rng(seed)
    pc = make_controller(name, ts=TS, observer=observer)
    pc.reset()
    m, kh, bh = 0.2, 400.0, 4.0
    x = np.array([0.0, 0.0, 0.002])
    v = np.zeros(3)
    x_prev = x.copy()
    held = np.zeros(3)
    f_max = np.array([15.0, 15.0, 15.0])
    out = {k: np.zeros((ticks, 3)) for k in ("f_ref", "f_cmd")}
    out["alpha_o"] = np.zeros(ticks)
    true_e = 0.0
    out["true_energy"] = np.zeros(ticks)
    phase = rng.uniform(0, 2 * np.pi)
    for k in range(ticks):
        t = k * TS
        vel = (x - x_prev) / TS
        pen = -x[2]
        f_ref = np.array([0.0, 0.0, K * pen - B * vel[2]]) if pen > 0 else np.zeros(3)
        s = np.max(np.abs(f_ref) / f_max)
        if s > 1:
            f_ref = f_ref / s
        r = pc.step(f_ref, vel, f_max, dx=x - x_prev, f_held=held)
        held = np.clip(r.f_cmd, -f_max, f_max)
        out["f_ref"][k], out["f_cmd"][k], out["alpha_o"][k] = f_ref, r.f_cmd, r.alpha_o
        x_prev = x.copy()
        target = np.array([0.02 * np.sin(2 * np.pi * 2 * t + phase), 0.0, -0.004])
        for _ in range(SUB):
            a = (held + kh * (target - x) - bh * v) / m
            v = v + a * (TS / SUB)
            x = x + v * (TS / SUB)
        true_e -= float(held @ (x - x_prev))
        out["true_energy"][k] = true_e
    return out


def test_power_form_makes_the_three_reference_aligned_pcs_one_controller():
    runs = {
        n: simulate(n, "power") for n in ("reference-direction", "prioritized", "prioritized-box")
    }
    a = runs["prioritized"]["f_cmd"]
    for name in ("reference-direction", "prioritized-box"):
        np.testing.assert_allclose(runs[name]["f_cmd"], a, atol=1e-6)
    # the low-priority stage never carries a meaningful damping in the power form
    assert np.max(np.abs(runs["prioritized"]["alpha_o"])) < 1e-6


def test_displacement_form_carries_residual_and_wakes_the_second_stage():
    run = simulate("prioritized-box", "displacement")
    assert np.mean(run["alpha_o"] > 1e-3) > 0.01  # a real damping, not rounding
    pub = simulate("prioritized", "displacement")
    assert np.max(np.abs(pub["f_cmd"] - run["f_cmd"])) > 1e-3  # the two now differ


@pytest.mark.parametrize("name", ["tdpa", "prioritized", "prioritized-box"])
def test_active_wall_generates_energy_and_the_pc_removes_it(name):
    """The sampled active wall pumps over a joule into the hand in 0.6 s with no PC; with a PC
    and the displacement observer (here equal to the true port energy, since it charges the
    held force against the true displacement) the energy deficit stays at the millijoule level."""
    assert simulate("none", "displacement")["true_energy"].min() < -1.0
    assert simulate(name, "displacement")["true_energy"].min() > -1e-2


def test_observer_forms_on_a_known_sequence():
    obs = EnergyObserver(TS, "power")
    e = obs.charge(obs.work(np.array([2.0]), np.array([0.5])))
    assert e == pytest.approx(-TS * 1.0)
    assert obs.book(TS * 0.4) == pytest.approx(-TS * 0.6) and obs.energy == pytest.approx(-TS * 0.6)
    d = EnergyObserver(TS, "displacement")
    w = d.work(np.array([9.0]), np.array([123.0]), dx=np.array([1e-3]), f_held=np.array([2.0]))
    assert w == pytest.approx(2e-3)  # held force × displacement, f_ref and v unused
    assert d.charge(w) == pytest.approx(-2e-3)
    assert d.book(5e-4) == pytest.approx(-1.5e-3) and d.energy == pytest.approx(-2e-3)
    with pytest.raises(ValueError, match="f_held"):
        d.work(np.array([1.0]), np.array([1.0]))
    with pytest.raises(ValueError, match="observer form"):
        EnergyObserver(TS, "kinetic")
    with pytest.raises(ValueError, match="ts"):
        EnergyObserver(0.0)


@pytest.mark.parametrize("name", ["tdpa", "prioritized-box", "norm-limited"])
def test_step_equals_observer_plus_dissipate(name):
    """step() is the observer followed by the pure dissipate().

    The two sides compute the same sums by different arithmetic paths (step's scalar fast path
    for n=3, the observer's np.dot): they may round differently in the last bit (they do under
    numpy 2.4.6), so they agree to a relative 1e-12, with an absolute floor (1e-15 J, 1e-12 N)
    for values near zero. A wrong term would be off by ~TS·|f·v| ~ 1e-4 J, far outside it.
    """
    rng = np.random.default_rng(3)
    pc = make_controller(name, ts=TS)
    ref = make_controller(name, ts=TS)
    obs = EnergyObserver(TS, "displacement")
    held = np.zeros(3)
    for _ in range(200):
        f, v, m = rng.normal(size=3), rng.normal(size=3), rng.uniform(1, 2, 3)
        f = np.clip(f, -m, m)
        r = pc.step(f, v, m)
        e = obs.charge(obs.work(f, v, None, held))
        expect = ref.dissipate(f, v, e, m)
        np.testing.assert_allclose(r.f_cmd, expect.f_cmd, rtol=1e-12, atol=1e-12)
        assert r.energy == pytest.approx(e, rel=1e-12, abs=1e-15)
        assert r.dissipated == pytest.approx(expect.dissipated, rel=1e-12, abs=1e-15)
        held = expect.f_cmd
