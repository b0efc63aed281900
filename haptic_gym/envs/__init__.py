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
#: The stabilizer an env runs unless told otherwise (``gym.make``, ``haptic-gym run``): our
#: prioritized-active-set (first on the leaderboard under both sensing presets: no limit
#: violation, no pull in the wall's frame; README, "The leaderboard").
DEFAULT_CONTROLLER = "prioritized-active-set"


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


def check_env_id(value: object, option: str = "--env") -> str:
    """An env id ``gym.make`` can build: a registered id (ours are registered first), or
    ``"module:EnvId"`` (Gymnasium imports the module).

    Raises:
        ConfigError: one line naming ``option``, the value and the env ids; a motor preset
            (``weak-j2``: what ``--device`` names in the other commands) is called one.
    """
    import gymnasium as gym

    from haptic_gym.device.settings import DEVICE_SETTINGS
    from haptic_gym.validation import ConfigError

    register_envs()
    if isinstance(value, str) and (value in gym.registry or ":" in value):
        return value
    ids = ", ".join(ENV_DEVICES)
    if isinstance(value, str) and value in DEVICE_SETTINGS:
        raise ConfigError(
            f"{option} {value!r} is a motor preset (what --device names in the other commands), "
            f"not an env id; env ids: {ids}"
        )
    raise ConfigError(f"{option} must be an env id ({ids}, or a registered one), got {value!r}")
