"""Actuator model: per-joint torque limits, per-joint scale, saturation.

Each actuated hinge is driven by a DC motor through a capstan; the loop commands a joint torque
and the motor delivers it up to its limit, holding it over the tick (zero-order hold). The limit
of joint ``i`` is ``tau_max[i] * scale[i]``; the scale models a weaker joint (the paper's
Experiment 2 limits joint 2 to a third: ``scale = (1, 1/3, 1)`` with 0-based joint 1).

Default ``tau_max`` = 2.24 N·m per joint: a FAULHABER 3890 024 CR's continuous rating
(0.224 N·m) through a 10:1 capstan; see :mod:`haptic_gym.device.model` for the reasoning.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = ["CAPSTAN_RATIO", "MOTOR_CONTINUOUS_TORQUE", "TAU_MAX", "Actuators"]

#: Continuous torque of a FAULHABER 3890 ... CR motor (N·m).
MOTOR_CONTINUOUS_TORQUE = 0.224
#: Capstan reduction between motor and joint (assumption, typical of PERCRO devices).
CAPSTAN_RATIO = 10.0
#: Default joint torque limit (N·m).
TAU_MAX = MOTOR_CONTINUOUS_TORQUE * CAPSTAN_RATIO


def _vec3(name: str, x: float | Sequence[float]) -> tuple[float, float, float]:
    if isinstance(x, (int, float)):
        v = (float(x),) * 3
    else:
        try:
            v = tuple(float(a) for a in x)
        except TypeError as exc:
            raise ValueError(f"{name} must be a number or three numbers, got {x!r}") from exc
        if len(v) != 3:
            raise ValueError(f"{name} must have 3 entries (one per joint), got {len(v)}")
    if not all(math.isfinite(a) and a > 0.0 for a in v):
        raise ValueError(f"{name} must be finite and > 0 on every joint, got {v}")
    return v  # type: ignore[return-value]


class Actuators:
    """Torque limits of the three actuated joints.

    Args:
        tau_max: Nominal limit per joint (N·m), a number or three numbers.
        scale: Per-joint factor on the limit (dimensionless, > 0), a number or three numbers.

    Attributes:
        limits: Effective limits ``tau_max * scale`` (N·m), a tuple of three floats.
    """

    def __init__(
        self, tau_max: float | Sequence[float] = TAU_MAX, scale: float | Sequence[float] = 1.0
    ) -> None:
        self.tau_max = _vec3("tau_max", tau_max)
        self.scale = _vec3("torque_scale", scale)
        self.limits = tuple(t * s for t, s in zip(self.tau_max, self.scale, strict=True))

    def saturate(self, tau: np.ndarray) -> np.ndarray:
        """Torques the motors really apply (N·m) for commanded torques ``tau`` (N·m)."""
        lim = np.asarray(self.limits)
        return np.clip(np.asarray(tau, dtype=np.float64), -lim, lim)

    def excess(self, tau: np.ndarray) -> np.ndarray:
        """Per-joint amount ``max(0, |tau| - limit)`` by which a command exceeds (N·m)."""
        return np.maximum(0.0, np.abs(np.asarray(tau, dtype=np.float64)) - np.asarray(self.limits))

    def __repr__(self) -> str:
        return f"Actuators(tau_max={self.tau_max}, scale={self.scale})"
