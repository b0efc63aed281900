"""The paper's claims, on the active wall with fixed seeds, as this simulation shows them.

Where the simulation disagrees with the paper the test asserts what we observe and says
``DISAGREES WITH THE PAPER`` in its docstring; the README explains each (section "Paper
claims"). Nothing was tuned to make a claim hold.
"""

from functools import cache

import numpy as np
import pytest

from haptic_gym.metrics import summarize
from haptic_gym.scenarios import run_scenario

SEED = 0


@cache
def episode(controller, scenario, observer="displacement", port="joint"):
    trace, info = run_scenario(controller, scenario, SEED, observer=observer, port=port)
    assert not info["diverged"], info.get("diverged_reason")
    s = summarize(trace)
    d = trace["tau_cmd"] - trace["tau_ref"]
    s["dissipation_norm_ratio"] = float(
        np.max(np.linalg.norm(d, axis=1) / np.linalg.norm(trace["tau_max"], axis=1))
    )
    return s


@pytest.mark.parametrize("scenario", ["slide-anisotropic", "weak-joint"])
def test_norm_limited_breaks_a_joint_limit_while_its_norm_bound_holds(scenario):
    """Experiments 1 and 2, default (displacement) observer: norm-limited commands a joint past
    its own limit while ‖τ_cmd - τ_ref‖ <= ‖τ_max‖ holds.

    Re-decided on converged physics (RK4×1, equal to RK4×4): in the slide on 1.8 % of the
    ticks (RK4×4: 1.9 %), with the command up to twice the limit (peak excess 1.0× the limit),
    in the weak-joint hold on 80 % (peak 4×). The first wave's 84 % for the slide was the
    Euler×2 integrator's error (Euler×2 still gives 84 %)."""
    s = episode("norm-limited", scenario)
    assert s["violation_share"] > 0.005  # more than rounding: tens of ticks in 2-3 s
    assert s["violation_peak"] > 0.5
    assert s["dissipation_norm_ratio"] <= 1.0 + 1e-9


def test_norm_limited_with_the_papers_observer():
    """With the paper's power-form observer the violation appears in Experiment 1 (slide) but,
    DISAGREES WITH THE PAPER, not in Experiment 2 (weak joint): with that observer the PC only
    acts while the operator leaves the wall, and the 6 N hold the weak joint can render asks too
    little dissipation to reach its limit."""
    assert episode("norm-limited", "slide-anisotropic", "power")["violation_share"] > 0.0
    assert episode("norm-limited", "weak-joint", "power")["violation_share"] == 0.0


@pytest.mark.parametrize("scenario", ["slide-anisotropic", "weak-joint"])
@pytest.mark.parametrize(
    ("controller", "observer"),
    [("prioritized", "power"), ("prioritized-box", "power"), ("prioritized-box", "displacement")],
)
def test_prioritized_keeps_every_joint_within_its_limit(scenario, controller, observer):
    assert episode(controller, scenario, observer)["violation_share"] == 0.0


def test_published_prioritized_leaves_the_box_with_the_exact_observer():
    """Beyond the paper: with the displacement observer, demand carries over and the published
    stage-1 bound amplifies f_ref past a joint's limit; prioritized-box never does. On
    converged physics on 4 % (slide) to 38 % (weak joint) of the ticks, every one of them in the
    amplifying case (Euler×2 gave 43-48 %)."""
    for scenario in ("approach-hold", "slide-anisotropic", "weak-joint", "contact-compare"):
        pub = episode("prioritized", scenario)
        assert pub["violation_share"] > 0.02
        assert pub["amplifying_violation_fraction"] > 0.5
        assert episode("prioritized-box", scenario)["violation_share"] == 0.0


def test_reference_direction_pulls_and_prioritized_never_does_cartesian_port():
    """In the Cartesian port (the PC's metric is the wall's: "along f_ref" is "along z"),
    reference-direction commands a pull into the wall on some contact ticks and the
    prioritized PCs on none."""
    assert episode("reference-direction", "approach-hold", port="cartesian")["inversion_share"] > 0
    for name in ("prioritized", "prioritized-box"):
        assert episode(name, "approach-hold", port="cartesian")["inversion_share"] == 0.0


def test_joint_port_orthogonal_stage_can_pull_in_cartesian_space():
    """Finding: in the joint port the second stage is orthogonal to τ_ref in joint space, which
    is not orthogonal to the wall normal in Cartesian space; with the displacement observer the
    prioritized PCs' commands then pull on a share of contact ticks. With the paper's power
    observer the second stage never acts and nothing pulls."""
    assert episode("prioritized-box", "approach-hold")["inversion_share"] > 0.0
    assert episode("prioritized-box", "approach-hold", "power")["inversion_share"] == 0.0
    assert episode("reference-direction", "approach-hold", "power")["inversion_share"] == 0.0


def test_contact_compare_experiment_3():
    """Experiment 3 (25 N press held), paper's power observer: prioritized applies a higher
    mean damping than norm-limited, as in the paper; but, DISAGREES WITH THE PAPER, the mean
    contact force and the oscillation are the same to 0.1 N (the paper: ~17 N with
    oscillations for norm-limited, ~25 N nearly constant for prioritized): with this observer
    both PCs act only while the handle rises, where both take the force to zero."""
    nl = episode("norm-limited", "contact-compare", "power")
    pr = episode("prioritized", "contact-compare", "power")
    assert pr["damping_mean"] > nl["damping_mean"]
    assert abs(pr["contact_force_mean"] - nl["contact_force_mean"]) < 0.1
    assert abs(pr["oscillation"] - nl["oscillation"]) < 0.1
    assert 22.0 < pr["contact_force_mean"] < 27.0
