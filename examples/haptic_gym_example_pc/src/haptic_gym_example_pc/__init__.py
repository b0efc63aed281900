"""An example third-party passivity controller: TDPA clipped into the actuator box.

TDPA asks for ``f_cmd = f_ref - α v`` with ``α = -E / (Ts vᵀv)``. Here each axis of that command
is then clipped to ``[-f_max_i, f_max_i]``. Because ``f_ref`` is inside the box (the loop scales
it there), the clipped value lies between ``f_ref_i`` and ``f_ref_i - α v_i``, so each axis keeps
a damping ``β_i ∈ [0, α]`` and the command still dissipates ``Ts Σ β_i v_i² ≥ 0`` J: never more
than the demand, never outside the box, but it may leave part of the demand unpaid.

Two forms of the same controller:

* :class:`ClippedTDPA` writes the decision in numpy (``_kn``), the plug-in contract's minimum;
  it runs through the Python-driven tick;
* :class:`CompiledClippedTDPA` also declares ``compiled_kernel``: the same decision as a plain
  function of floats, which haptic_gym compiles with numba and runs inside its compiled tick
  (no import of numba here). Its ``_kn`` stays the reference the tests hold the function to.

Registered through the ``haptic_gym.controllers`` entry-point group (see ``pyproject.toml``).
"""

from __future__ import annotations

import numpy as np

from haptic_gym.passivity import PassivityController
from haptic_gym.passivity.base import VV_REST

__all__ = ["ClippedTDPA", "CompiledClippedTDPA", "clipped_tdpa"]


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


def clipped_tdpa(ts, f0, f1, f2, v0, v1, v2, e, m0, m1, m2):
    """:meth:`ClippedTDPA._kn` on three axes in plain floats (compiled by haptic_gym with numba).

    Args:
        ts: Sample time (s).
        f0, f1, f2: Reference force (N or N·m).
        v0, v1, v2: Velocity (m/s or rad/s).
        e: Energy to remove this tick, ``< 0`` (J).
        m0, m1, m2: Per-axis limits (N or N·m), ``> 0``.

    Returns:
        ``(c0, c1, c2, dissipated, alpha, alpha_o)``: the command, the energy it dissipates (J),
        the damping and 0.
    """
    vv = v0 * v0 + v1 * v1 + v2 * v2
    if vv <= VV_REST:
        return f0, f1, f2, 0.0, 0.0, 0.0
    alpha = -e / (ts * vv)
    c0 = min(max(f0 - alpha * v0, -m0), m0)
    c1 = min(max(f1 - alpha * v1, -m1), m1)
    c2 = min(max(f2 - alpha * v2, -m2), m2)
    dissipated = -ts * ((c0 - f0) * v0 + (c1 - f1) * v1 + (c2 - f2) * v2)
    return c0, c1, c2, max(0.0, dissipated), alpha, 0.0


class CompiledClippedTDPA(ClippedTDPA):
    """:class:`ClippedTDPA` with its decision also as a compiled kernel (the compiled tick).

    Args:
        ts: Sample time (s).
        observer: ``"displacement"`` (default) or ``"power"``.
    """

    name = "example-clipped-tdpa-compiled"
    summary = "example plug-in: ClippedTDPA with a numba-compiled kernel (the compiled tick)"
    compiled_kernel = staticmethod(clipped_tdpa)
