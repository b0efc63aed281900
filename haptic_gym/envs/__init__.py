"""Gymnasium environments."""


def register_envs() -> None:
    """Register ``HapticWall-v0`` with Gymnasium (idempotent)."""
    import gymnasium as gym

    if "HapticWall-v0" not in gym.registry:
        gym.register(id="HapticWall-v0", entry_point="haptic_gym.envs.haptic_wall:HapticWallEnv")
