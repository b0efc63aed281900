"""Motor presets: named per-joint torque scales of the Delta's three motors.

A motor preset (``equal``, ``weak-j2``, ``weak-j1-strong-j3``) scales the motors' limits; it
is not the device (the hardware kind, ``delta`` or ``slider``:
:data:`haptic_gym.envs.config.DEVICES`) nor an env id (``HapticWall-v0``). The one place a
preset name is checked is :func:`motor_preset`; scenarios, suites, training and the CLIs all
go through it. Results files and suites keep the key ``"device"`` for it (a file format).
"""

from __future__ import annotations

__all__ = ["DEVICE_SETTINGS", "MOTOR_PRESETS", "device_setting", "motor_preset"]

#: Per-joint torque scales of the motor presets (joint limits = scale × 2.24 N·m).
MOTOR_PRESETS: dict[str, tuple[float, float, float]] = {
    "equal": (1.0, 1.0, 1.0),
    # the paper's Experiment 2: joint 2 limited to a third
    "weak-j2": (1.0, 1.0 / 3.0, 1.0),
    # unequal motors, weakest on the joint the x-slide drives hardest
    "weak-j1-strong-j3": (0.5, 1.0, 1.5),
}


def motor_preset(name: str) -> tuple[float, float, float]:
    """The per-joint torque scales of a motor preset (the env's ``torque_scale``).

    Args:
        name: A key of :data:`MOTOR_PRESETS`.

    Returns:
        The three torque scales (dimensionless).

    Raises:
        ValueError: for an unknown name, listing the known ones.
    """
    try:
        return MOTOR_PRESETS[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown motor preset {name!r}; known: {', '.join(MOTOR_PRESETS)}"
        ) from None


#: The former names (kept for callers written before the rename; same objects).
DEVICE_SETTINGS = MOTOR_PRESETS
device_setting = motor_preset
