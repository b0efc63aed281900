"""Analytic golden tests of the simulator on the 1-DoF slider (issue 12).

The measured boundaries (:mod:`haptic_gym.studies.analytic`: MuJoCo RK4, one 0.2 ms step per
tick, the slider's tick, ideal sensing, no PC) against the closed forms:

* passivity, Colgate & Schenkel: ``b > K·T/2 + |B|``; measured as the zero of the display's net
  damping under the standard excitation (a 2 Hz swing of the pressed slider);
* stability with delay, Hulin et al. (IEEE TCST 2014): ``K_max ≈ 2b/(T + 2·T_d)``; measured as
  the zero of the free response's growth rate.

Each boundary is the zero of a criterion that is linear in ``K`` near it (the display damping
exactly, ``b + B - K·T/2`` at low frequency; the growth rate to first order), read off two runs
at ±10 % of the formula. Tolerance 0.5 % of ``K``: the fine grid (``haptic-gym bench analytic``,
``docs/env.md``) measured at most 3e-5 for passivity (B <= 0) and 7.7e-4 for Hulin up to 8
ticks of delay (where the formula itself is 9.5e-4 below the exact discrete-time boundary, and
the measurement within 1.9e-4 of the exact one); the short CI runs add up to 1e-3. CI cost:
about 5 s for the file (the simulations ~2 s).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import expm

from haptic_gym.device.slider import SLIDER_DAMPING, SLIDER_MASS
from haptic_gym.loop import TS
from haptic_gym.studies import analytic as A
from haptic_gym.world.hand import HandImpedance

#: Expected values come from simulated episodes: .ci/run repeats these on the other libm path.
pytestmark = pytest.mark.libm

B_DEV = SLIDER_DAMPING
TOL = 5e-3
#: Short runs for CI: passivity 0.1 s settling + one 0.5 s period, free response 0.3 s.
PASSIVITY_RUN = {"settle": 0.1, "periods": 1}
FREE_SECONDS = 0.3


def _zero(f, k1: float, k2: float) -> float:
    """The zero of the line through ``(k1, f(k1))`` and ``(k2, f(k2))``."""
    f1, f2 = f(k1), f(k2)
    assert f1 > 0.0 > f2 or f1 < 0.0 < f2, f"no sign change between {k1} and {k2}: {f1}, {f2}"
    return k1 - f1 * (k2 - k1) / (f2 - f1)


@pytest.mark.parametrize("wall_damping", [-0.75, -0.25, 0.0])
def test_passivity_boundary_matches_colgate(wall_damping: float) -> None:
    """B <= 0 (active or none): passive below Colgate's K, not above, boundary within 0.5 %."""
    k_formula = A.colgate_stiffness(B_DEV, wall_damping)

    def margin(k: float) -> float:
        return A.display_damping(k, wall_damping, **PASSIVITY_RUN)

    below, above = margin(0.9 * k_formula), margin(1.1 * k_formula)
    assert below > 0.0 > above
    k = _zero(margin, 0.9 * k_formula, 1.1 * k_formula)
    assert abs(k / k_formula - 1.0) < TOL, (k, k_formula)


def test_passive_wall_damping_measured_at_low_frequency() -> None:
    """B > 0: the 2 Hz excitation sees the low-frequency boundary b = K·T/2 - B, not Colgate's
    |B|, which comes from the Nyquist frequency (module docstring of
    haptic_gym.studies.analytic)."""
    wall_damping = 0.5
    k_low = 2.0 * (B_DEV + wall_damping) / TS
    k = _zero(
        lambda k: A.display_damping(k, wall_damping, **PASSIVITY_RUN), 0.9 * k_low, 1.1 * k_low
    )
    assert abs(k / k_low - 1.0) < TOL
    assert k > 2.0 * A.colgate_stiffness(B_DEV, wall_damping)  # far from the |B| bound


@pytest.mark.parametrize("delay_ticks", [0, 1, 3])
def test_stability_boundary_follows_hulin(delay_ticks: int) -> None:
    """No, one and several ticks of delay: stable below Hulin's K_max, unstable above."""
    k_formula = A.hulin_stiffness(B_DEV, delay_ticks)

    def sigma(k: float) -> float:
        return A.growth_rate(k, 0.0, delay_ticks, seconds=FREE_SECONDS)

    assert sigma(0.9 * k_formula) < 0.0 < sigma(1.1 * k_formula)
    k = _zero(sigma, 0.9 * k_formula, 1.1 * k_formula)
    assert abs(k / k_formula - 1.0) < TOL, (k, k_formula)


def test_euler_at_one_step_per_tick_hides_the_sampling_instability() -> None:
    """The check can fail: MuJoCo's semi-implicit Euler with one step per tick advances the held
    force by half a tick, cancelling the zero-order hold's lag, so a wall at 1.5x 2b/T still
    decays (at -b/2m) while RK4 grows. Why the loop defaults to RK4 (docs/env.md)."""
    k = 1.5 * A.hulin_stiffness(B_DEV, 0)
    euler = A.growth_rate(k, integrator="Euler", seconds=FREE_SECONDS)
    rk4 = A.growth_rate(k, integrator="RK4", seconds=FREE_SECONDS)
    assert rk4 > 0.0
    assert euler == pytest.approx(-B_DEV / (2.0 * SLIDER_MASS), rel=0.02)


@settings(max_examples=25)  # ~30 ms each (a bisection on eigenvalues); keeps CI at a few seconds
@given(
    mass=st.floats(0.05, 3.0),
    b=st.floats(0.2, 20.0),
    delay_ticks=st.integers(0, 8),
)
def test_hulin_is_the_small_damping_limit_of_the_exact_boundary(
    mass: float, b: float, delay_ticks: int
) -> None:
    """The exact discrete-time boundary (eigenvalues of the ZOH-exact loop) approaches Hulin's
    formula as b·T/m → 0: the relative gap stays below 2·(b·T/m)·(d + 1)."""
    exact = A.discrete_stability_stiffness(mass, b, 0.0, delay_ticks)
    hulin = A.hulin_stiffness(b, delay_ticks)
    delta = b * TS / mass
    assert abs(exact / hulin - 1.0) <= 2.0 * delta * (delay_ticks + 1)


def test_find_boundary_refuses_a_bracket_without_sign_change() -> None:
    with pytest.raises(ValueError, match="no sign change"):
        A.find_boundary(lambda k: k + 1.0, 1.0, 2.0)


def _sampled_data_reference(
    k: float, wall_damping: float, delay: int, n: int, pen0: float
) -> np.ndarray:
    """The slide position (m) of the textbook sampled-data loop, written independently of the
    simulator: the mass-damper propagated exactly over each tick (matrix exponential) under the
    held force ``K·pen - B·Δq/T`` (backward difference of the sampled position), applied
    ``delay`` ticks late; no force outside the wall."""
    m, b = SLIDER_MASS, SLIDER_DAMPING
    aug = np.zeros((3, 3))
    aug[0, 1], aug[1, 1], aug[1, 2] = TS, -b / m * TS, TS / m
    e = expm(aug)
    phi, gam = e[:2, :2], e[:2, 2]
    home, wall = -0.15, -0.17
    x = np.array([wall - pen0 - home, 0.0])
    prev = x[0]
    pending = [0.0] * delay
    out = np.empty(n)
    for i in range(n):
        q = x[0]
        pen = wall - (home + q)
        f = k * pen - wall_damping * (q - prev) / TS if pen > 0.0 else 0.0
        prev = q
        if delay:
            pending.append(f)
            f = pending.pop(0)
        out[i] = q
        x = phi @ x + gam * f
    return out


@settings(max_examples=20)
@given(
    k=st.floats(100.0, 30000.0),
    wall_damping=st.floats(-1.0, 1.0),
    delay=st.integers(0, 4),
    pen0=st.floats(1e-4, 5e-3),
)
def test_slider_tick_is_the_textbook_sampled_data_loop(
    k: float, wall_damping: float, delay: int, pen0: float
) -> None:
    """What the analytic bounds assume is what runs: MuJoCo's RK4 at one step per tick with the
    slider's tick (encoder, backward difference, wall, delay, ZOH) follows the exactly
    discretized loop to rounding (measured 7e-15 m over 3000 ticks; tolerance 1e-9 m)."""
    n = 600
    lp = A.slider_loop(
        k, wall_damping, HandImpedance.none(), delay, SLIDER_MASS, SLIDER_DAMPING, "RK4", 1
    )
    lp.reset(position=(0.0, 0.0, -0.17 - pen0))
    lp.enable_trace(n)
    lp.run(n)
    q = lp.trace["q"][:, 2]
    ref = _sampled_data_reference(k, wall_damping, delay, n, pen0)
    np.testing.assert_allclose(q, ref, rtol=0.0, atol=1e-9)


def test_study_reports_and_draws_a_small_grid(tmp_path) -> None:
    """The fine-grid command's pieces on a 1 × 1 grid: numbers, table and figure."""
    study = A.run_study(dampings=[-0.5], delays=[1], rtol=1e-2)
    (p,) = study["passivity"]
    (s,) = study["stability"]
    assert abs(p["rel_err_colgate"]) < 1e-2 and abs(s["rel_err_hulin"]) < 1e-2
    text = A.study_markdown(study)
    assert "| -0.50 |" in text and "Max relative error" in text
    path = tmp_path / "analytic.png"
    A.plot_study(study, str(path))
    assert path.stat().st_size > 10_000
