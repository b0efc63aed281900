"""A physics-free stand-in for a map point, to test the sweep machinery (its numbers mean
nothing about haptics).

:func:`fake_point` has :func:`~haptic_gym.studies.zwidth.episode.zwidth_episode`'s signature and
calls a point stable when ``B >= FAKE_MARGIN[controller] + K·T/2`` (the Colgate-Schenkel form
with a margin per PC: 0 N·s/m for ``none``, -100 N·s/m for any other PC), so a test knows each
map's area. :func:`slow_fake_point` sleeps ``$HAPTIC_GYM_FAKE_SLEEP`` s (default 0.1) first.
"""

from __future__ import annotations

import os
import time

from haptic_gym.studies.zwidth.grid import Point

#: Damping margin of the fake boundary per PC (N·s/m); any PC not named here gets -100.
FAKE_MARGIN = {"none": 0.0}
#: Margin of the other PCs (N·s/m).
FAKE_OTHER_MARGIN = -100.0


def fake_boundary(controller: str, stiffness: float, rate: float) -> float:
    """The fake map's boundary damping (N·s/m) at ``stiffness`` (N/m) and ``rate`` (Hz)."""
    return FAKE_MARGIN.get(controller, FAKE_OTHER_MARGIN) + stiffness / (2.0 * rate)


def fake_point(
    controller: str = "none",
    scenario: str = "",
    seed: int = 0,
    device: str | None = None,
    duration: float | None = None,
) -> dict[str, float]:
    """A point's record from the fake boundary: ``stable``, ``energy_deficit`` (J),
    ``oscillation_amplitude`` (m), ``operators_run``."""
    from haptic_gym.passivity import controller_class

    controller_class(controller)  # unknown names raise, as in the real episode
    p = Point.parse(scenario)
    ok = p.damping >= fake_boundary(controller, p.stiffness, p.rate)
    return {
        "stable": float(ok),
        "energy_deficit": 0.0 if ok else 1.0,
        "oscillation_amplitude": 0.0,
        "operators_run": 3.0 if ok else 1.0,
    }


def slow_fake_point(
    controller: str = "none",
    scenario: str = "",
    seed: int = 0,
    device: str | None = None,
    duration: float | None = None,
) -> dict[str, float]:
    """:func:`fake_point` after sleeping ``$HAPTIC_GYM_FAKE_SLEEP`` s (default 0.1)."""
    time.sleep(float(os.environ.get("HAPTIC_GYM_FAKE_SLEEP", "0.1")))
    return fake_point(controller, scenario, seed, device, duration)
