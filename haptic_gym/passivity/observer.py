"""Passivity observer: the energy bookkeeping of the Time Domain Passivity Approach.

Sign convention (the project's, see ``docs/architecture.md``): ``f`` is the force the device
renders on the operator, ``v`` the device velocity in the same coordinates, so ``f·v`` is the
power the environment port delivers to the operator. The observer holds the energy the
environment port has absorbed; the port is passive while ``E >= 0``. In the paper's notation
``f̂ = -f_ref``, so its eq. (1) ``E(k) = E(k-1) + Ts f̂ᵀv + E_PC`` is ours with the sign folded in.

Two forms:

* ``"power"`` (the paper's eq. 1): ``E(k) = E_after(k-1) - Ts·f_ref(k)·v(k)``; the PC's
  dissipation ``-Ts·d(k)·v(k)`` is booked at once with the same ``v(k)``.
* ``"displacement"`` (sampled-data exact under a zero-order hold, the default):
  ``E(k) = E(k-1) - f_held(k-1)·Δx(k)``, the work the force actually held over the last tick did
  on the measured displacement. The PC's dissipation is not booked when it is decided: it shows
  up, as really achieved, in the next tick's measured work, so undissipated demand carries over.

With the power form, a PC that may shrink ``f_ref`` to zero can always pay the whole demand in the
tick it appears (the demand never exceeds ``Ts·f_ref·v``), so energy never carries over; the
displacement form is what makes residual energy, and the prioritized PC's second stage, appear.
"""

from __future__ import annotations

import math

import numpy as np

FORMS = ("displacement", "power")


class EnergyObserver:
    """Energy bookkeeping for one port.

    Args:
        ts: Sample time of the loop (s), > 0.
        form: ``"displacement"`` (default) or ``"power"``.
        store: A float64 array whose entry 0 holds the energy (a PC's kernel state, so that
            its compiled step and this object read one number); a new one when ``None``.

    Attributes:
        energy: Energy the port has absorbed so far as booked by this observer (J).
    """

    __slots__ = ("_store", "form", "power", "ts")

    def __init__(
        self, ts: float = 2e-4, form: str = "displacement", store: np.ndarray | None = None
    ) -> None:
        if not (isinstance(ts, (int, float)) and math.isfinite(ts) and ts > 0):
            raise ValueError(f"ts must be a finite sample time > 0 s, got {ts!r}")
        if form not in FORMS:
            raise ValueError(f"observer form must be one of {FORMS}, got {form!r}")
        self.ts = float(ts)
        self.form = form
        self.power = form == "power"
        self._store = np.zeros(1) if store is None else store
        self._store[0] = 0.0

    @property
    def energy(self) -> float:
        """Energy the port has absorbed so far as booked by this observer (J)."""
        return float(self._store[0])

    @energy.setter
    def energy(self, value: float) -> None:
        self._store[0] = value

    def reset(self, energy: float = 0.0) -> None:
        """Start a new episode with ``energy`` J booked (default 0 J)."""
        self.energy = float(energy)

    def work(
        self,
        f_ref: np.ndarray,
        v: np.ndarray,
        dx: np.ndarray | None = None,
        f_held: np.ndarray | None = None,
    ) -> float:
        """Work delivered to the operator that this form charges for the current tick (J).

        Args:
            f_ref: Reference force of this tick (power form).
            v: Velocity of this tick (m/s or rad/s).
            dx: Displacement over the last tick (displacement form); ``Ts·v`` when omitted,
                which is exact for a backward-difference velocity.
            f_held: Force held over the last tick (displacement form). Required there.
        """
        if self.power:
            return self.ts * float(np.dot(f_ref, v))
        if f_held is None:
            raise ValueError(
                "the displacement form needs f_held, the force held over the last tick"
            )
        if dx is None:
            return self.ts * float(np.dot(f_held, v))
        return float(np.dot(f_held, dx))

    def charge(self, work: float) -> float:
        """Charge ``work`` J delivered to the operator; returns the energy before the PC (J)."""
        self.energy -= work
        return self.energy

    def book(self, dissipated: float) -> float:
        """Book the PC's dissipation decided this tick; returns the energy after it (J).

        The power form books it now; the displacement form leaves it to the next measurement and
        returns the prediction ``energy + dissipated`` without storing it.
        """
        if self.power:
            self.energy += dissipated
            return self.energy
        return self.energy + dissipated
