"""The 1-DoF P-F teleoperation loop (:mod:`haptic_gym.studies.teleop_analytic`): the exact
sampled-data model's eigenvalues against its own tick-by-tick stepping, the boundary's shape
over delay, the same loop as two MuJoCo sliders on the compiled tick, and TDPA on both sides
of the two-port holding it past the boundary.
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
from haptic_gym.world.channel import ChannelConfig

DELAYS_MS = (1, 2, 5, 10, 25, 50)


def _norm(states: np.ndarray) -> np.ndarray:
    return np.linalg.norm(states, axis=1)


def _growth(p: PFLoop, periods: int) -> float:
    """Growth per packet period of the simulated state norm over the run's second half."""
    s = _norm(simulate(p, periods))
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
    2.3 kN/m); without delay no wall on the scan's grid up to 1 MN/m is unstable."""
    p = PFLoop()
    assert boundary_stiffness(p) == 1e6
    kb = [boundary_stiffness(p.with_delay(d / 1000.0)) for d in DELAYS_MS]
    assert all(a > b for a, b in itertools.pairwise(kb)), kb
    assert kb[0] == pytest.approx(12038, rel=0.01) and kb[-1] == pytest.approx(2309, rel=0.01)


def test_a_loop_whose_stable_walls_are_not_an_interval_is_refused(monkeypatch) -> None:
    from haptic_gym.studies import teleop_analytic as ta

    # stable, unstable, then stable again over k_e
    monkeypatch.setattr(ta, "spectral_radius", lambda q: 1.1 if 1e2 < q.k_e < 1e4 else 0.9)
    with pytest.raises(ValueError, match="not an interval"):
        ta.boundary_stiffness(PFLoop())


def test_delays_round_to_whole_packets() -> None:
    p = PFLoop()
    assert p.with_delay(0.0104).d == 10 and p.with_delay(0.0).d == 0
    assert spectral_radius(replace(p, d=3)) == spectral_radius(p.with_delay(0.003))


@pytest.mark.parametrize(
    ("delay_ms", "factor", "b_e"),
    [(0, 0.8, 0.0), (0, 1.25, 0.0), (10, 0.8, 0.0), (10, 1.25, 0.0), (10, 1.25, 5.0)],
)
def test_the_mujoco_pair_is_the_model(delay_ms, factor, b_e) -> None:
    """The loop in the simulator (two MuJoCo sliders on the compiled tick, the packets from
    Python) against the model's own stepping: each of the four state components the same to
    2e-5 of the initial displacement for 400 packet periods, on both sides of the 10 ms
    boundary and, without delay (stable up to 1 MN/m), at 16 and 25 kN/m walls; once with a
    damped wall. The gap is MuJoCo's RK4 against the exact discretization (measured: 3e-8
    relative at 10 ms, 5e-6 at 0 ms where ω·Ts is larger)."""
    p = replace(PFLoop(b_e=b_e).with_delay(delay_ms / 1000.0))
    kb = boundary_stiffness(p) if delay_ms else 20000.0
    q = replace(p, k_e=factor * kb)
    want, got = simulate(q, 400), mujoco_pair(q, 400)
    np.testing.assert_allclose(got, want, rtol=2e-5, atol=2e-5 * 1e-3)
    if delay_ms:  # and so it decays or grows as the eigenvalues say
        n = _norm(got)
        assert (n[-1] < n[200]) == (spectral_radius(q) < 1.0) == (factor < 1.0)


@pytest.mark.parametrize("factor", [1.25, 3.0])
def test_tdpa_on_both_sides_holds_the_pair_past_the_boundary(factor) -> None:
    """10 ms each way, the wall 1.25x and 3x past the boundary, the slider's 30 N motors:
    without a PC the pair oscillates into its limit cycle at the motors' saturation; with
    TDPA on both sides' port force, each acting on its side of the two-port (the packets
    carry the senders' input energies), it settles, in both observer forms, and is still
    settling at the end; the power form's observed energy never goes below zero (measured:
    final norm 3e-5 and 5e-10 m against a 1 mm start in the power form, 4e-5 and 1.5e-5 in
    the displacement form)."""
    p = PFLoop().with_delay(0.010)
    q = replace(p, k_e=factor * boundary_stiffness(p))
    none = _norm(mujoco_pair(q, 1000, limit=30.0))
    assert none[-1] > 5e-3  # 1 mm grew to a saturated oscillation
    for observer in ("power", "displacement"):
        energies: list = []
        run = mujoco_pair(q, 1000, pc="tdpa", observer=observer, energies=energies, limit=30.0)
        held = _norm(run)
        assert np.all(np.isfinite(held)) and held[-1] < 1e-4 and held[-1] < held[500], observer
        if observer == "power":
            assert min(min(e) for e in energies) >= -1e-12


@pytest.mark.parametrize(
    "channel",
    [
        ChannelConfig(delay_s=0.010, jitter_s=0.002, reorder=True, loss=0.1, burst=3.0),
        ChannelConfig(delay_s=0.010, codec="deadband", k=0.1),
    ],
    ids=["jitter-reorder-loss", "deadband"],
)
def test_tdpa_holds_the_pair_over_a_lossy_channel(channel) -> None:
    """The channel's models in the loop (both ways): 10 ms with 2 ms of exponential jitter,
    reordering and 10 % Gilbert-Elliott loss in bursts of 3, or the perceptual deadband
    (k = 0.1). Past the boundary (1.5x) the pair without a PC saturates; TDPA on both sides
    settles it, and the power form's observed energy stays at or above zero: the receivers
    keep the largest energy seen, so a lost or late packet only understates the peer's
    (measured: 11.9 and 10.4 mm without a PC, 0.047 and 0.060 mm with TDPA, power form)."""
    p = PFLoop().with_delay(0.010)
    q = replace(p, k_e=1.5 * boundary_stiffness(p))
    kw = dict(limit=30.0, channels=(channel, channel), seed=1)
    assert _norm(mujoco_pair(q, 1000, **kw))[-1] > 5e-3
    energies: list = []
    held = _norm(mujoco_pair(q, 1000, pc="tdpa", observer="power", energies=energies, **kw))
    assert held[-1] < 1e-4 and held[-1] < held[500]
    assert min(min(e) for e in energies) >= -1e-12


def test_a_constant_delay_channel_is_the_models_queue() -> None:
    """``channels`` of a constant 10 ms are the model's ``d = 10`` packets exactly, and a
    channel at another packet rate is refused."""
    p = replace(PFLoop().with_delay(0.010), k_e=3000.0)
    c = ChannelConfig(delay_s=0.010)
    np.testing.assert_array_equal(mujoco_pair(p, 300), mujoco_pair(p, 300, channels=(c, c)))
    with pytest.raises(ValueError, match="the forward channel's rate must be the pair's packet"):
        mujoco_pair(p, 10, channels=(ChannelConfig(rate=500.0), c))
