"""The operator protocol: what drives the hand target, scripted or trained, interchangeably."""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

# the observation layout is the env's (haptic_gym.envs.observation); operators read it
from haptic_gym.envs.observation import OBS_CONTACT, OBS_POS, OBS_SIZE, OBS_TARGET


@runtime_checkable
class Operator(Protocol):
    """Anything that moves the hand target of ``HapticWall-v0``.

    Shaped like stable-baselines3's ``predict`` so a trained SB3 model and a scripted operator are
    interchangeable: ``action, state = op.predict(obs, state, episode_start, deterministic)``.
    ``reset(rng)`` starts an episode; every random choice is drawn from ``rng`` alone.
    """

    def reset(self, rng: np.random.Generator) -> None:
        """Start an episode, drawing this episode's random choices from ``rng``."""

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """The action (hand-target velocity, in units of the env's ``max_target_speed``)."""


class ScriptedOperator:
    """Base of the scripted operators: a target planner on the env's observation.

    Subclasses implement :meth:`plan`, which returns the desired target position (m); the
    action is the velocity that moves the observed target there, ``gain·(p_des - target)`` plus
    the planned feed-forward velocity, clipped to ``max_speed``.

    Args:
        dt: Operator step (s); the env's ``1/operator_rate``.
        max_speed: Largest target speed the operator uses (m/s), <= the env's
            ``max_target_speed`` (1 m/s by default, so actions are in m/s).
        gain: Tracking gain of the target (1/s).
        hand_stiffness: The hand's stiffness (N/m), to turn a press force into a target depth.
    """

    name = ""

    def __init__(
        self,
        dt: float = 1.0 / 250.0,
        max_speed: float = 0.5,
        gain: float = 40.0,
        hand_stiffness: float = 300.0,
    ) -> None:
        if not (dt > 0 and max_speed > 0 and gain > 0 and hand_stiffness > 0):
            raise ValueError(
                f"dt, max_speed, gain and hand_stiffness must be > 0, got {dt}, {max_speed}, "
                f"{gain}, {hand_stiffness}"
            )
        self.dt = float(dt)
        self.max_speed = float(max_speed)
        self.gain = float(gain)
        self.hand_stiffness = float(hand_stiffness)
        self.rng = np.random.default_rng(0)
        self.t = 0.0
        self.contact_z: float | None = None
        self.contact_t: float | None = None
        self.home: np.ndarray | None = None

    def reset(self, rng: np.random.Generator) -> None:
        """Start an episode (the first observation fixes the operator's home)."""
        self.rng = rng
        self.t = 0.0
        self.contact_z = None
        self.contact_t = None
        self.home = None
        self.draw(rng)

    def draw(self, rng: np.random.Generator) -> None:
        """Draw this episode's parameters (override; default: nothing random)."""

    def plan(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Desired target position (m) and feed-forward velocity (m/s) at ``self.t``."""
        raise NotImplementedError

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """One operator step: the target velocity as an action."""
        obs = np.asarray(observation, dtype=np.float64)
        if obs.shape != (OBS_SIZE,):
            raise ValueError(
                f"expected a HapticWall-v0 observation of shape ({OBS_SIZE},), got {obs.shape}"
            )
        if self.home is None:
            self.home = obs[OBS_POS].copy()
        if self.contact_z is None and obs[OBS_CONTACT] > 0.5:
            self.contact_z = float(obs[OBS_POS][2])
            self.contact_t = self.t
        p_des, v_ff = self.plan(obs)
        v = v_ff + self.gain * (p_des - obs[OBS_TARGET])
        speed = float(np.linalg.norm(v))
        if speed > self.max_speed:
            v *= self.max_speed / speed
        self.t += self.dt
        return v.astype(np.float32), state

    # helpers ---------------------------------------------------------------
    def approach(self, obs: np.ndarray, speed: float) -> tuple[np.ndarray, np.ndarray]:
        """Keep moving the target down at ``speed`` (m/s) from where it is."""
        tgt = obs[OBS_TARGET].copy()
        return tgt + np.array([0.0, 0.0, -speed * self.dt]), np.array([0.0, 0.0, -speed])

    def depth_for(self, force: float) -> float:
        """Target depth below the contact point for a press of ``force`` N through the hand."""
        return force / self.hand_stiffness
