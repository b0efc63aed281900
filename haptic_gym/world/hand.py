"""The operator's hand: a passive mass-spring-damper between a hand target and the handle.

The operator grasps the handle; the grasped hand and forearm add a mass ``m`` that moves with
the handle, and the arm's posture control pulls the handle towards a target point through a
stiffness ``K`` and a damping ``b``:

``F_hand = K (x_target - x) + b (v_target - ẋ)`` (N, on the handle).

The operator's action moves the target (the env's action is its velocity). This is the standard
second-order hand model of haptics stability analyses.

Default values (human arm-hand in a pen/handle grasp, moderate grip):

======  ===========  =================================================================
value   default      literature
======  ===========  =================================================================
``m``   0.5 kg       0.55 kg fitted for a hand holding a HapticMaster handle (Sci. Rep.
                     5:18004, 2015, example trial); 0.1-2 kg across grasps/postures
                     (Tsuji et al., Biol. Cybern. 1995; Fu & Çavuşoğlu, 2012)
``b``   6.5 N·s/m    6.45 N·s/m in the same trial; 2-20 N·s/m (Tsuji 1995, Hasser &
                     Cutkosky 2002, knob pinch grasp, rising with grip force)
``K``   300 N/m      135 N/m relaxed (same trial) to 300-800 N/m in maintained posture
                     (Mussa-Ivaldi, Hogan & Bizzi, J. Neurosci. 1985; Tsuji 1995)
======  ===========  =================================================================

In the MuJoCo model the mass is the body ``hand`` (gravity-compensated: the operator carries
their own arm) and ``K``, ``b`` are the stiffness and damping of the platform's three slide
joints, whose spring reference is the target: MuJoCo integrates the hand every substep at no
Python cost. The ``b·v_target`` term is a generalized force set once per operator step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["HandImpedance"]


@dataclass(frozen=True)
class HandImpedance:
    """Mass (kg), stiffness (N/m) and damping (N·s/m) of the operator's grasp.

    ``HandImpedance(0, 0, 0)`` is "no hand" (a free handle, e.g. for drop tests).
    """

    mass: float = 0.5
    stiffness: float = 300.0
    damping: float = 6.5

    def __post_init__(self) -> None:
        for name in ("mass", "stiffness", "damping"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"hand {name} must be finite and >= 0, got {v!r}")

    @classmethod
    def none(cls) -> HandImpedance:
        """No operator: zero mass, stiffness and damping."""
        return cls(0.0, 0.0, 0.0)

    def force(
        self,
        target: tuple[float, float, float],
        target_velocity: tuple[float, float, float],
        x: tuple[float, float, float],
        xdot: tuple[float, float, float],
    ) -> tuple[float, float, float]:
        """Force of the hand on the handle (N) from target/handle positions (m) and velocities."""
        k, b = self.stiffness, self.damping
        return tuple(  # type: ignore[return-value]
            k * (t - p) + b * (vt - v)
            for t, vt, p, v in zip(target, target_velocity, x, xdot, strict=True)
        )
