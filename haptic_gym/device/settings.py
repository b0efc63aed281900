"""Named device settings: per-joint torque scales of the Delta's three motors.

The one place a device-setting name is checked (:func:`device_setting`); scenarios, suites,
training and the CLIs all go through it.
"""

from __future__ import annotations

#: Per-joint torque scales of the device settings (joint limits = scale × 2.24 N·m).
DEVICE_SETTINGS: dict[str, tuple[float, float, float]] = {
    "equal": (1.0, 1.0, 1.0),
    # the paper's Experiment 2: joint 2 limited to a third
    "weak-j2": (1.0, 1.0 / 3.0, 1.0),
    # unequal motors, weakest on the joint the x-slide drives hardest
    "weak-j1-strong-j3": (0.5, 1.0, 1.5),
}


def device_setting(name: str) -> tuple[float, float, float]:
    """The per-joint torque scales of a device setting.

    Args:
        name: A key of :data:`DEVICE_SETTINGS`.

    Returns:
        The three torque scales (dimensionless).

    Raises:
        ValueError: for an unknown name, listing the known ones.
    """
    try:
        return DEVICE_SETTINGS[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown device setting {name!r}; known: {', '.join(DEVICE_SETTINGS)}"
        ) from None
