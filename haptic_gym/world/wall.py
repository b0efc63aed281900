"""The virtual wall of the paper's experiments.

A plane parallel to the device base at height ``height`` (m); below it the wall renders a
force along ``+z`` (out of the wall, on the operator):

``f_z = K·pen - sign·b·ż`` with ``pen = height - z > 0``, ``sign = +1`` (passive) or ``-1``
(active: the damping sign flipped, as in Hannaford & Ryu 2002 and the paper's experiments).
With ``unilateral=True`` (default) the wall only pushes: ``f_z = max(0, ·)``, as a real surface
cannot pull the tool back in. The paper's values are ``K = 20000 N/m`` and ``b = 130 N·s/m``.

The wall is drawn in the MuJoCo scene but is not a MuJoCo collision: the force comes from the
haptic loop, which inlines :meth:`Wall.force_z` in its tick (this class holds the parameters and
a reference implementation for tests and offline use).
"""

from __future__ import annotations

import math

__all__ = ["PAPER_DAMPING", "PAPER_STIFFNESS", "Wall"]

#: Wall stiffness of the paper's experiments (N/m).
PAPER_STIFFNESS = 20000.0
#: Wall damping of the paper's experiments (N·s/m).
PAPER_DAMPING = 130.0


class Wall:
    """A horizontal stiff wall (spring-damper), passive or active.

    Args:
        height: Height of the wall surface (m, base frame; the device hangs at ``z < 0``).
        stiffness: ``K`` (N/m), >= 0.
        damping: ``b`` (N·s/m), >= 0; its sign is flipped when ``active``.
        active: Flip the damping sign (the wall then generates energy on every contact).
        unilateral: Clamp the force at 0 so that the wall never pulls.
    """

    def __init__(
        self,
        height: float = -0.17,
        stiffness: float = PAPER_STIFFNESS,
        damping: float = PAPER_DAMPING,
        active: bool = False,
        unilateral: bool = True,
    ) -> None:
        for name, val in (("stiffness", stiffness), ("damping", damping)):
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val >= 0.0):
                raise ValueError(f"wall {name} must be finite and >= 0, got {val!r}")
        if not (isinstance(height, (int, float)) and math.isfinite(height)):
            raise ValueError(f"wall height must be a finite number of metres, got {height!r}")
        self.height = float(height)
        self.stiffness = float(stiffness)
        self.damping = float(damping)
        self.active = bool(active)
        self.unilateral = bool(unilateral)

    @property
    def signed_damping(self) -> float:
        """Damping the wall really applies (N·s/m): ``-b`` when active."""
        return -self.damping if self.active else self.damping

    def force_z(self, z: float, zdot: float) -> float:
        """Wall force along ``+z`` (N) for handle height ``z`` (m) and velocity ``zdot`` (m/s)."""
        pen = self.height - z
        if pen <= 0.0:
            return 0.0
        f = self.stiffness * pen - self.signed_damping * zdot
        if self.unilateral and f < 0.0:
            return 0.0
        return f

    def __repr__(self) -> str:
        return (
            f"Wall(height={self.height}, stiffness={self.stiffness}, damping={self.damping}, "
            f"active={self.active}, unilateral={self.unilateral})"
        )
