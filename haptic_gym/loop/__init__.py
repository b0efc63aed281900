"""The 5 kHz haptic loop: encoders → velocity → FK/J → wall → port → PC → torque → physics.

The package holds one thing per module:

* :mod:`~haptic_gym.loop.core` — :class:`HapticLoop`: configuration, reset, the state's
  arrays, and :meth:`HapticLoop.run`, which picks how the tick runs and returns a
  :class:`RunStats`;
* :mod:`~haptic_gym.loop.stages` — the tick, written once as numba-compiled stages (sense → PC
  → actuate → physics) with the device kind as a parameter, and the compiled loop over them;
* :mod:`~haptic_gym.loop.state` — the name of every slot of the state's arrays;
* :mod:`~haptic_gym.loop.tick` — running the tick: compiled for a built-in PC, the same stages
  driven from Python around any other PC's ``step``; the per-run constants;
* :mod:`~haptic_gym.loop.trace` — the per-tick trace's schema and buffer, and the violation and
  pull tolerances the metrics count with.

Names are loaded on first use, so importing :mod:`haptic_gym.loop.trace` (the metrics do) does
not import MuJoCo.
"""

from __future__ import annotations

from typing import Any

from haptic_gym.loop.trace import EXCESS_TOL, PULL_TOL, TRACE_FIELDS, TRACE_WIDTH

__all__ = [
    "DEFAULT_INTEGRATOR",
    "DEFAULT_SUBSTEPS",
    "EXCESS_TOL",
    "LOOP_RATE",
    "LOOP_RATES",
    "PORTS",
    "PULL_TOL",
    "TICKS",
    "TRACE_FIELDS",
    "TRACE_WIDTH",
    "TS",
    "HapticLoop",
    "RunStats",
    "check_loop_rate",
]

_CORE = {"DEFAULT_INTEGRATOR", "DEFAULT_SUBSTEPS", "LOOP_RATE", "PORTS", "TICKS", "TS"}
_CORE |= {"HapticLoop", "RunStats", "LOOP_RATES", "check_loop_rate"}


def __getattr__(name: str) -> Any:
    if name in _CORE:
        from haptic_gym.loop import core

        return getattr(core, name)
    raise AttributeError(f"module 'haptic_gym.loop' has no attribute {name!r}")
