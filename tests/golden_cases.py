"""Golden numbers that must survive a version bump: short trajectories and suite metrics.

The goldens are stored in ``tests/goldens/*.json`` with the versions and physics they were made
with; ``tests/test_goldens.py`` compares a fresh run with them within tolerances that a MuJoCo or
numpy release may move inside (trajectories: 1e-6 relative over 10-100 ticks; suite metrics:
the convergence study's tolerances). Regenerate them, after a change that is meant to move the
numbers, with one command::

    ./dev.sh goldens        # = .venv/bin/python tests/golden_cases.py --write

and say in the commit why they moved.

Which of these numbers hold on another machine: all of them, measured. A trajectory of 100
ticks leaves no time for a last-bit difference of glibc's libm paths to grow (the goldens pass
under ``GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA``, the other path, which ``.ci/run`` runs
them on too), and the suite cases are cells measured deterministic across the two paths.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent / "goldens"
TRAJECTORIES = HERE / "trajectories.json"
SUITE = HERE / "suite_metrics.json"

#: (name, controller, observer, port, sensing, ticks): short runs from a handle 3 mm above the
#: active wall, pushed in by the hand.
TRAJECTORY_CASES = (
    ("none-ideal-joint", "none", "displacement", "joint", "ideal", 100),
    ("box-ideal-joint", "prioritized-box", "displacement", "joint", "ideal", 100),
    ("box-realistic-joint", "prioritized-box", "displacement", "joint", "realistic", 100),
    ("sampled-ideal-cart", "prioritized-box-sampled", "displacement", "cartesian", "ideal", 100),
    ("normlim-power-joint", "norm-limited", "power", "joint", "ideal", 100),
)
TRAJECTORY_FIELDS = ("q", "tau_applied", "energy_true")
#: Relative tolerance of the trajectory goldens, and absolute floors per field (rad, N·m, J).
TRAJECTORY_RTOL = 1e-6
TRAJECTORY_ATOL = {"q": 1e-9, "tau_applied": 1e-7, "energy_true": 1e-9}

#: (controller, scenario, device) cells of the suite-metric goldens: controllers whose metrics
#: are smooth functions of the physics (the convergence study: within 5 % of RK4×4), 1 s, seed 0,
#: and deterministic across glibc's libm paths: under GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA
#: every metric agrees to 1e-9 relative. (``prioritized-box`` on approach-hold/weak-j2, a case
#: until issue 20, is not: its chatter makes the pull share 2.87 % there against 3.11 %, and its
#: force error 5.39 N against 5.49 N; it was replaced by ``prioritized-active-set``.)
SUITE_CASES = (
    ("tdpa-sample-time", "approach-hold", "equal"),
    ("tdpa-sample-time", "slide-anisotropic", "weak-j2"),
    ("prioritized-active-set", "approach-hold", "weak-j2"),
    ("prioritized-box-sampled", "contact-compare", "equal"),
    ("none", "tap", "weak-j2"),
)
SUITE_SECONDS = 1.0


def trajectory(controller, observer, port, sensing, ticks) -> dict[str, list]:
    from haptic_gym.loop import HapticLoop
    from haptic_gym.passivity import make_controller
    from haptic_gym.world.wall import Wall

    loop = HapticLoop(
        make_controller(controller, observer=observer),
        wall=Wall(height=-0.17, active=True),
        port=port,
        sensing=sensing,
    )
    loop.reset(position=(0.0, 0.0, -0.167), target=(0.0, 0.0, -0.23))
    loop.enable_trace(ticks)
    loop.run(ticks)
    tr = loop.trace
    return {f: np.asarray(tr[f]).tolist() for f in TRAJECTORY_FIELDS}


def suite_metrics(controller, scenario, device) -> dict[str, float]:
    from haptic_gym.scenarios import run_episode
    from haptic_gym.studies.convergence import TOLERANCES

    m = run_episode(controller, scenario, seed=0, device=device, duration=SUITE_SECONDS)
    return {k: float(m[k]) for k in TOLERANCES}


def _header() -> dict:
    from haptic_gym.provenance import environment

    env = environment()
    return {"packages": env["packages"], "physics": {"integrator": "RK4", "substeps": 1}}


def write() -> None:
    HERE.mkdir(exist_ok=True)
    traj = {
        name: trajectory(pc, obs, port, sens, n)
        for name, pc, obs, port, sens, n in TRAJECTORY_CASES
    }
    TRAJECTORIES.write_text(json.dumps({"made_with": _header(), "cases": traj}) + "\n")
    suite = {"/".join(c): suite_metrics(*c) for c in SUITE_CASES}
    SUITE.write_text(json.dumps({"made_with": _header(), "cases": suite}, indent=1) + "\n")
    print(f"wrote {TRAJECTORIES} and {SUITE}")


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        sys.exit("usage: python tests/golden_cases.py --write")
    write()
