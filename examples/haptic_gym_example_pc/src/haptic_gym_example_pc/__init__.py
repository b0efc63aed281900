"""An example third-party passivity controller: TDPA clipped into the actuator box.

TDPA asks for ``f_cmd = f_ref - α v`` with ``α = -E / (Ts vᵀv)``. Here each axis of that command
is then clipped to ``[-f_max_i, f_max_i]``. Because ``f_ref`` is inside the box (the loop scales
it there), the clipped value lies between ``f_ref_i`` and ``f_ref_i - α v_i``, so each axis keeps
a damping ``β_i ∈ [0, α]`` and the command still dissipates ``Ts Σ β_i v_i² ≥ 0`` J: never more
than the demand, never outside the box, but it may leave part of the demand unpaid.

Registered through the ``haptic_gym.controllers`` entry-point group (see ``pyproject.toml``).
"""

from __future__ import annotations

import numpy as np

from haptic_gym.passivity import PassivityController
from haptic_gym.passivity.base import VV_REST

__all__ = ["ClippedTDPA"]


class ClippedTDPA(PassivityController):
    """TDPA with each axis of the command clipped into ``[-f_max_i, f_max_i]``.

    Args:
        ts: Sample time (s).
        observer: ``"displacement"`` (default) or ``"power"``.
    """

    name = "example-clipped-tdpa"
    summary = "example plug-in: TDPA clipped axis by axis into the actuator box"

    def _kn(
        self, f: np.ndarray, v: np.ndarray, e: float, m: np.ndarray
    ) -> tuple[np.ndarray, float, float, float]:
        """One tick (``e < 0`` J): command (N or N·m), dissipated (J), damping, 0."""
        vv = float(v @ v)
        if vv <= VV_REST:
            return f.copy(), 0.0, 0.0, 0.0
        alpha = -e / (self.ts * vv)
        cmd = np.clip(f - alpha * v, -m, m)
        dissipated = -self.ts * float((cmd - f) @ v)
        return cmd, max(0.0, dissipated), alpha, 0.0
