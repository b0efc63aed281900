"""The 1-DoF P-F teleoperation loop's exact sampled-data model
(:mod:`haptic_gym.studies.teleop_analytic`): its eigenvalues against an independent
tick-by-tick simulation, and the boundary's shape over delay.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest

from haptic_gym.studies.teleop_analytic import (
    PFLoop,
    boundary_stiffness,
    mujoco_pair,
    simulate,
    spectral_radius,
)

DELAYS_MS = (1, 2, 5, 10, 25, 50)


def _growth(p: PFLoop, periods: int) -> float:
    """Growth per packet period of the simulated state norm over the run's second half."""
    s = simulate(p, periods)
    h = periods // 2
    return math.log(s[-1] / s[h]) / (periods - 1 - h)


@pytest.mark.parametrize("delay_ms", [1, 10, 25])
def test_the_eigenvalues_predict_the_simulation_across_the_boundary(delay_ms) -> None:
    p = PFLoop().with_delay(delay_ms / 1000.0)
    kb = boundary_stiffness(p)
    assert 1e3 < kb < 1e5
    below, above = replace(p, k_e=0.8 * kb), replace(p, k_e=1.25 * kb)
    assert spectral_radius(below) < 1.0 < spectral_radius(above)
    assert _growth(below, 3000) < 0.0 < _growth(above, 3000)
    # once the growing mode dominates, its rate is log ρ
    assert _growth(above, 6000) == pytest.approx(math.log(spectral_radius(above)), rel=0.05)


def test_the_boundary_falls_with_delay() -> None:
    """A wall that is stable at one delay goes unstable at a longer one: the boundary
    stiffness falls monotonically from 1 ms to 50 ms (measured: 12.0, 8.2, 4.8, 3.4, 2.5 and
    2.3 kN/m), and without delay the loop holds any wall up to 1 MN/m."""
    p = PFLoop()
    assert boundary_stiffness(p) == 1e6
    kb = [boundary_stiffness(p.with_delay(d / 1000.0)) for d in DELAYS_MS]
    assert all(a > b for a, b in itertools.pairwise(kb)), kb
    assert kb[0] == pytest.approx(12038, rel=0.01) and kb[-1] == pytest.approx(2309, rel=0.01)


def test_delays_round_to_whole_packets() -> None:
    p = PFLoop()
    assert p.with_delay(0.0104).d == 10 and p.with_delay(0.0).d == 0
    assert spectral_radius(replace(p, d=3)) == spectral_radius(p.with_delay(0.003))
    np.testing.assert_array_equal(simulate(p, 5), simulate(replace(p, d=0), 5))


@pytest.mark.parametrize("delay_ms", [0, 10])
@pytest.mark.parametrize("factor", [0.8, 1.25])
def test_the_mujoco_pair_is_the_model(delay_ms, factor) -> None:
    """The loop in the simulator (two MuJoCo sliders on the compiled tick, the packets from
    Python) against the model's own stepping: the same trajectory to 2e-5 for 400 packet
    periods, on both sides of the boundary. The gap is MuJoCo's RK4 against the exact
    discretization: measured 3e-8 at 10 ms (walls of 2.7 and 4.2 kN/m), 5e-6 without delay
    (16 and 25 kN/m, where ω·Ts is larger)."""
    p = PFLoop().with_delay(delay_ms / 1000.0)
    kb = boundary_stiffness(p) if delay_ms else 20000.0
    q = replace(p, k_e=factor * kb)
    want, got = simulate(q, 400), mujoco_pair(q, 400)
    np.testing.assert_allclose(got, want, rtol=2e-5, atol=1e-12)
    if delay_ms:  # and so it decays or grows as the eigenvalues say
        assert (got[-1] < got[200]) == (spectral_radius(q) < 1.0) == (factor < 1.0)


@pytest.mark.parametrize("factor", [1.25, 3.0])
def test_tdpa_on_both_sides_holds_the_pair_past_the_boundary(factor) -> None:
    """10 ms each way, the wall 1.25x and 3x past the boundary, the slider's 30 N motors:
    without a PC the pair oscillates into its limit cycle at the motors' saturation; with
    TDPA on both sides' port force, each acting on its side of the two-port (the packets
    carry the senders' input energies), it settles, in both observer forms; the power form's
    observed energy never goes below zero (measured: final norm 3e-5 and 5e-10 m against a
    1 mm start in the power form, 4e-5 and 1.5e-5 in the displacement form)."""
    p = PFLoop().with_delay(0.010)
    q = replace(p, k_e=factor * boundary_stiffness(p))
    none = mujoco_pair(q, 1000, limit=30.0)
    assert none[-1] > 5e-3  # 1 mm grew to a saturated oscillation
    for observer in ("power", "displacement"):
        energies: list = []
        held = mujoco_pair(q, 1000, pc="tdpa", observer=observer, energies=energies, limit=30.0)
        assert np.all(np.isfinite(held)) and held[-1] < 1e-4, observer
        if observer == "power":
            assert min(min(e) for e in energies) >= -1e-12
