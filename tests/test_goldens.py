"""Golden trajectories and suite metrics (``tests/golden_cases.py`` makes them and says how to
regenerate them): a fresh run agrees within tolerances that a version bump may move inside."""

from __future__ import annotations

import json
import math

import golden_cases as gc
import numpy as np
import pytest

#: Expected values come from simulated episodes: .ci/run repeats these on the other libm path.
pytestmark = pytest.mark.libm


def _load(path):
    if not path.exists():
        pytest.fail(f"{path} is missing: run ./dev.sh goldens")
    return json.loads(path.read_text())["cases"]


@pytest.mark.parametrize("case", gc.TRAJECTORY_CASES, ids=[c[0] for c in gc.TRAJECTORY_CASES])
def test_short_trajectories_match_the_goldens(case) -> None:
    name, pc, obs, port, sens, n = case
    golden = _load(gc.TRAJECTORIES)[name]
    fresh = gc.trajectory(pc, obs, port, sens, n)
    for f in gc.TRAJECTORY_FIELDS:
        np.testing.assert_allclose(
            fresh[f], golden[f], rtol=gc.TRAJECTORY_RTOL, atol=gc.TRAJECTORY_ATOL[f], err_msg=f
        )


@pytest.mark.parametrize("case", gc.SUITE_CASES, ids=["/".join(c) for c in gc.SUITE_CASES])
def test_suite_metrics_match_the_goldens(case) -> None:
    from haptic_gym.studies.convergence import TOLERANCES

    golden = _load(gc.SUITE)["/".join(case)]
    fresh = gc.suite_metrics(*case)
    for metric, (rel, floor) in TOLERANCES.items():
        g, x = golden[metric], fresh[metric]
        assert math.isfinite(x), metric
        assert abs(x - g) <= max(rel * abs(g), floor), (metric, x, g)
