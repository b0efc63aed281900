"""Scripted operators that reproduce the paper's experiments (and a few more)."""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from haptic_gym.envs.observation import OBS_POS, OBS_TARGET
from haptic_gym.operators.base import ScriptedOperator
from haptic_gym.world.hand import ForceRegulatingHand

_ZERO = np.zeros(3)


class ApproachHold(ScriptedOperator):
    """Reach the wall along ``-z``, then press with a steady force and hold.

    Args:
        force: Nominal press (N) through the hand spring; the hold target sits
            ``force / hand_stiffness`` below the contact point. Drawn ±10 % per episode.
        approach_speed: Approach speed (m/s), drawn ±10 %.
        **kw (Any): :class:`ScriptedOperator` arguments.
    """

    name = "approach-hold"

    def __init__(self, force: float = 10.0, approach_speed: float = 0.05, **kw) -> None:
        super().__init__(**kw)
        self.force_nominal = float(force)
        self.speed_nominal = float(approach_speed)
        self.force = self.force_nominal
        self.speed = self.speed_nominal

    def draw(self, rng: np.random.Generator) -> None:
        self.force = self.force_nominal * rng.uniform(0.9, 1.1)
        self.speed = self.speed_nominal * rng.uniform(0.9, 1.1)

    def hold_point(self) -> np.ndarray:
        """Target of the hold (m)."""
        assert self.home is not None and self.contact_z is not None
        return np.array([self.home[0], self.home[1], self.contact_z - self.depth_for(self.force)])

    def plan(self, obs):
        if self.contact_z is None:
            return self.approach(obs, self.speed)
        return self.hold_point(), _ZERO


class SlideAnisotropic(ApproachHold):
    """Experiment 1: reach the wall, press, then slide on the wall's plane back and forth along
    the direction that drives joint 1 harder than the others.

    For this Delta (leg 1 in the ``+x`` half-plane) a slide along ``x`` at the wall drives
    ``q̇_1`` twice as hard as ``q̇_2`` and ``q̇_3`` (checked in the tests against the Jacobian).

    Args:
        amplitude: Slide amplitude (m), drawn ±10 %.
        frequency: Slide frequency (Hz), drawn ±10 %.
        direction: Unit slide direction in the wall plane.
        settle: Hold time before sliding (s).
        **kw (Any): :class:`ApproachHold` arguments.
    """

    name = "slide-anisotropic"

    def __init__(
        self,
        amplitude: float = 0.03,
        frequency: float = 1.5,
        direction: tuple[float, float] = (1.0, 0.0),
        settle: float = 0.3,
        force: float = 10.0,
        **kw,
    ) -> None:
        super().__init__(force=force, **kw)
        d = np.array([direction[0], direction[1], 0.0])
        self.direction = d / np.linalg.norm(d)
        self.amplitude_nominal, self.frequency_nominal = float(amplitude), float(frequency)
        self.amplitude, self.frequency = self.amplitude_nominal, self.frequency_nominal
        self.settle = float(settle)

    def draw(self, rng):
        super().draw(rng)
        self.amplitude = self.amplitude_nominal * rng.uniform(0.9, 1.1)
        self.frequency = self.frequency_nominal * rng.uniform(0.9, 1.1)

    def plan(self, obs):
        if self.contact_z is None:
            return self.approach(obs, self.speed)
        s = self.t - self.contact_t - self.settle
        if s <= 0.0:
            return self.hold_point(), _ZERO
        w = 2.0 * math.pi * self.frequency
        return (
            self.hold_point() + self.amplitude * math.sin(w * s) * self.direction,
            self.amplitude * w * math.cos(w * s) * self.direction,
        )


class ContactCompare(ApproachHold):
    """Experiment 3: press into the wall with a firm, steady push (25 N nominal) and hold, the
    contact task the paper compares PCs on (it reports ~17 N for norm-limited, ~25 N for
    prioritized)."""

    name = "contact-compare"

    def __init__(self, force: float = 25.0, **kw) -> None:
        super().__init__(force=force, **kw)


class Tap(ApproachHold):
    """Repeatedly enter and leave the wall: after the first contact the target swings between
    ``lift`` above the surface and the press depth, with period ``period`` s (drawn ±10 %)."""

    name = "tap"

    def __init__(self, period: float = 0.5, lift: float = 0.01, force: float = 10.0, **kw):
        super().__init__(force=force, **kw)
        self.period_nominal = float(period)
        self.period = self.period_nominal
        self.lift = float(lift)

    def draw(self, rng):
        super().draw(rng)
        self.period = self.period_nominal * rng.uniform(0.9, 1.1)

    def plan(self, obs):
        if self.contact_z is None:
            return self.approach(obs, self.speed)
        s = self.t - self.contact_t
        top = self.contact_z + self.lift
        bottom = self.contact_z - self.depth_for(self.force)
        u = 0.5 - 0.5 * math.cos(2.0 * math.pi * s / self.period)  # 0 at the top, 1 at the bottom
        p = self.hold_point()
        p[2] = top + (bottom - top) * u
        return p, _ZERO


class SmoothRandom(ApproachHold):
    """Band-limited random hand motion around a press: a sum of ``n_waves`` sinusoids per axis
    (0.2–2 Hz, random amplitude and phase), in and out of contact, different for every seed."""

    name = "smooth-random"

    def __init__(
        self,
        n_waves: int = 4,
        lateral: float = 0.02,
        vertical: float = 0.02,
        force: float = 8.0,
        **kw,
    ):
        super().__init__(force=force, **kw)
        self.n_waves = int(n_waves)
        self.lateral, self.vertical = float(lateral), float(vertical)

    def draw(self, rng):
        super().draw(rng)
        n = self.n_waves
        self.freq = rng.uniform(0.2, 2.0, (3, n))
        self.phase = rng.uniform(0.0, 2 * math.pi, (3, n))
        amp = rng.uniform(0.0, 1.0, (3, n))
        amp /= amp.sum(axis=1, keepdims=True)
        self.amp = amp * np.array([[self.lateral], [self.lateral], [self.vertical]])

    def plan(self, obs):
        if self.contact_z is None:
            return self.approach(obs, self.speed)
        s = self.t - self.contact_t
        w = 2.0 * math.pi * self.freq
        arg = w * s + self.phase
        off = (self.amp * (np.sin(arg) - np.sin(self.phase))).sum(axis=1)
        vel = (self.amp * w * np.cos(arg)).sum(axis=1)
        return self.hold_point() + off, vel


class PaperProtocol(ScriptedOperator):
    """The paper's experiments as a person runs them: approach, enter, move in the contact, exit.

    Phases (times from the first contact):

    1. *approach*: the hand target moves down along ``-z`` at ``approach_speed`` until the
       handle touches the wall;
    2. *enter* (``settle`` s): the person pushes into the wall with the force-seeking push of
       :class:`~haptic_gym.world.hand.ForceRegulatingHand` (set-point ``force``);
    3. *in contact* (``motion_time`` s): the push goes on, and the hand slides on the wall's
       plane along ``direction`` (``x(s) = amplitude · sin(2π·frequency·s)``; ``amplitude = 0``
       is a still hold);
    4. *exit*: the person lets go of the push and lifts the hand at ``exit_speed`` to ``lift``
       above the contact point, where it stays.

    The push is regulated on the force the person feels, the grasp spring's
    ``K (z - z_target)`` read from the observed handle and target, late by the hand model's
    ``delay``: no depth is scripted, so the level the wall receives is not pinned.

    Args:
        force: Set-point of the push (N), drawn ±10 % per episode.
        amplitude: Slide amplitude on the wall's plane (m), drawn ±10 %; 0 for a hold.
        frequency: Slide frequency (Hz), drawn ±10 %.
        direction: Slide direction in the wall plane (normalized).
        settle: Push time before the slide (s).
        motion_time: Duration of the in-contact phase (s).
        exit_speed: Lift speed of the exit (m/s).
        lift: Final height of the target above the contact point (m).
        approach_speed: Approach speed (m/s), drawn ±10 %.
        bandwidth: Bandwidth of the person's force loop (Hz).
        delay: Latency of the person's force loop (s).
        **kw (Any): :class:`ScriptedOperator` arguments.

    Raises:
        ValueError: For a zero slide direction or a negative duration, amplitude or speed.
    """

    name = "paper-protocol"

    def __init__(
        self,
        force: float = 10.0,
        amplitude: float = 0.0,
        frequency: float = 1.5,
        direction: tuple[float, float] = (1.0, 0.0),
        settle: float = 0.5,
        motion_time: float = 2.0,
        exit_speed: float = 0.2,
        lift: float = 0.01,
        approach_speed: float = 0.05,
        bandwidth: float = 1.5,
        delay: float = 0.06,
        **kw,
    ) -> None:
        super().__init__(**kw)
        self.hand = ForceRegulatingHand(float(force), float(bandwidth), float(delay))
        for label, v in (
            ("amplitude", amplitude),
            ("settle", settle),
            ("motion_time", motion_time),
            ("lift", lift),
        ):
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"paper protocol {label} must be finite and >= 0, got {v!r}")
        for label, v in (
            ("frequency", frequency),
            ("exit_speed", exit_speed),
            ("approach_speed", approach_speed),
        ):
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"paper protocol {label} must be finite and > 0, got {v!r}")
        d = np.array([direction[0], direction[1], 0.0], dtype=float)
        norm = float(np.linalg.norm(d))
        if not (math.isfinite(norm) and norm > 0.0):
            raise ValueError(f"slide direction must be a nonzero 2-vector, got {direction!r}")
        self.direction = d / norm
        self.nominal = (float(force), float(amplitude), float(frequency), float(approach_speed))
        self.force, self.amplitude, self.frequency, self.speed = self.nominal
        self.settle, self.motion_time = float(settle), float(motion_time)
        self.exit_speed, self.lift = float(exit_speed), float(lift)
        self._lag = max(0, round(self.hand.delay / self.dt))
        self._felt: deque[float] = deque()
        self._z = 0.0

    def draw(self, rng: np.random.Generator) -> None:
        f, a, fr, sp = self.nominal
        self.force = f * rng.uniform(0.9, 1.1)
        self.amplitude = a * rng.uniform(0.9, 1.1)
        self.frequency = fr * rng.uniform(0.9, 1.1)
        self.speed = sp * rng.uniform(0.9, 1.1)
        self.hand = ForceRegulatingHand(self.force, self.hand.bandwidth, self.hand.delay)
        self._felt = deque([0.0] * (self._lag + 1), maxlen=self._lag + 1)

    @property
    def exit_time(self) -> float:
        """Time after the first contact at which the person lets go (s)."""
        return self.settle + self.motion_time

    def phase(self) -> str:
        """``"approach"``, ``"enter"``, ``"contact"`` or ``"exit"`` at the operator's time."""
        if self.contact_t is None:
            return "approach"
        s = self.t - self.contact_t
        if s < self.settle:
            return "enter"
        return "contact" if s < self.exit_time else "exit"

    def plan(self, obs):
        if self.contact_z is None:
            self._z = float(obs[OBS_TARGET][2])
            return self.approach(obs, self.speed)
        assert self.home is not None and self.contact_t is not None
        # the press the person feels: the grasp spring, late by their latency
        self._felt.append(self.hand_stiffness * float(obs[OBS_POS][2] - obs[OBS_TARGET][2]))
        s = self.t - self.contact_t
        p = np.array([self.home[0], self.home[1], 0.0])
        v = np.zeros(3)
        if s < self.exit_time:
            rate = self.hand.target_rate(self._felt[0], self.hand_stiffness)
            self._z += rate * self.dt
            v[2] = rate
            u = s - self.settle
            if u > 0.0 and self.amplitude > 0.0:
                w = 2.0 * math.pi * self.frequency
                p += self.amplitude * math.sin(w * u) * self.direction
                v += self.amplitude * w * math.cos(w * u) * self.direction
        else:
            top = self.contact_z + self.lift
            if self._z < top:
                self._z = min(top, self._z + self.exit_speed * self.dt)
                v[2] = self.exit_speed
        p[2] = self._z
        return p, v


#: Scripted operators by name.
SCRIPTED = {
    cls.name: cls
    for cls in (ApproachHold, SlideAnisotropic, ContactCompare, Tap, SmoothRandom, PaperProtocol)
}


def make_operator(name: str, **kwargs) -> ScriptedOperator:
    """A scripted operator by name.

    Raises:
        ValueError: for an unknown name, listing the known ones.
    """
    try:
        cls = SCRIPTED[name]
    except KeyError:
        raise ValueError(
            f"unknown operator {name!r}; known operators: {', '.join(SCRIPTED)}"
        ) from None
    return cls(**kwargs)
