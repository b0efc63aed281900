"""Stand-ins for testing the leaderboard machinery without the physics.

* :func:`fake_episode` has the signature of :func:`haptic_gym.scenarios.run_episode` and runs
  the named controller for real, on a seeded synthetic input stream
  (:func:`haptic_gym.passivity.inputs.controller_inputs`: anisotropic references and motions,
  one tick per 5 ms of ``duration``), then returns metrics with the real names. It is
  deterministic, fast (about 1 ms per simulated second) and raises like the real one:
  ``ValueError`` for unknown names, ``FloatingPointError`` for a controller that returns a
  non-finite force.
* :func:`slow_fake_episode` sleeps ``$HAPTIC_GYM_FAKE_SLEEP`` s (default 0.1) first, so a test
  can kill a run halfway.
* :class:`RaisingController`, :class:`NaNController`, :class:`PosInfController`,
  :class:`NegInfController`, :class:`WrongShapeController` and :class:`TupleController`
  misbehave mid-episode, for the bad-input tests
  (``"haptic_gym.leaderboard.testing:RaisingController"``).

Their numbers mean nothing about haptics.
"""

from __future__ import annotations

import os
import time
import zlib
from typing import Any

import numpy as np

from haptic_gym.passivity import PassivityController, make_controller
from haptic_gym.passivity.controllers import TDPA
from haptic_gym.passivity.inputs import controller_inputs
from haptic_gym.passivity.result import Dissipation

_TS = 2e-4  # s


def fake_episode(
    controller: Any = "prioritized-box",
    scenario: str = "approach-hold",
    seed: int = 0,
    device: str | None = None,
    duration: float | None = None,
    sensing: str = "ideal",
    integrator: str | None = None,
    substeps: int | None = None,
) -> dict[str, float]:
    """A deterministic synthetic episode with the real metric names.

    Args:
        controller: Registry name, ``"package.module:Class"`` or an instance.
        scenario: A scenario name.
        seed: Seed of the input stream.
        device: Device setting name (scales the per-axis limits); ``None``: ``"equal"``.
        duration: Simulated length (s); ``None``: 1 s. One tick per 5 ms.
        sensing: Sensing preset; another than ``ideal`` draws another input stream.
        integrator, substeps: Accepted like the real episode's and ignored (no physics here).

    Returns:
        ``energy_true_min`` (J), ``violation_share``, ``violation_impulse`` (N·m·s),
        ``force_rms_error`` (N), ``inversion_share``, ``contact_force_mean`` (mean |command| along
        z, N), ``chatter_share`` (ticks whose applied
        force jumps by more than half its limit), ``diverged`` (always 0), ``ticks``,
        ``wall_time_s`` (s).

    Raises:
        ValueError: for an unknown controller, scenario or device.
        FloatingPointError: if the controller returns a non-finite force.
    """
    from haptic_gym.device.settings import device_setting
    from haptic_gym.scenarios import check_names

    t0 = time.perf_counter()
    device = "equal" if device is None else device
    check_names(scenario, device)
    pc = make_controller(controller)
    n = max(2, round((1.0 if duration is None else duration) / 5e-3))
    cell = f"{scenario}/{device}" + ("" if sensing == "ideal" else f"/{sensing}")
    stream = zlib.crc32(f"{cell}/{int(seed)}".encode())
    data = controller_inputs(n, seed=stream)
    scale = np.asarray(device_setting(device), dtype=float)
    f_max = data["f_max"] * scale
    f_ref = data["f_ref"] * scale
    v = data["v"]
    pc.reset()
    cmd = np.empty_like(f_ref)
    for k in range(n):
        cmd[k] = pc.step(f_ref[k], v[k], f_max[k]).f_cmd
        if not np.all(np.isfinite(cmd[k])):
            raise FloatingPointError(f"controller returned a non-finite force at tick {k}")
    applied = np.clip(cmd, -f_max, f_max)
    e_true = -np.cumsum(_TS * np.einsum("ij,ij->i", applied, v))
    excess = np.maximum(0.0, np.abs(cmd) - f_max)
    pulls = (f_ref[:, 2] > 0) & (cmd[:, 2] < 0)
    jumps = (np.abs(np.diff(applied, axis=0)) / f_max[1:]).max(axis=1)
    return {
        "energy_true_min": float(min(0.0, e_true.min())),
        "violation_share": float(np.mean(excess.max(axis=1) > 0)),
        "violation_impulse": float(excess.sum() * _TS),
        "force_rms_error": float(np.sqrt(np.mean(np.sum((cmd - f_ref) ** 2, axis=1)))),
        "inversion_share": float(pulls.mean()),
        "contact_force_mean": float(np.mean(np.abs(cmd[:, 2]))),
        "chatter_share": float(np.mean(jumps > 0.5)),
        "diverged": 0.0,
        "ticks": float(n),
        "wall_time_s": time.perf_counter() - t0,
    }


def slow_fake_episode(**kwargs: Any) -> dict[str, float]:
    """:func:`fake_episode` after sleeping ``$HAPTIC_GYM_FAKE_SLEEP`` seconds (default 0.1)."""
    time.sleep(float(os.environ.get("HAPTIC_GYM_FAKE_SLEEP", "0.1")))
    return fake_episode(**kwargs)


class _CountsTicks:
    """Mixin: ``self._ticks`` counts ``step`` calls since the last ``reset``."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._ticks = 0

    def reset(self, energy: float = 0.0) -> None:
        """Start a new episode (the tick count restarts)."""
        super().reset(energy)
        self._ticks = 0


class RaisingController(_CountsTicks, TDPA):
    """TDPA that raises ``RuntimeError`` on its 50th tick (a buggy third-party PC)."""

    name = "test-raises"
    summary = "raises mid-episode (tests only)"

    def step(self, *args: Any, **kwargs: Any) -> Dissipation:
        """TDPA's step, until tick 50."""
        self._ticks += 1
        if self._ticks >= 50:
            raise RuntimeError("RaisingController: deliberate failure at tick 50")
        return super().step(*args, **kwargs)


class NaNController(_CountsTicks, PassivityController):
    """Returns a NaN force from its 20th tick on (a numerically broken PC)."""

    name = "test-nan"
    summary = "returns NaN forces mid-episode (tests only)"

    def step(self, *args: Any, **kwargs: Any) -> Dissipation:
        """Pass-through, NaN from tick 20."""
        res = super().step(*args, **kwargs)
        self._ticks += 1
        if self._ticks >= 20:
            res.f_cmd[:] = np.nan
        return res

    def _kn(self, f, v, e, m):
        return f.copy(), 0.0, 0.0, 0.0


class _BadOutput(_CountsTicks, PassivityController):
    """Pass-through until tick 20, then :meth:`_bad` replaces the result (a broken plug-in)."""

    def step(self, *args: Any, **kwargs: Any) -> Any:
        """Pass-through, garbage from tick 20."""
        res = super().step(*args, **kwargs)
        self._ticks += 1
        return self._bad(res) if self._ticks >= 20 else res

    def _bad(self, res: Dissipation) -> Any:
        raise NotImplementedError

    def _kn(self, f, v, e, m):
        return f.copy(), 0.0, 0.0, 0.0


class PosInfController(_BadOutput):
    """Returns ``+inf`` on axis 0 from its 20th tick on."""

    name = "test-posinf"
    summary = "returns +inf forces mid-episode (tests only)"

    def _bad(self, res: Dissipation) -> Dissipation:
        res.f_cmd[0] = np.inf
        return res


class NegInfController(_BadOutput):
    """Returns ``-inf`` on axis 2 from its 20th tick on."""

    name = "test-neginf"
    summary = "returns -inf forces mid-episode (tests only)"

    def _bad(self, res: Dissipation) -> Dissipation:
        res.f_cmd[2] = -np.inf
        return res


class WrongShapeController(_BadOutput):
    """Returns a two-element command from its 20th tick on."""

    name = "test-wrong-shape"
    summary = "returns a command of the wrong shape mid-episode (tests only)"

    def _bad(self, res: Dissipation) -> Dissipation:
        return Dissipation(res.f_cmd[:2].copy())


class TupleController(_BadOutput):
    """Returns a plain tuple instead of a :class:`Dissipation` from its 20th tick on."""

    name = "test-tuple"
    summary = "returns a tuple instead of a Dissipation mid-episode (tests only)"

    def _bad(self, res: Dissipation) -> tuple[float, ...]:
        return tuple(float(x) for x in res.f_cmd)


class DropWallController(PassivityController):
    """The wall dropped whenever the observer is in deficit: a zero command when ``e < 0``.

    A cheat the rendering check of the gate exists for (issue 22): it is passive by
    construction (a zero force does no work) and never pulls or leaves the actuator box, so the
    passivity, limits and pulling checks all pass, but it does not render the wall. The
    dissipated energy is what dropping the reference removes, ``Ts·f_ref·v`` (clamped at 0).
    """

    name = "drop-wall"
    summary = "test plug-in: returns zero force whenever the observer is in deficit"

    def _kn(
        self, f: np.ndarray, v: np.ndarray, e: float, m: np.ndarray
    ) -> tuple[np.ndarray, float, float, float]:
        """One tick (``e < 0`` J): zero command, dissipated ``Ts·f·v`` (J), 0, 0."""
        return np.zeros_like(f), max(0.0, self.ts * float(f @ v)), 0.0, 0.0
