"""What one run of the haptic loop did: :class:`RunStats` (both ticks return it)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["RunStats"]


@dataclass(frozen=True)
class RunStats:
    """What one :meth:`HapticLoop.run` call did.

    Attributes:
        ticks: Ticks run (fewer than asked only on divergence).
        contact_ticks: Ticks with the handle below the wall surface.
        violation_ticks: Ticks with any commanded torque beyond its limit (``|τ_cmd| > τ_max``).
        excess: Σ over ticks and joints of ``excess/τ_max · Ts`` (s).
        inversion_ticks: Contact ticks where the commanded force pulls into the wall.
        dissipated: Energy the PC predicts it dissipated (J).
        scaled_ticks: Ticks whose reference was scaled into the actuator box.
        max_penetration: Deepest penetration (m); ``-inf`` without contact.
        force_error_sq: Σ over contact ticks of ``‖f_applied - ref_scale·f_wall‖²`` (N²): the
            rendering error ``metrics`` takes the RMS of (``force_rms_error``).
    """

    ticks: int
    contact_ticks: int
    violation_ticks: int
    excess: float
    inversion_ticks: int
    dissipated: float
    scaled_ticks: int
    max_penetration: float
    force_error_sq: float = 0.0
