"""Gymnasium environments: one env class, :class:`~haptic_gym.envs.haptic_wall.HapticWallEnv`,
registered under an env id per device.

``config`` holds its settings, ``checks`` their checks, ``physics`` the device and loop,
``task`` the reward, costs and episode end, ``observation`` the observation, ``rendering``
the frames.
"""

#: The env id of the haptic wall env on the Delta (registered when ``haptic_gym`` is imported).
ENV_ID = "HapticWall-v0"
#: The env id of the same env on the 1-DoF slider (``device="slider"``).
SLIDER_ENV_ID = "HapticSlider-v0"
#: The device kind each env id configures.
ENV_DEVICES = {ENV_ID: "delta", SLIDER_ENV_ID: "slider"}


def register_envs() -> None:
    """Register ``HapticWall-v0`` and ``HapticSlider-v0`` with Gymnasium (idempotent): both are
    ``HapticWallEnv``, the device kind set by the id."""
    import gymnasium as gym

    for env_id, device in ENV_DEVICES.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point="haptic_gym.envs.haptic_wall:HapticWallEnv",
                kwargs={"device": device},
            )
