"""The convergence gate: the default physics agrees with a run refined 4×, the first wave's
does not; and the study's verdicts (tolerance, seeds' noise) on a hand-made study."""

from __future__ import annotations

import math

import pytest

from haptic_gym.loop import DEFAULT_INTEGRATOR, DEFAULT_SUBSTEPS
from haptic_gym.studies.convergence import (
    LEGACY,
    REFERENCE,
    TOLERANCES,
    PhysicsSetting,
    compare,
    convergence_markdown,
    run_study,
    summary,
    verdict,
    within_noise,
)

DEFAULT = PhysicsSetting("default", DEFAULT_INTEGRATOR, DEFAULT_SUBSTEPS)


def test_tolerance_and_noise_verdicts() -> None:
    assert compare(-0.100, -0.104, "energy_true_min")  # 4 % of the reference
    assert not compare(-0.100, -0.110, "energy_true_min")  # 9 %
    assert compare(-1e-5, -4e-5, "energy_true_min")  # both under the 0.05 mJ floor
    assert not compare(-1e-4, -4e-4, "energy_true_min")  # 0.3 mJ apart: above the floor
    assert not compare(math.nan, 1.0, "force_rms_error")
    assert within_noise(10.0, 12.0, 0.8, 0.6)  # 2 <= 2·1.0
    assert not within_noise(10.0, 12.5, 0.8, 0.6)
    assert not within_noise(10.0, 10.0, math.nan, 0.1)  # one seed: no noise estimate
    row = {
        "scenario": "s",
        "device": "d",
        "controller": "c",
        "values": {"A": {"force_rms_error": 10.0}, "R": {"force_rms_error": 12.0}},
        "stderr": {"A": {"force_rms_error": 0.8}, "R": {"force_rms_error": 0.6}},
    }
    assert verdict(row, "A", "R", "force_rms_error") == "noise"
    row["stderr"]["A"]["force_rms_error"] = 0.1
    assert verdict(row, "A", "R", "force_rms_error") == "fail"
    row["values"]["A"]["force_rms_error"] = 11.7
    assert verdict(row, "A", "R", "force_rms_error") == "ok"


@pytest.mark.slow
@pytest.mark.libm
def test_default_physics_passes_the_gate_and_euler_does_not() -> None:
    """A CI-sized cut of the study (``haptic-gym bench convergence`` runs the whole suite):
    one suite cell, two seeds, 1 s, the controllers whose numbers the first wave's physics got
    most wrong. RK4×1 agrees with RK4×4 on every metric by the study's rule (within tolerance,
    or within the seeds' noise); Euler×2 fails both cells.

    Which of the two verdicts RK4×1 gets is not machine-independent: ``tdpa`` chatters at the
    torque limits, and on the other libm path (``GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA``)
    its violation share and impulse move from within tolerance (FMA path) to within the seeds'
    noise only (0.229 against 0.218, 364 against 410 mN·m·s). The verdict "agrees" holds on
    both; ``none`` on the same cell has no chaos to amplify and agrees strictly on both."""
    cells = [
        {"scenario": "approach-hold", "device": "weak-j2", "duration_s": 1.0, "seeds": [0, 1]},
    ]
    study = run_study(cells, ["tdpa", "prioritized-box", "none"], settings=(DEFAULT, LEGACY))
    s = summary(study)
    assert study["reference"] == REFERENCE.label == "RK4×4"
    assert s[DEFAULT.label]["all"] == s[DEFAULT.label]["cells"] == 3, convergence_markdown(study)
    strict = {
        row["controller"]
        for row in study["rows"]
        if all(verdict(row, DEFAULT.label, REFERENCE.label, m) == "ok" for m in TOLERANCES)
    }
    assert "none" in strict, convergence_markdown(study)
    legacy = {
        row["controller"]
        for row in study["rows"]
        if any(verdict(row, LEGACY.label, REFERENCE.label, m) == "fail" for m in TOLERANCES)
    }
    assert legacy >= {"tdpa", "prioritized-box"}, convergence_markdown(study)
    assert all(not r["errors"] for r in study["rows"])
