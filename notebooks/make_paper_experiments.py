"""Writes paper_experiments.ipynb without outputs: python notebooks/make_paper_experiments.py"""

from pathlib import Path

import nbformat as nbf

cells = [
    (
        "md",
        """# The paper's experiments on the simulated Delta

Each section runs one scenario of `haptic_gym.scenarios` on the **active** wall (damping sign
flipped) and draws the figure the paper draws. Set `QUICK = True` (the test suite does) for
short runs. The default observer is the sampled-data exact *displacement* form; the paper's
*power* form is used where the paper's claim is about it. Conclusions are in the README
("Paper claims").""",
    ),
    (
        "code",
        """import os
import numpy as np
import matplotlib.pyplot as plt
from haptic_gym.scenarios import run_scenario
from haptic_gym.metrics import summarize
from haptic_gym.plots import plot_episode, plot_compare

QUICK = bool(os.environ.get("HAPTIC_GYM_NB_QUICK"))
DURATION = 1.0 if QUICK else None   # s; None = the scenario's default
OUT = "notebook_figures"

def run(controller, scenario, observer="displacement", port="joint"):
    trace, info = run_scenario(controller, scenario, seed=0, duration=DURATION,
                               observer=observer, port=port)
    return trace, summarize(trace)

def show(path):
    img = plt.imread(path)
    plt.figure(figsize=(9, 12)); plt.imshow(img); plt.axis("off"); plt.show()""",
    ),
    (
        "md",
        """## Section II, failure 1: the norm-limited PC breaks a joint's limit (Experiment 1)

The operator presses and slides along x, which drives joint 1 twice as hard as the others.
**Look at** row 2 (the PC's torque norm stays under `‖τ_max‖`) against row 3 (joint torques
cross their own dashed limits).""",
    ),
    (
        "code",
        """tr, m = run("norm-limited", "slide-anisotropic")
print({k: round(m[k], 4) for k in ("violation_share", "violation_peak", "violation_impulse")})
show(plot_episode(tr, f"{OUT}/exp1_norm_limited.png", "norm-limited, slide-anisotropic"))""",
    ),
    (
        "md",
        """## Experiment 1 with the prioritized PCs

**Look at** row 3: every joint torque stays inside its own limit.""",
    ),
    (
        "code",
        """for name in ("prioritized", "prioritized-box"):
    tr, m = run(name, "slide-anisotropic", observer="power" if name == "prioritized" else "displacement")
    print(name, {k: round(m[k], 4) for k in ("violation_share", "contact_force_mean", "oscillation")})
show(plot_episode(tr, f"{OUT}/exp1_prioritized_box.png", "prioritized-box, slide-anisotropic"))""",
    ),
    (
        "md",
        """## Experiment 2: joint 2 limited to a third

**Look at** the share of ticks with a violation for each PC.""",
    ),
    (
        "code",
        """rows = []
for name in ("norm-limited", "prioritized", "prioritized-box"):
    for obs in ("power", "displacement"):
        _, m = run(name, "weak-joint", observer=obs)
        rows.append((name, obs, m["violation_share"], m["violation_peak"]))
for r in rows:
    print("%-16s %-13s violation share %.3f  peak excess %.2f" % r)""",
    ),
    (
        "md",
        """## Section II, failure 2: the unlimited reference-direction PC pulls into the wall

Cartesian port, so that "along the reference" is the wall normal. **Look at** row 4: the
commanded normal force dips below zero (an attraction to the wall).""",
    ),
    (
        "code",
        """tr, m = run("reference-direction", "approach-hold", port="cartesian")
print("share of contact ticks pulling:", round(m["inversion_share"], 4))
show(plot_episode(tr, f"{OUT}/fail2_reference_direction.png", "reference-direction, approach-hold"))""",
    ),
    (
        "md",
        """## Experiment 3: contact, norm-limited against prioritized

The paper reports ~17 N with oscillations and sign inversions for norm-limited and ~25 N,
nearly constant, for prioritized. **Look at** the applied normal force and the joint-limit use.""",
    ),
    (
        "code",
        """traces = {}
for name in ("norm-limited", "prioritized"):
    tr, m = run(name, "contact-compare", observer="power")
    traces[name] = tr
    print(name, {k: round(m[k], 3) for k in ("contact_force_mean", "oscillation", "damping_mean", "inversion_share")})
show(plot_compare(traces, f"{OUT}/exp3_compare.png", "contact-compare (power observer)"))""",
    ),
    (
        "md",
        """## Beyond the paper: the published bound with the exact observer

With the displacement observer unpaid demand carries over; when the operator then moves
against the force (`f_ref·v < 0`) the published high-priority stage amplifies `f_ref`, up to
`2 f_ref`. **Look at** how many violating ticks are of that kind, and that prioritized-box
has none.""",
    ),
    (
        "code",
        """traces = {}
for name in ("prioritized", "prioritized-box"):
    tr, m = run(name, "approach-hold")
    traces[name] = tr
    print(name, {k: round(m[k], 4) for k in ("violation_share", "amplifying_violation_fraction")})
show(plot_compare(traces, f"{OUT}/beyond_amplifying.png", "approach-hold, displacement observer"))""",
    ),
]

nb = nbf.v4.new_notebook()
nb["cells"] = [
    nbf.v4.new_markdown_cell(s) if k == "md" else nbf.v4.new_code_cell(s) for k, s in cells
]
nb["metadata"]["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
Path(__file__).with_name("paper_experiments.ipynb").write_text(nbf.writes(nb))
