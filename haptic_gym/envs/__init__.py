"""Gymnasium environments."""

#: The Gymnasium id of the haptic wall env (registered when ``haptic_gym`` is imported).
ENV_ID = "HapticWall-v0"


def register_envs() -> None:
    """Register ``HapticWall-v0`` with Gymnasium (idempotent)."""
    import gymnasium as gym

    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="haptic_gym.envs.haptic_wall:HapticWallEnv")
