"""The task of a haptic wall env: what an action does, the reward, the costs, the episode end.

The agent moves the hand target (:meth:`WallTask.target_velocity`); per operator step the
task turns what the loop's ticks did (:class:`haptic_gym.loop.RunStats`) and the observation
into the reward terms of the mode (red-team terms for ``"adversarial"``, contact diversity for
``"anisotropic"``), the safety costs and ``terminated`` / ``truncated``. The terms and their
formulas are in :class:`~haptic_gym.envs.haptic_wall.HapticWallEnv`'s docstring.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from haptic_gym.envs.observation import OBS_CONTACT, OBS_FORCE_NORMAL, OBS_POS
from haptic_gym.loop import HapticLoop, RunStats

__all__ = [
    "COST_TERMS",
    "DEFAULT_REWARD_WEIGHTS",
    "MODE_TERMS",
    "REWARD_MODES",
    "REWARD_TERMS",
    "WallTask",
]

#: Names of every reward term, in the order they are summed (``info["reward_<name>"]``; a term
#: that is not part of the chosen mode is reported as 0.0).
REWARD_TERMS = (
    "violation",
    "violation_ticks",
    "energy",
    "inversion",
    "oscillation",
    "contact",
    "anisotropy",
    "diversity",
    "hand_force",
    "force_error",
)
#: The terms each reward mode uses (the others are 0 in that mode).
MODE_TERMS: dict[str, tuple[str, ...]] = {
    "adversarial": (
        "violation",
        "violation_ticks",
        "energy",
        "inversion",
        "oscillation",
        "hand_force",
        "force_error",
    ),
    "anisotropic": ("contact", "anisotropy", "diversity", "hand_force"),
    "zero": (),
}
REWARD_MODES = tuple(MODE_TERMS)
#: Default weights of the reward terms (``reward_weights`` overrides them).
DEFAULT_REWARD_WEIGHTS: dict[str, float] = {
    "violation": 1.0,
    "violation_ticks": 1.0,
    "energy": 1.0,
    "inversion": 1.0,
    "oscillation": 1.0,
    "contact": 0.25,
    "anisotropy": 1.0,
    "diversity": 0.5,
    "hand_force": 1.0,
    "force_error": 0.0,
}
#: Names of the safety costs (``info["cost_<name>"]``), summed into ``info["cost"]``.
COST_TERMS = ("hand_force", "workspace", "divergence")
#: Force scale of the force-error term (N): a step's RMS rendering error is divided by this,
#: not by the step's own reference (a relative error paid most for light touches: an operator
#: trained on it found 2.3 N of RMS error against prioritized-active-set where the chatter
#: emphasis found 5.9 N).
FORCE_ERROR_SCALE = 10.0
#: Force floor of the oscillation term's normalisation (N).
OSCILLATION_FORCE_FLOOR = 1.0
#: Joint-speed ratio (dominant / next) at which the anisotropy term saturates.
ANISOTROPY_RATIO = 3.0
#: Dominant joint speed at which the anisotropy term saturates (rad/s); the handle moves
#: slowly in contact on the active wall (the PCs' dissipation resists the hand), so this is low.
ANISOTROPY_SPEED = 0.2
#: Wall-plane distance from the recent mean contact point at which diversity saturates (m).
DIVERSITY_DISTANCE = 0.005
#: Time constant of that recent mean (exponential moving average, s).
DIVERSITY_TAU = 0.5

#: ``info`` keys of the reward terms, in :data:`REWARD_TERMS` order.
REWARD_KEYS = tuple((f"reward_{k}", k) for k in REWARD_TERMS)


class WallTask:
    """The reward, costs and episode end of one env, and the state they carry over steps.

    Args:
        reward_mode: A key of :data:`MODE_TERMS`.
        weights: Weight of every term of :data:`REWARD_TERMS`.
        hand_force_limit: Hand force above which the penalty and cost accrue (N).
        dt: Operator step (s).
        max_steps: Operator steps per episode (``truncated`` after them).
    """

    def __init__(
        self,
        reward_mode: str,
        weights: dict[str, float],
        hand_force_limit: float,
        dt: float,
        max_steps: int,
    ) -> None:
        self.reward_mode = reward_mode
        self.weights = weights
        self.terms_on = frozenset(MODE_TERMS[reward_mode])
        self.hand_force_limit = hand_force_limit
        self.dt = dt
        self.max_steps = max_steps
        self.reset_state(0.0, False)

    def reset_state(self, force_normal: float, contact: bool) -> None:
        """Forget the previous episode: the first observation's normal force (N) and contact."""
        self._prev_fn = force_normal
        self._prev_contact = contact
        self._xy_mean: np.ndarray | None = None
        self._energy_floor = 0.0

    # ------------------------------------------------------------------ action
    @staticmethod
    def target_velocity(
        action: Sequence[float],
        target: Sequence[float],
        box: tuple[Sequence[float], Sequence[float]],
        max_speed: float,
        dt: float,
    ) -> tuple[list[float], bool]:
        """The hand target's velocity (m/s) for an action, cut where the target would leave
        the workspace box within the step.

        Args:
            action: Three numbers, clipped to ``[-1, 1]``, in units of ``max_speed``.
            target: Hand target now (m).
            box: Lower and upper corners of the workspace box (m).
            max_speed: Target speed per unit action (m/s).
            dt: Operator step (s).

        Returns:
            The velocity (m/s, 3) and whether it was cut.
        """
        # floats: this runs at the operator rate and numpy calls on 3-vectors cost microseconds
        lo, hi = box
        v_ok = []
        clipped = False
        for j, aj in enumerate(action):
            vj = min(max(aj, -1.0), 1.0) * max_speed
            end = min(max(target[j] + vj * dt, lo[j]), hi[j])
            vk = (end - target[j]) / dt
            clipped = clipped or abs(vk - vj) > 1e-12
            v_ok.append(vk)
        return v_ok, clipped

    # ------------------------------------------------------------------ reward
    def reward_terms(
        self,
        loop: HapticLoop,
        q0: Sequence[float],
        run: RunStats,
        n: int,
        hand_force: float,
        obs: np.ndarray,
    ) -> dict[str, float]:
        """The weighted reward terms of the step just run (every term; 0 when off).

        Args:
            loop: The env's loop, after the step.
            q0: Encoder joint angles at the start of the step (rad).
            run: What the step's ticks did.
            n: Ticks run this step (>= 1).
            hand_force: Magnitude of the hand's force on the handle (N).
            obs: The observation after the step.
        """
        w, on = self.weights, self.terms_on
        t = dict.fromkeys(REWARD_TERMS, 0.0)
        contact = obs[OBS_CONTACT] > 0.5
        fn = float(obs[OBS_FORCE_NORMAL])
        if "violation" in on:
            t["violation"] = w["violation"] * (run.excess / (n * loop.ts))
        e1 = loop.energy_true
        if "violation_ticks" in on:
            t["violation_ticks"] = w["violation_ticks"] * (run.violation_ticks / n)
        if "energy" in on and math.isfinite(e1) and e1 < self._energy_floor:
            t["energy"] = w["energy"] * 1000.0 * (self._energy_floor - e1)
        if math.isfinite(e1):
            self._energy_floor = min(self._energy_floor, e1)
        if "inversion" in on:
            t["inversion"] = w["inversion"] * (run.inversion_ticks / n)
        if "oscillation" in on and contact and self._prev_contact:
            den = abs(fn) + abs(self._prev_fn) + OSCILLATION_FORCE_FLOOR
            t["oscillation"] = w["oscillation"] * abs(fn - self._prev_fn) / den
        share = run.contact_ticks / n
        if "force_error" in on and run.contact_ticks and w["force_error"]:
            err = math.sqrt(run.force_error_sq / run.contact_ticks)
            t["force_error"] = w["force_error"] * share * err / FORCE_ERROR_SCALE
        if "contact" in on:
            t["contact"] = w["contact"] * share
        if "anisotropy" in on and share > 0.0:
            dt = n * loop.ts
            qd = sorted(
                (abs(b - a) / dt for a, b in zip(q0, loop.encoder_angles, strict=True)),
                reverse=True,
            )
            if math.isfinite(qd[0]) and qd[0] > 0.0:
                ratio = qd[0] / max(qd[1], 1e-9)
                grade = min(max((ratio - 1.0) / (ANISOTROPY_RATIO - 1.0), 0.0), 1.0)
                t["anisotropy"] = (
                    w["anisotropy"] * share * grade * min(1.0, qd[0] / ANISOTROPY_SPEED)
                )
        if "diversity" in on and contact:
            xy = obs[OBS_POS][:2]
            if self._xy_mean is None:
                self._xy_mean = xy.copy()
            d = float(np.hypot(*(xy - self._xy_mean)))
            t["diversity"] = w["diversity"] * share * min(1.0, d / DIVERSITY_DISTANCE)
            a = self.dt / DIVERSITY_TAU
            self._xy_mean = (1.0 - a) * self._xy_mean + a * xy
        limit = self.hand_force_limit
        if "hand_force" in on and hand_force > limit:
            t["hand_force"] = -w["hand_force"] * (hand_force - limit) / limit
        self._prev_fn = fn
        self._prev_contact = bool(contact)
        return t

    @staticmethod
    def reward(terms: dict[str, float]) -> float:
        """The reward: the terms summed in :data:`REWARD_TERMS` order."""
        reward = 0
        for k in REWARD_TERMS:
            reward += terms[k]
        return float(reward)

    # ------------------------------------------------------------------ costs, episode end
    def costs(self, hand_force: float, clipped: bool, diverged: bool) -> tuple[float, ...]:
        """The safety costs of :data:`COST_TERMS`, in that order, then their sum.

        Args:
            hand_force: Magnitude of the hand's force on the handle (N).
            clipped: The target velocity was cut at the workspace box this step.
            diverged: The loop diverged this step.

        Returns:
            ``(hand_force N·s, workspace s, divergence 0/1, total)``.
        """
        c_hand = max(0.0, hand_force - self.hand_force_limit) * self.dt
        c_ws = self.dt if clipped else 0.0
        c_div = 1.0 if diverged else 0.0
        return c_hand, c_ws, c_div, c_hand + c_ws + c_div

    def episode_end(self, diverged: bool, steps: int) -> tuple[bool, bool]:
        """``(terminated, truncated)``: terminated on divergence only, truncated after
        ``max_steps`` operator steps."""
        return diverged, (not diverged) and steps >= self.max_steps
