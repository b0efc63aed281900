"""The paper's protocols: the force-regulating hand, the protocol's phases, its scenarios and
the measures :mod:`haptic_gym.experiments` reports (the claims are in test_paper_claims.py)."""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from haptic_gym.experiments import (
    APPROACH,
    CONTACT,
    ENTER,
    EXIT,
    alpha_per_tick,
    dissipation_components,
    phases,
)
from haptic_gym.operators.scripted import PaperProtocol, make_operator
from haptic_gym.scenarios import PAPER_SCENARIOS, SCRIPTED_SCENARIOS, get_scenario, run_scenario
from haptic_gym.world.hand import ForceRegulatingHand

#: Expected values come from simulated episodes: .ci/run repeats these on the other libm path.
pytestmark = pytest.mark.libm

finite = st.floats(-1e3, 1e3, allow_nan=False)


@given(
    force=st.floats(1.0, 50.0),
    felt=st.floats(0.0, 60.0),
    bw=st.floats(0.1, 10.0),
    k=st.floats(50.0, 2000.0),
)
def test_force_loop_pushes_towards_the_set_point_at_its_bandwidth(force, felt, bw, k):
    """Against a rigid wall the felt force changes at ``-K ż_target``; the law makes that
    ``2π·bw·(force - felt)``: down (ż < 0) when too light, up when too hard."""
    rate = ForceRegulatingHand(force, bw, 0.0).target_rate(felt, k)
    assert math.isclose(-k * rate, 2 * math.pi * bw * (force - felt), rel_tol=1e-9, abs_tol=1e-9)
    assert (rate < 0) == (felt < force) or math.isclose(felt, force)


@pytest.mark.parametrize(
    ("kw", "word"),
    [({"force": 0.0}, "force"), ({"bandwidth": -1.0}, "bandwidth"), ({"delay": math.nan}, "delay")],
)
def test_force_regulating_hand_rejects_bad_values_naming_them(kw, word):
    with pytest.raises(ValueError, match=word):
        ForceRegulatingHand(**kw)
    with pytest.raises(ValueError, match="stiffness"):
        ForceRegulatingHand().target_rate(10.0, 0.0)


@pytest.mark.parametrize(
    ("kw", "word"),
    [
        ({"direction": (0.0, 0.0)}, "direction"),
        ({"settle": -0.1}, "settle"),
        ({"exit_speed": 0.0}, "exit_speed"),
    ],
)
def test_paper_protocol_rejects_bad_values_naming_them(kw, word):
    with pytest.raises(ValueError, match=word):
        PaperProtocol(**kw)


def test_old_scenario_names_still_load_and_paper_ones_are_scripted():
    """suite-v0/v1 cells name the old scenarios; the paper's are added beside them."""
    for name in (
        "approach-hold",
        "slide-anisotropic",
        "weak-joint",
        "contact-compare",
        "tap",
        "smooth-random",
    ):
        assert get_scenario(name).name == name
    assert set(PAPER_SCENARIOS) == {"paper-exp1", "paper-exp2", "paper-exp3"}
    assert set(PAPER_SCENARIOS) <= set(SCRIPTED_SCENARIOS)
    assert isinstance(make_operator("paper-protocol"), PaperProtocol)


@cache
def passive_exp3():
    trace, info = run_scenario("prioritized", "paper-exp3", 3, active_wall=False)
    assert not info["diverged"]
    return trace


def test_paper_exp3_person_reaches_their_push_and_leaves_the_wall():
    """On a passive wall the force-seeking push settles at the person's set-point (25 N drawn
    ±10 %), without a scripted depth; the exit releases it and the episode ends out of contact,
    with each phase in its order."""
    tr = passive_exp3()
    ph = phases(tr, "paper-exp3")
    assert list(np.unique(ph)) == [APPROACH, ENTER, CONTACT, EXIT]
    assert np.all(np.diff(ph) >= 0)
    hold = ph == CONTACT
    late = hold & (tr["t"] > tr["t"][hold][0] + 1.0)
    fz = tr["f_applied"][late, 2]
    assert 22.5 < fz.mean() < 27.5
    assert fz.std() < 0.5  # the person's press is steady on a passive wall
    assert not tr["contact"][-100:].any()


@given(
    f=st.lists(st.tuples(finite, finite, finite), min_size=1, max_size=20),
    d=st.lists(st.tuples(finite, finite, finite), min_size=1, max_size=20),
)
@settings(max_examples=50)
def test_dissipation_components_split_the_dissipation_exactly(f, d):
    """``along² + orthogonal² = ‖f_cmd - f̂‖²`` and ``orthogonal >= 0``, whatever ``f̂``."""
    n = min(len(f), len(d))
    fr, dd = np.array(f[:n]), np.array(d[:n])
    along, orth = dissipation_components({"f_ref": fr, "f_cmd": fr + dd})
    total = np.linalg.norm(dd, axis=1)
    assert np.all(orth >= 0.0)
    assert np.allclose(along**2 + orth**2, total**2, rtol=1e-9, atol=1e-6)


def test_alpha_per_tick_counts_ticks_where_either_damps():
    base = {"alpha": np.array([0.0, 1.0, 2.0, 0.0]), "alpha_o": np.zeros(4)}
    other = {"alpha": np.array([0.0, 3.0, 1.0, 0.5]), "alpha_o": np.zeros(4)}
    got = alpha_per_tick(base, other)
    assert got["ticks"] == 3
    assert math.isclose(got["other_higher"], 2 / 3)
    assert math.isclose(got["other_higher_both"], 1 / 2)


def test_phases_refuse_a_scenario_that_is_not_a_paper_protocol():
    with pytest.raises(ValueError, match="approach-hold"):
        phases({"t": np.zeros(1), "contact": np.zeros(1)}, "approach-hold")
