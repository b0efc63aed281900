"""Gymnasium wrappers: the passivity controller as a layer, and per-tick trace recording."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

__all__ = ["PassivityWrapper", "TraceRecorder"]


def _loop(env: gym.Env):
    loop = getattr(env.unwrapped, "loop", None)
    if loop is None:
        raise TypeError(
            f"{type(env.unwrapped).__name__} has no haptic loop; wrap a haptic_gym environment"
        )
    return loop


class PassivityWrapper(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Put ``controller`` in the haptic loop and report its diagnostics in ``info``.

    Args:
        env: A haptic_gym environment (e.g. ``gym.make("HapticWall-v0")``).
        controller: A registry name (``haptic_gym.passivity.list_controllers()``) or
            ``"package.module:Class"``, built at the loop's tick period ``1/loop_rate``; a
            ``PassivityController`` instance, whose ``ts`` must be that period; or ``None``.
        observer: Observer form for a named controller: ``"displacement"`` or ``"power"``.

    Raises:
        ValueError: (``ConfigError``) For an instance whose ``ts`` (s) is not the loop's tick
            period, naming both; for an unknown name.
        TypeError: For an env without a haptic loop.

    Adds to ``info`` on every step and reset: ``pc_name``, ``pc_energy`` (J, observer now),
    ``pc_dissipated`` (J, predicted this step), ``pc_residual`` (J, undissipated demand after
    the last tick, >= 0), ``pc_alpha`` and ``pc_alpha_o`` (last tick's dampings, port units).
    """

    def __init__(self, env: gym.Env, controller: Any, observer: str = "displacement") -> None:
        # Recorded (deep-copied) for env re-creation: a name, not a live controller.
        spec_pc = controller
        if controller is not None and not isinstance(controller, str):
            spec_pc = getattr(controller, "name", "") or (
                f"{type(controller).__module__}:{type(controller).__qualname__}"
            )
        gym.utils.RecordConstructorArgs.__init__(self, controller=spec_pc, observer=observer)
        gym.Wrapper.__init__(self, env)
        from haptic_gym.envs.physics import make_pc

        loop = _loop(env)
        self.pc = make_pc(controller, observer, loop.ts)
        loop.set_controller(self.pc)
        self.pc_name = getattr(self.pc, "name", "") or type(self.pc).__name__

    def _diagnostics(self, info: dict[str, Any], stepped: bool) -> dict[str, Any]:
        loop = _loop(self.env)
        info = dict(info)
        info["pc_name"] = self.pc_name
        info["pc_energy"] = float(self.pc.energy)
        info["pc_dissipated"] = float(loop.last_stats.dissipated) if stepped else 0.0
        info["pc_residual"] = max(0.0, -float(loop.last_energy_after)) if stepped else 0.0
        info["pc_alpha"] = float(loop.last_alpha) if stepped else 0.0
        info["pc_alpha_o"] = float(loop.last_alpha_o) if stepped else 0.0
        return info

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        """Reset the env (and with it the controller's observer)."""
        _loop(self.env).set_controller(self.pc)
        obs, info = self.env.reset(**kwargs)
        return obs, self._diagnostics(info, stepped=False)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Step the env and add the controller's diagnostics."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, self._diagnostics(info, stepped=True)


class TraceRecorder(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Record the haptic loop's per-tick trace of every episode.

    The buffer is preallocated for the whole episode at reset (``capacity_seconds`` or the
    env's episode length); recording costs one branch per tick when off and about 10 µs per
    tick when on (a 58-value row per tick; measured: the env runs 4.4× real time without,
    3.6× with).

    Attributes:
        trace: The current episode's trace so far (dict of arrays, see
            :data:`haptic_gym.loop.TRACE_FIELDS`; ``t`` in s, torques in N·m, forces in N,
            energies in J).
        last_trace: The trace of the previous episode (kept at reset), or ``None``.
    """

    def __init__(self, env: gym.Env, capacity_seconds: float | None = None) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, capacity_seconds=capacity_seconds)
        gym.Wrapper.__init__(self, env)
        self.capacity_seconds = capacity_seconds
        self.last_trace: dict[str, np.ndarray] | None = None
        self._started = False

    def _capacity(self) -> int:
        from haptic_gym.loop import TS

        u = self.env.unwrapped
        seconds = self.capacity_seconds
        if seconds is None:
            seconds = getattr(u, "episode_seconds", 10.0)
        ts = getattr(getattr(u, "loop", None), "ts", TS)
        return round(seconds / ts) + 1

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        """Keep the previous episode's trace, reset, start recording."""
        loop = _loop(self.env)
        if self._started:
            self.last_trace = loop.trace
        obs, info = self.env.reset(**kwargs)
        loop.enable_trace(self._capacity())
        self._started = True
        return obs, info

    @property
    def trace(self) -> dict[str, np.ndarray]:
        """The current episode's per-tick trace (copies)."""
        return _loop(self.env).trace
