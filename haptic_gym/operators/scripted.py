"""Scripted operators that reproduce the paper's experiments (and a few more)."""

from __future__ import annotations

import math

import numpy as np

from haptic_gym.operators.base import ScriptedOperator

_ZERO = np.zeros(3)


class ApproachHold(ScriptedOperator):
    """Reach the wall along ``-z``, then press with a steady force and hold.

    Args:
        force: Nominal press (N) through the hand spring; the hold target sits
            ``force / hand_stiffness`` below the contact point. Drawn ±10 % per episode.
        approach_speed: Approach speed (m/s), drawn ±10 %.
        **kw: :class:`ScriptedOperator` arguments.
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
        **kw: :class:`ApproachHold` arguments.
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


#: Scripted operators by name.
SCRIPTED = {
    cls.name: cls for cls in (ApproachHold, SlideAnisotropic, ContactCompare, Tap, SmoothRandom)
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
