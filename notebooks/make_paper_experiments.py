"""Writes paper_experiments.ipynb without outputs: python notebooks/make_paper_experiments.py"""

from pathlib import Path

import nbformat as nbf

cells = [
    (
        "md",
        """# The paper's experiments on the simulated Delta

Experiments 1-3 run as the paper ran them (`paper-exp1`..`paper-exp3` in
`haptic_gym.scenarios`): approach, enter the wall with a person's force-seeking push, the
experiment's motion in the contact, exit; the wall is **active** (damping sign flipped). The
claims use the paper's *power* observer; the *displacement* observer is the "beyond the paper"
column. Each figure has the paper's rows, one column per PC: joint velocities, `f̂` against
`f_cmd`, the dissipation along and orthogonal to `f̂`, the torque norm, each joint's torque
against its own maximum, and the damping. Set `QUICK` (the test suite does) for short runs.
Conclusions are in docs/results.md ("Paper claims"); `haptic-gym tables paper-claims --print`
prints the numbers.""",
    ),
    (
        "code",
        """import os
import matplotlib.pyplot as plt
from haptic_gym.experiments import (EXPERIMENTS, alpha_per_tick, contact_measures,
                                    figure_columns, joint_speed_means, paper_run)
from haptic_gym.scenarios import run_scenario
from haptic_gym.metrics import summarize
from haptic_gym.plots import plot_alpha_compare, plot_compare, plot_episode, plot_paper_figure

QUICK = bool(os.environ.get("HAPTIC_GYM_NB_QUICK"))
DURATION = 1.5 if QUICK else None   # s; None = the scenario's default (3.8 s, exit included)
OUT = os.environ.get("HAPTIC_GYM_NB_OUT", "notebook_figures")
KW = {} if DURATION is None else {"duration": DURATION}

def paper(pcs, exp, observer="power"):
    return {pc: paper_run(pc, EXPERIMENTS[exp], observer, 0, **KW) for pc in pcs}

def run(controller, scenario, observer="displacement", port="joint"):
    trace, info = run_scenario(controller, scenario, seed=0, duration=DURATION,
                               observer=observer, port=port)
    return trace, summarize(trace)

def table(traces, exp):
    keys = ("force_mean", "force_std", "contact_losses", "inversion_share", "violation_share",
            "joint_use_peak", "ortho_share")
    for pc, tr in traces.items():
        m = contact_measures(tr, EXPERIMENTS[exp])
        print(f"{pc:24s}", "  ".join(f"{k} {m[k]:.3g}" for k in keys))

def figure(traces, exp, name):
    cols = {pc: figure_columns(tr) for pc, tr in traces.items()}
    return plot_paper_figure(cols, f"{OUT}/{name}.png", f"Experiment {exp} ({EXPERIMENTS[exp]})")

def show(path, size=(12, 14)):
    img = plt.imread(path)
    plt.figure(figsize=size); plt.imshow(img); plt.axis("off"); plt.show()""",
    ),
    (
        "md",
        """## Experiment 1: anisotropic velocities (paper Fig. 5; Fig. 3 for norm-limited)

Approach, push ~10 N, slide along x (drives joint 1 twice as hard as the others), exit.
**Look at** row 1 (q̇_1 the largest in the slide), row 4 (both PCs keep the torque norm under
`‖τ_max‖`) and rows 5-7: norm-limited crosses joint 1's dashed limit, prioritized does not.""",
    ),
    (
        "code",
        """tr1 = paper(("norm-limited", "prioritized"), 1)
table(tr1, 1)
for pc, tr in tr1.items():
    print(pc, "mean |qdot| in contact (rad/s):", joint_speed_means(tr, EXPERIMENTS[1]).round(2))
show(figure(tr1, 1, "paper_exp1"))""",
    ),
    (
        "md",
        """## Experiment 2: joint 2 at a third of its torque (paper Fig. 6)

Approach, push ~6 N (the weak joint can render 11.8 N at the wall), slide towards leg 2 so that
joint 2 is both the fastest and the weakest, exit. **Look at** row 6 (joint 2 against its
lowered limit).""",
    ),
    (
        "code",
        """tr2 = paper(("norm-limited", "prioritized"), 2)
table(tr2, 2)
show(figure(tr2, 2, "paper_exp2"))""",
    ),
    (
        "md",
        """## Experiment 3: norm-limited against prioritized (paper Figs. 7 and 8)

Approach, a force-seeking push of ~25 N held for 2 s, exit. The paper reports ~17 N oscillating
with sign inversions for norm-limited, ~25 N nearly constant for prioritized, orthogonal
components high at entry and exit, and a damping always higher for prioritized.
`prioritized-active-set` (ours) is the third column. **Look at** row 2 (`f_cmd` below zero:
a pull), row 3 (orthogonal components) and the damping figure below.""",
    ),
    (
        "code",
        """tr3 = paper(("norm-limited", "prioritized", "prioritized-active-set"), 3)
table(tr3, 3)
cmp = alpha_per_tick(tr3["norm-limited"], tr3["prioritized"])
print("prioritized's damping above norm-limited's on %.1f%% of the %d ticks where either damps"
      % (100 * cmp["other_higher"], cmp["ticks"]))
show(figure(tr3, 3, "paper_exp3"))
a = plot_alpha_compare({pc: (tr["t"], figure_columns(tr)["alpha"]) for pc, tr in tr3.items()},
                       f"{OUT}/paper_exp3_alpha.png", "Experiment 3: damping (Fig. 8)")
show(a, (10, 4))""",
    ),
    (
        "md",
        """## Beyond the paper: Experiment 3 with the displacement observer

The sampled-data exact observer charges what the power form misses. **Look at** how the
columns change: the published `prioritized` now leaves the box (rows 5-7).""",
    ),
    (
        "code",
        """tr3d = paper(("norm-limited", "prioritized", "prioritized-active-set"), 3, "displacement")
table(tr3d, 3)
show(figure(tr3d, 3, "paper_exp3_displacement"))""",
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
