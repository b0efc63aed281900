"""The value every passivity controller returns for one tick."""

from __future__ import annotations

import numpy as np


class Dissipation:
    """What a passivity controller decided for one tick.

    Attributes:
        f_cmd: Command the device should render, ``f_ref + d`` (N or N·m, port coordinates).
        energy: Observer energy the decision was taken on (J); negative means demand.
        dissipated: Energy the command dissipates this tick, ``-Ts·d·v >= 0`` (J), computed with
            the velocity the controller was given.
        alpha: Damping of the first (or only) dissipation stage (N·s/m or N·m·s/rad).
        alpha_o: Damping of the low-priority (orthogonal) stage, 0 for single-stage PCs.

    ``energy_after = energy + dissipated`` holds exactly by construction; ``residual`` is the
    demand left undissipated (J, >= 0).

    A controller's ``step`` returns the same object on every call and overwrites it, so a real
    control loop allocates nothing; copy what you keep (``res.copy()``). ``dissipate`` returns a
    fresh object.
    """

    __slots__ = ("alpha", "alpha_o", "dissipated", "energy", "f_cmd")

    def __init__(
        self,
        f_cmd: np.ndarray,
        energy: float = 0.0,
        dissipated: float = 0.0,
        alpha: float = 0.0,
        alpha_o: float = 0.0,
    ) -> None:
        self.f_cmd = f_cmd
        self.energy = energy
        self.dissipated = dissipated
        self.alpha = alpha
        self.alpha_o = alpha_o

    @property
    def energy_after(self) -> float:
        """Observer energy once this tick's dissipation is booked (J)."""
        return self.energy + self.dissipated

    @property
    def demand(self) -> float:
        """Energy the observer asked to be dissipated this tick (J, >= 0)."""
        return -self.energy if self.energy < 0.0 else 0.0

    @property
    def residual(self) -> float:
        """Demand left undissipated after this tick (J, >= 0)."""
        e = self.energy + self.dissipated
        return -e if e < 0.0 else 0.0

    def copy(self) -> Dissipation:
        """An independent copy (the command array is copied too)."""
        return Dissipation(
            self.f_cmd.copy(), self.energy, self.dissipated, self.alpha, self.alpha_o
        )

    def __repr__(self) -> str:
        return (
            f"Dissipation(f_cmd={np.array2string(self.f_cmd, precision=6)}, "
            f"energy={self.energy:.6g} J, dissipated={self.dissipated:.6g} J, "
            f"alpha={self.alpha:.6g}, alpha_o={self.alpha_o:.6g})"
        )


def _out_slot(i: int, doc: str) -> property:
    def get(self: OutView) -> float:
        return float(self.out[i])

    def set_(self: OutView, value: float) -> None:
        self.out[i] = value

    return property(get, set_, doc=doc)


class OutView(Dissipation):
    """A :class:`Dissipation` read from a compiled step's ``out`` array
    ``[f_cmd (3), energy, dissipated, alpha, alpha_o]`` (what a PC's ``step`` returns, reused
    and overwritten by its next call: nothing is copied per tick)."""

    __slots__ = ("out",)

    def __init__(self, out: np.ndarray) -> None:
        self.out = out
        self.f_cmd = out[:3]

    energy = _out_slot(3, "Observer energy before this tick's dissipation (J).")
    dissipated = _out_slot(4, "Energy this tick's command dissipates (J).")
    alpha = _out_slot(5, "High-priority (or only) damping (port units).")
    alpha_o = _out_slot(6, "Low-priority damping (port units).")
