"""The paper's claims, on the active wall with fixed seeds, as this simulation shows them.

Where the simulation disagrees with the paper the test asserts what we observe and says
``DISAGREES WITH THE PAPER`` in its docstring; docs/results.md explains each (section "Paper
claims"). Nothing was tuned to make a claim hold.

Which numbers are machine-independent: the claims are qualitative (a share above or at zero, a
ratio above one, one PC against another, an ordering of joints) on seed 0, and the paper's PCs
chatter, so their single trajectories differ between glibc's libm paths (prioritized's largest
stage-1 damping in Exp. 3: 2.3e5 against 2.2e4). Every assertion here holds on both paths
(``.ci/run`` runs this file under ``GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA`` too); a
threshold that held on one path only (an absolute bound on α_o) was made relative.
"""

from functools import cache

import numpy as np
import pytest

from haptic_gym.metrics import summarize
from haptic_gym.scenarios import run_scenario

#: Expected values come from simulated episodes: .ci/run repeats these on the other libm path.
pytestmark = pytest.mark.libm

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
    """The old static scenarios (no exit, position-tracking hand): with the paper's power-form
    observer the violation appears in the slide but not in the weak-joint hold, a press with no
    motion, where the PC only acts while the handle rises and the 6 N hold asks too little
    dissipation to reach the limit. The paper's Exp. 2 has the operator move: run as the paper
    ran it (paper-exp2, below) the claim holds."""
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
    """The old Experiment 3 scenario (a 25 N press held by a position-tracking hand; the
    protocol as the paper ran it is paper-exp3, below), paper's power observer: prioritized
    applies a higher mean damping than norm-limited, as in the paper; but, DISAGREES WITH THE
    PAPER, the mean contact force and the oscillation are the same to 0.1 N (the paper: ~17 N with
    oscillations for norm-limited, ~25 N nearly constant for prioritized): with this observer
    both PCs act only while the handle rises, where both take the force to zero."""
    nl = episode("norm-limited", "contact-compare", "power")
    pr = episode("prioritized", "contact-compare", "power")
    assert pr["damping_mean"] > nl["damping_mean"]
    assert abs(pr["contact_force_mean"] - nl["contact_force_mean"]) < 0.1
    assert abs(pr["oscillation"] - nl["oscillation"]) < 0.1
    assert 22.0 < pr["contact_force_mean"] < 27.0


# --- The paper's protocols (issue 11): approach, enter, the experiment's motion, exit ---------
# Claims run with the paper's power observer; each number here was also checked at RK4×4
# (substeps=4): see docs/results.md's paper-claims section.


@cache
def paper(controller, exp, observer="power"):
    from haptic_gym.experiments import EXPERIMENTS, paper_run

    return paper_run(controller, EXPERIMENTS[exp], observer, SEED)


@cache
def measures(controller, exp, observer="power"):
    from haptic_gym.experiments import EXPERIMENTS, contact_measures

    return contact_measures(paper(controller, exp, observer), EXPERIMENTS[exp])


@pytest.mark.parametrize(("exp", "joint"), [(1, 0), (2, 1)])
@pytest.mark.parametrize("controller", ["norm-limited", "prioritized"])
def test_paper_motion_drives_the_experiments_joint_hardest(exp, joint, controller):
    """Exp. 1 (Fig. 5 row 1): the slide makes q̇_1 the largest; Exp. 2: the slide towards leg 2
    makes joint 2, the one at a third of its torque, the fastest too (mean |q̇_j| in contact)."""
    from haptic_gym.experiments import EXPERIMENTS, joint_speed_means

    speeds = joint_speed_means(paper(controller, exp), EXPERIMENTS[exp])
    others = np.delete(speeds, joint)
    assert speeds[joint] > 1.3 * others.max()


@pytest.mark.parametrize("exp", [1, 2])
def test_paper_protocol_norm_limited_breaks_a_joint_limit_within_its_norm_bound(exp):
    """Exp. 1 and 2 as the paper ran them, the paper's observer: norm-limited commands a joint
    past its own limit (on ~1 % / ~2 % of the ticks, up to 1.3× / 1.6× the limit) while
    ‖τ_cmd - τ_ref‖ <= ‖τ_max‖ holds, and the contact is lost again and again (~20 times)."""
    tr = paper("norm-limited", exp)
    m = measures("norm-limited", exp)
    assert m["violation_share"] > 0.005
    assert m["joint_use_peak"] > 1.2
    d = tr["tau_cmd"] - tr["tau_ref"]
    ratio = np.linalg.norm(d, axis=1) / np.linalg.norm(tr["tau_max"], axis=1)
    assert ratio.max() <= 1.0 + 1e-9
    assert m["contact_losses"] >= 5


def test_paper_exp2_the_violated_joint_is_joint_2():
    """Exp. 2: the joint norm-limited takes past its limit is the weak joint 2."""
    tr = paper("norm-limited", 2)
    excess = np.abs(tr["tau_cmd"]) / tr["tau_max"] - 1.0
    assert int(np.argmax(excess.max(axis=0))) == 1


@pytest.mark.parametrize("exp", [1, 2, 3])
def test_paper_protocol_prioritized_respects_every_joint_and_keeps_the_contact(exp):
    """Exp. 1-3, the paper's observer: prioritized never commands a joint past its limit and
    never loses the contact before the exit (Exp. 2: the issue's trial, reproduced)."""
    m = measures("prioritized", exp)
    assert m["violation_share"] == 0.0
    assert m["joint_use_peak"] <= 1.0 + 1e-9
    assert m["contact_losses"] == 0


@pytest.mark.parametrize("exp", [1, 2])
def test_paper_protocol_beyond_the_paper_displacement_observer(exp):
    """Beyond the paper: with the displacement observer the published prioritized leaves the
    box in Exp. 1 and 2 (the carried demand meets f̂·v < 0, where its first stage amplifies
    f̂); prioritized-box and prioritized-active-set do not."""
    assert measures("prioritized", exp, "displacement")["violation_share"] > 0.01
    for name in ("prioritized-box", "prioritized-active-set"):
        assert measures(name, exp, "displacement")["violation_share"] == 0.0


def test_paper_exp3_sign_inversions_norm_limited_only():
    """Exp. 3 (holds): norm-limited's commanded normal force pulls into the wall on a share of
    the contact ticks (~5 %; RK4×4 ~3 %), prioritized's never."""
    assert measures("norm-limited", 3)["inversion_share"] > 0.01
    assert measures("prioritized", 3)["inversion_share"] == 0.0


def test_paper_exp3_mean_force_and_oscillation_disagree():
    """Exp. 3, DISAGREES WITH THE PAPER (~17 N oscillating for norm-limited, ~25 N nearly
    constant for prioritized): with the force-seeking push both hold 25.3 N on average with
    the same ~11 N oscillation (a ~26 Hz limit cycle of the active wall, 35 N peak to peak) and
    no contact loss. Reason: in a held contact the device's mean force balances the mean push
    the person feels (checked here against the grasp spring's force): over time the device's
    force equals the push, over the contact ticks it is higher when contact is lost, never
    lower; and with the paper's observer both PCs act on the same ~11 % of the ticks (while the
    handle rises) and take the force to zero there alike. A 17 N mean needs a person who pushes
    less, which the paper does not describe."""
    from haptic_gym.experiments import CONTACT, phases

    nl, pr = measures("norm-limited", 3), measures("prioritized", 3)
    assert abs(nl["force_mean"] - pr["force_mean"]) < 0.5
    assert abs(nl["force_std"] - pr["force_std"]) < 0.5
    assert pr["force_std"] > 5.0  # not "nearly constant"
    assert nl["contact_losses"] == pr["contact_losses"] == 0
    tr = paper("prioritized", 3)
    hold = phases(tr, "paper-exp3") == CONTACT
    push = 300.0 * (tr["x"][hold, 2] - tr["target"][hold, 2])  # the grasp spring (N)
    assert abs(push.mean() - pr["force_mean"]) < 1.0
    assert 22.0 < pr["force_mean"] < 28.0


def test_paper_exp3_damping_higher_on_average_not_on_every_tick():
    """Exp. 3 (Fig. 8): prioritized's mean damping is higher than norm-limited's, as in the
    paper, but, DISAGREES WITH THE PAPER ("always higher"), not tick by tick: it is higher on
    about half to two thirds of the ticks where either PC damps (66 % at RK4×1, 48 % at RK4×4)
    and its median is lower; the mean is carried by spikes of α_MAX = ‖f̂‖/√(vᵀFv) at entry
    and exit, where v is small along f̂."""
    from haptic_gym.experiments import alpha_per_tick

    nl, pr = measures("norm-limited", 3), measures("prioritized", 3)
    assert pr["damping_mean"] > nl["damping_mean"]
    cmp = alpha_per_tick(paper("norm-limited", 3), paper("prioritized", 3))
    assert cmp["ticks"] > 1000
    assert 0.3 < cmp["other_higher"] < 0.9


def test_paper_exp3_orthogonal_stage_and_joint_load_disagree():
    """Exp. 3 (Fig. 7 rows 2-5), DISAGREES WITH THE PAPER: prioritized's orthogonal
    (low-priority) dissipation never acts with the paper's observer, at entry and exit
    included (the paper: high there), since the power observer's per-tick demand never
    exceeds the first stage's α_MAX; norm-limited's dissipation does have an orthogonal part
    (~7 % of it, mostly at entry and exit), as the paper says it "balances the dissipation".
    Neither PC takes a joint past its limit: both reach it, because the limit cycle's 35 N force
    peaks are at the device's capacity (the reference itself is scaled into the box), so
    "norm-limited excessively stresses each joint" does not show."""
    nl, pr = measures("norm-limited", 3), measures("prioritized", 3)
    # the second stage never acts: its damping is rounding residue, below 1e-8 of the first
    # stage's largest. Measured on the two libm paths, a chaotic trajectory each: α_o at most
    # 3.3e-7 against α up to 2.3e5 (FMA), 1.4e-5 against 2.2e4 (the non-FMA path), so an
    # absolute bound on α_o (it was 1e-6) held on one machine only.
    tr = paper("prioritized", 3)
    assert tr["alpha_o"].max() < 1e-8 * tr["alpha"].max()
    assert pr["ortho_share"] < 1e-9 and pr["ortho_enter_exit"] < 1e-9  # rounding only
    assert nl["ortho_share"] > 0.01
    assert nl["ortho_enter_exit"] > nl["ortho_hold"]
    for m in (nl, pr):
        assert m["violation_share"] == 0.0
        assert m["joint_use_peak"] > 0.99


def test_paper_exp3_beyond_the_paper_active_set_holds_a_steady_push():
    """Beyond the paper: the picture the paper draws for prioritized in Exp. 3 (a nearly
    constant ~25 N) appears here with the exact displacement observer and
    prioritized-active-set: 25.3 ± 0.06 N (RK4×4 the same), no pull, every joint within its
    limit, while norm-limited and the published prioritized, with the same observer, oscillate
    by ±10-12 N and leave the box."""
    m = measures("prioritized-active-set", 3, "displacement")
    assert m["force_std"] < 0.5
    assert 22.0 < m["force_mean"] < 28.0
    assert m["inversion_share"] == 0.0 and m["violation_share"] == 0.0
    for name in ("norm-limited", "prioritized"):
        other = measures(name, 3, "displacement")
        assert other["force_std"] > 5.0
        assert other["violation_share"] > 0.05


@pytest.mark.parametrize("exp", [1, 2, 3])
def test_paper_protocol_passivity_at_every_sampling_instant(exp):
    """Exp. 1-3 (Sec. III, last paragraph: "ensuring passivity at every sampling instant"):
    with the paper's observer prioritized pays the observed demand on every tick (no residual
    left after the PC), norm-limited leaves one on 1-2.5 % of the ticks: holds, in the
    observer's accounting. Beyond the paper: the true port energy (from the applied torques and
    the true joint motion) still falls to -11 to -76 mJ under prioritized, because the power
    form misses the energy the sampled wall generates (FACTS.md); with the displacement observer
    it stays 16-80× closer to zero (-0.6 to -4.6 mJ). RK4×4 gives the same."""
    from haptic_gym.metrics import passivity

    pr, nl = passivity(paper("prioritized", exp)), passivity(paper("norm-limited", exp))
    assert pr["residual_share"] == 0.0
    assert nl["residual_share"] > 0.005
    assert pr["energy_true_min"] < -0.005
    exact = passivity(paper("prioritized", exp, "displacement"))
    assert exact["energy_true_min"] > pr["energy_true_min"] / 10.0
