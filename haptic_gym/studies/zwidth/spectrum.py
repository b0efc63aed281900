"""The commanded-force spectrum of each PC on one contact cell (one K, B and operator)."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from haptic_gym.studies.zwidth.grid import DEFAULT_ENV, DEFAULT_RATE, Point

#: The default contact cell: the paper's active wall (K = 20 kN/m, B = -130 N·s/m), pressed.
DEFAULT_CELL = (20000.0, -130.0)


def force_spectra(
    controllers: Sequence[str],
    stiffness: float = DEFAULT_CELL[0],
    damping: float = DEFAULT_CELL[1],
    operator: str = "press",
    seed: int = 0,
    rate: float = DEFAULT_RATE,
    env: str = DEFAULT_ENV,
) -> dict[str, dict]:
    """Each PC's commanded-force spectrum on one cell.

    Returns:
        ``{pc: {"freq": Hz, "psd": N²/Hz, "hf_power_share": 1, "stable": 0/1}}``.

    Raises:
        ValueError: for an unknown PC or operator.
    """
    from haptic_gym.metrics import force_spectrum, force_spectrum_share
    from haptic_gym.studies.zwidth.criterion import verdict
    from haptic_gym.studies.zwidth.episode import OPERATORS, run_operator
    from haptic_gym.studies.zwidth.sweep import check_controllers

    names = check_controllers(controllers)
    osc = {o[0]: o[4] for o in OPERATORS}
    if operator not in osc:
        raise ValueError(f"unknown zwidth operator {operator!r}; known: {', '.join(osc)}")
    point = Point(float(stiffness), float(damping), rate, "backward-difference", env)
    out = {}
    for pc in names:
        trace, info = run_operator(pc, point, operator, seed)
        f, p = force_spectrum(trace)
        out[pc] = {
            "freq": f,
            "psd": p,
            "hf_power_share": force_spectrum_share(trace)["hf_power_share"],
            "stable": verdict(trace, bool(info.get("diverged")), osc[operator])["stable"],
        }
    return out


def write_spectrum_figure(
    spectra: dict[str, dict],
    path: str | os.PathLike,
    stiffness: float,
    damping: float,
    operator: str,
) -> Path:
    """The figure of :func:`force_spectra` (legend: PC and its share above 100 Hz)."""
    from haptic_gym.plots import plot_force_spectrum

    lines = {
        f"{pc} ({s['hf_power_share']:.0%} > 100 Hz)": (s["freq"], s["psd"])
        for pc, s in spectra.items()
    }
    title = f"commanded force spectrum, {operator} on K = {stiffness:g} N/m, B = {damping:g} N·s/m"
    return plot_force_spectrum(lines, path, title)
