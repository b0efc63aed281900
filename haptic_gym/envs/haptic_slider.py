"""``HapticSlider-v0``: the haptic wall task on the 1-DoF slider, the simplest env to start from.

It is :class:`~haptic_gym.envs.haptic_wall.HapticWallEnv` with ``device="slider"`` (the
settings of :class:`~haptic_gym.envs.config.SliderConfig`: ``force_max``, ``device_mass``,
``device_damping``); ``docs/env.md`` ("HapticSlider-v0") has the device and its analytic
checks. This module keeps :func:`signed_wall` and the :func:`HapticSliderEnv` shorthand.
"""

from __future__ import annotations

from typing import Any

from haptic_gym.envs.config import HapticWallConfig
from haptic_gym.envs.haptic_wall import HapticWallEnv
from haptic_gym.validation import check_float

__all__ = ["HapticSliderEnv", "signed_wall"]


def signed_wall(stiffness: float, damping: float) -> dict[str, Any]:
    """Env keyword arguments for a wall of stiffness ``K`` (N/m) and *signed* damping ``B``
    (N·s/m, ``B < 0`` active): ``wall_stiffness``, ``wall_damping = |B|`` and
    ``active_wall = B < 0``, as both ``HapticWall-v0`` and ``HapticSlider-v0`` take them.

    Raises:
        ValueError: For a non-finite ``B`` or a ``K`` that is not finite and >= 0.
    """
    k = check_float("wall_stiffness", stiffness, lo=0.0, unit="N/m")
    b = check_float("wall_damping", damping, unit="N·s/m")
    return {"wall_stiffness": k, "wall_damping": abs(b), "active_wall": b < 0.0}


def HapticSliderEnv(config: HapticWallConfig | None = None, **overrides: Any) -> HapticWallEnv:
    """A :class:`~haptic_gym.envs.haptic_wall.HapticWallEnv` on the slider, what
    ``gym.make("HapticSlider-v0", **overrides)`` unwraps to.

    Args:
        config: Settings (``None``: the defaults); its device is replaced by the slider unless
            it is one already.
        **overrides: Settings on top of ``config`` (``force_max``, ``device_mass``,
            ``device_damping``, and every ``HapticWall-v0`` setting but ``tau_max``).
    """
    return HapticWallEnv(config, **{**overrides, "device": "slider"})
