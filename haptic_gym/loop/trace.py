"""The per-tick trace: its schema, its buffer, and the tolerances its metrics count with.

One row per 5 kHz tick, :data:`TRACE_WIDTH` float64 columns laid out as :data:`TRACE_FIELDS`
says. The buffer is allocated once per episode (reused when large enough); both ticks, the
Python one and the compiled one, write the same row.
"""

from __future__ import annotations

import numpy as np

from haptic_gym.validation import MAX_TRACE_TICKS

__all__ = [
    "EXCESS_TOL",
    "MAX_TRACE_TICKS",
    "PULL_TOL",
    "TRACE_FIELDS",
    "TRACE_SLICES",
    "TRACE_WIDTH",
    "TraceBuffer",
]

#: Commanded force along the wall normal below ``-PULL_TOL`` (N) counts as pulling into the wall.
PULL_TOL = 1e-9
#: Excess torque below this share of the limit is rounding, not a violation.
EXCESS_TOL = 1e-9

#: Per-tick trace columns: (name, width, unit, meaning). "port" = the controller's coordinates
#: (N·m and rad/s in the joint port, N and m/s in the Cartesian port).
TRACE_FIELDS: tuple[tuple[str, int, str, str], ...] = (
    ("t", 1, "s", "time of the tick (encoder read)"),
    ("q", 3, "rad", "encoder joint angles"),
    ("qdot", 3, "rad/s", "estimated joint velocity"),
    ("x", 3, "m", "handle position from FK (base frame)"),
    ("xdot", 3, "m/s", "handle velocity J·qdot"),
    ("penetration", 1, "m", "wall height - z (> 0 in contact)"),
    ("contact", 1, "bool", "penetration > 0"),
    ("f_wall", 3, "N", "wall force before feasibility scaling (Cartesian)"),
    ("ref_scale", 1, "1", "factor that put the reference into the actuator box (<= 1)"),
    ("f_ref", 3, "port", "scaled reference given to the PC"),
    ("v", 3, "port", "velocity given to the PC"),
    ("f_max", 3, "port", "per-axis limit given to the PC"),
    ("f_cmd", 3, "port", "PC output"),
    ("tau_ref", 3, "N·m", "scaled reference in joint torques"),
    ("tau_cmd", 3, "N·m", "commanded joint torques (before saturation)"),
    ("tau_applied", 3, "N·m", "torques the motors applied this tick (saturated, delayed, lagged)"),
    ("tau_max", 3, "N·m", "effective per-joint limits"),
    ("f_applied", 3, "N", "Cartesian force the applied torques render, J^-T tau_applied"),
    ("f_cmd_cart", 3, "N", "Cartesian force the commanded torques would render, J^-T tau_cmd"),
    ("energy_obs", 1, "J", "observer energy before the PC (res.energy)"),
    ("energy_obs_after", 1, "J", "observer energy after the PC's predicted dissipation"),
    ("dissipated", 1, "J", "dissipation the PC predicts for this tick"),
    ("alpha", 1, "port", "high-priority / total damping (N·s/m or N·m·s/rad)"),
    ("alpha_o", 1, "port", "low-priority damping"),
    ("energy_true", 1, "J", "true port energy up to this tick, -sum tau_applied·dq_true"),
    ("target", 3, "m", "hand target position"),
)


def _slices() -> tuple[dict[str, slice], int]:
    out, col = {}, 0
    for name, width, _unit, _doc in TRACE_FIELDS:
        out[name] = slice(col, col + width)
        col += width
    return out, col


#: Column slice of each field in a row.
TRACE_SLICES, TRACE_WIDTH = _slices()


class TraceBuffer:
    """A preallocated ``(capacity, TRACE_WIDTH)`` float64 buffer and its fill level.

    Attributes:
        buf: The rows (``None`` when recording is off).
        n: Rows written since :meth:`clear`.
        overflow: A tick was run with the buffer full (its row was dropped).
    """

    def __init__(self) -> None:
        self.buf: np.ndarray | None = None
        self.n = 0
        self.overflow = False
        self._empty = np.zeros((0, TRACE_WIDTH))

    @property
    def buf_or_empty(self) -> np.ndarray:
        """The rows, or an empty ``(0, TRACE_WIDTH)`` array when recording is off (what the
        tick's stages take: 0 rows means no recording)."""
        return self._empty if self.buf is None else self.buf

    def enable(self, capacity: int) -> None:
        """Record from now on into at least ``capacity`` rows (reuses a large enough buffer).

        Raises:
            ValueError: For a capacity below 1 or above :data:`MAX_TRACE_TICKS`.
        """
        if not (isinstance(capacity, (int, np.integer)) and 1 <= capacity <= MAX_TRACE_TICKS):
            raise ValueError(
                f"trace capacity must be a whole number of ticks in [1, {MAX_TRACE_TICKS}] "
                f"({MAX_TRACE_TICKS // 5000} s at 5 kHz), got {capacity!r}"
            )
        if self.buf is None or self.buf.shape[0] < capacity:
            self.buf = np.zeros((int(capacity), TRACE_WIDTH))
        self.clear()

    def disable(self) -> None:
        """Stop recording and free the buffer."""
        self.buf = None
        self.clear()

    def clear(self) -> None:
        """Forget the recorded rows (keep the buffer)."""
        self.n = 0
        self.overflow = False

    def columns(self) -> dict[str, np.ndarray]:
        """The recorded rows as arrays (copies): width-1 fields ``(n,)``, width-3 ``(n, 3)``;
        ``contact`` as bool."""
        buf = self.buf if self.buf is not None else np.zeros((0, TRACE_WIDTH))
        n = self.n if self.buf is not None else 0
        out: dict[str, np.ndarray] = {}
        for name, width, _unit, _doc in TRACE_FIELDS:
            col = buf[:n, TRACE_SLICES[name]]
            if width == 1:
                col = col[:, 0]
            out[name] = col.astype(bool) if name == "contact" else col.copy()
        return out
