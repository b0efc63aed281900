"""haptic_gym: an open benchmark for haptic stabilizers (Time Domain Passivity controllers).

``haptic_gym.passivity`` needs numpy only. Importing ``haptic_gym`` registers the Gymnasium
environments ``HapticWall-v0`` (the Delta) and ``HapticSlider-v0`` (a 1-DoF slider) when
Gymnasium is installed.
"""

__version__ = "0.1.0"

# Before any module of ours imports MuJoCo, which reads MUJOCO_GL once: on a Linux machine
# without a display and without MUJOCO_GL, egl (else osmesa), so that rendering works headless.
from haptic_gym.envs import choose_gl_backend as _choose_gl_backend

_choose_gl_backend()

try:  # keep haptic_gym.passivity usable with numpy alone
    import gymnasium as _gym  # noqa: F401
except ImportError:  # pragma: no cover - exercised only without gymnasium
    pass
else:
    from haptic_gym.envs import register_envs as _register_envs

    _register_envs()
