"""Issue 13's chatter claim on one suite cell: prioritized-active-set's command does not jump.

The suite's ``slide-anisotropic`` cell on equal motors, seed 0, 2 s, on the suite's physics
(RK4, one substep per tick), both sensing presets. Chatter is the share of contact ticks whose
commanded torque jumps by more than half a joint's limit from one tick to the next
(:func:`haptic_gym.metrics.chatter`). ``prioritized-box-sampled``, the other box-exact PC
with a damper cap, chatters there (0.4 % of the contact ticks with ideal sensing, about 22 %
with realistic sensing): its reservoir runs dry on each outward stroke and it takes the whole
force away in one tick, and its constant cap sits at Colgate's ``2m/Ts``. With the
no-reversal bound and the 2 ms drain ``prioritized-active-set`` has no such tick, and keeps
every joint in its box and the force off the wall's pulling side. Measured 2026-12-16:
0 chatter ticks in both presets; true energy minimum -0.03 mJ (ideal) and -5.1 mJ
(realistic), against -0.86 mJ and -6.4 mJ for ``prioritized-box-sampled``.
"""

from __future__ import annotations

import pytest

from haptic_gym.scenarios import run_episode

#: Expected values come from simulated episodes: .ci/run repeats these on the other libm path.
pytestmark = pytest.mark.libm

PHYSICS = {"integrator": "RK4", "substeps": 1}


def episode(controller: str, sensing: str) -> dict[str, float]:
    extra = {} if sensing == "ideal" else {"sensing": sensing}
    return run_episode(controller, "slide-anisotropic", 0, "equal", 2.0, **PHYSICS, **extra)


@pytest.mark.parametrize("sensing", ["ideal", "realistic"])
def test_active_set_does_not_chatter_where_box_sampled_does(sensing):
    ours = episode("prioritized-active-set", sensing)
    other = episode("prioritized-box-sampled", sensing)
    assert ours["diverged"] == 0.0 and other["diverged"] == 0.0
    assert other["chatter_share"] > 0.002  # the cell does provoke chatter
    assert ours["chatter_share"] == 0.0
    assert ours["violation_share"] == 0.0  # exact box
    assert ours["inversion_share"] == 0.0  # no pull in the wall's frame
    assert ours["energy_true_min"] > other["energy_true_min"]  # and no larger energy deficit
