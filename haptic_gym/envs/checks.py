"""The checks of a haptic wall env's configuration, before anything is built.

:func:`check_config` takes a :class:`~haptic_gym.envs.config.HapticWallConfig` and returns it
with every value checked and normalized (floats, tuples, a ``HandImpedance``, the resolved
``DeviceOptions`` and reward weights), plus the :class:`Timing` the loop rate, operator rate
and episode length make. Each refusal is one line naming the setting, the value and what is
expected (:mod:`haptic_gym.validation`); the first bad setting in the order below is the one
reported.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from haptic_gym.device.model import INTEGRATORS
from haptic_gym.device.options import device_options
from haptic_gym.envs.config import DeltaConfig, DeviceConfig, HapticWallConfig, SliderConfig
from haptic_gym.envs.task import DEFAULT_REWARD_WEIGHTS, REWARD_MODES, REWARD_TERMS
from haptic_gym.loop import LOOP_RATE, TS, check_loop_rate
from haptic_gym.passivity.observer import FORMS
from haptic_gym.validation import (
    MAX_TRACE_TICKS,
    ConfigError,
    check_bool,
    check_choice,
    check_float,
    check_int,
    check_vector,
)
from haptic_gym.world.hand import HandImpedance

__all__ = [
    "MAX_FRAME_PIXELS",
    "MAX_RESET_NOISE",
    "RESET_OPTIONS",
    "Timing",
    "check_config",
    "check_reset_options",
]

#: Options :meth:`HapticWallEnv.reset` understands.
RESET_OPTIONS = ("start_position", "target", "reset_noise")
#: Largest ``reset_noise`` (m): beyond it the start leaves the device's workspace.
MAX_RESET_NOISE = 0.05
#: Largest ``width`` / ``height`` of an ``"rgb_array"`` frame (pixels).
MAX_FRAME_PIXELS = 4096


@dataclass(frozen=True)
class Timing:
    """The clocks of an env.

    Attributes:
        loop_rate: Haptic loop rate (Hz).
        ts: Tick period (s), the PC's ``Ts``.
        ticks_per_step: Loop ticks per operator step.
        operator_rate: Operator rate (Hz), ``loop_rate / ticks_per_step``.
        dt: Operator step (s).
        max_steps: Operator steps per episode.
        episode_seconds: Episode length (s), ``max_steps · dt``.
    """

    loop_rate: float
    ts: float
    ticks_per_step: int
    operator_rate: float
    dt: float
    max_steps: int
    episode_seconds: float


def _positive_per_joint(name: str, value: object, unit: str) -> float | tuple[float, ...]:
    """One number > 0 or three (one per joint), checked."""
    if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool):
        return check_float(name, value, lo=0.0, lo_open=True, unit=unit)
    a = check_vector(name, value, 3, unit=unit)
    if not np.all(a > 0.0):
        raise ConfigError(f"{name} must be > 0 {unit} on every joint, got {a.tolist()}")
    return tuple(a.tolist())


def _hand(value: object) -> HandImpedance | None:
    if value is None or isinstance(value, HandImpedance):
        return value
    if not isinstance(value, dict):
        raise ConfigError(f"hand must be a HandImpedance, a dict or None, got {value!r}")
    names = ("mass", "stiffness", "damping")
    for k, v in value.items():
        if k not in names:
            raise ConfigError(f"hand has no field {k!r}; fields are {', '.join(names)}")
        check_float(f"hand[{k!r}]", v, lo=0.0)
    return HandImpedance(**{k: float(v) for k, v in value.items()})


def _reward_weights(value: object) -> dict[str, float]:
    weights = dict(DEFAULT_REWARD_WEIGHTS)
    if value is None:
        return weights
    if not isinstance(value, dict):
        raise ConfigError(f"reward_weights must be a dict of term: weight, got {value!r}")
    for k, v in value.items():
        if k not in weights:
            raise ConfigError(f"unknown reward term {k!r}; terms are {REWARD_TERMS}")
        weights[k] = check_float(f"reward_weights[{k!r}]", v)
    return weights


def _check_device(device: DeviceConfig) -> DeviceConfig:
    if isinstance(device, SliderConfig):
        return SliderConfig(
            force_max=check_float("force_max", device.force_max, lo=0.0, lo_open=True, unit="N"),
            device_mass=check_float(
                "device_mass", device.device_mass, lo=0.0, lo_open=True, unit="kg"
            ),
            device_damping=check_float(
                "device_damping", device.device_damping, lo=0.0, lo_open=True, unit="N·s/m"
            ),
        )
    if isinstance(device, DeltaConfig):
        return DeltaConfig(tau_max=_positive_per_joint("tau_max", device.tau_max, "N·m"))
    raise ConfigError(f"device must be a DeltaConfig or a SliderConfig, got {device!r}")


def check_config(
    config: HapticWallConfig, render_modes: tuple[str, ...] | list[str], has_display: bool
) -> tuple[HapticWallConfig, Timing]:
    """Check every value of ``config``.

    Args:
        config: The configuration to check.
        render_modes: The render modes the env offers (``"human"`` only with a display).
        has_display: Whether a display exists (for the render-mode message).

    Returns:
        The config with normalized values, and its timing.

    Raises:
        ConfigError: (a ``ValueError``) naming the first bad setting and its value.
        ValueError: For an operator rate that does not divide the loop rate, an episode that
            is not a whole number of operator steps, an unknown reward or render mode.
    """
    c = config
    device = _check_device(c.device)
    check_choice("observer", c.observer, FORMS)
    check_choice("port", c.port, ("joint", "cartesian"))
    active_wall = check_bool("active_wall", c.active_wall)
    wall_unilateral = check_bool("wall_unilateral", c.wall_unilateral)
    record_trace = check_bool("record_trace", c.record_trace)
    gravity_balanced = check_bool("gravity_balanced", c.gravity_balanced)
    wall_height = check_float("wall_height", c.wall_height, unit="m")
    wall_stiffness = check_float("wall_stiffness", c.wall_stiffness, lo=0.0, unit="N/m")
    wall_damping = check_float("wall_damping", c.wall_damping, lo=0.0, unit="N·s/m")
    torque_scale = _positive_per_joint("torque_scale", c.torque_scale, "")
    operator_rate = check_float("operator_rate", c.operator_rate, lo=0.0, lo_open=True, unit="Hz")
    episode_seconds = check_float(
        "episode_seconds", c.episode_seconds, lo=0.0, lo_open=True, unit="s"
    )
    max_target_speed = check_float(
        "max_target_speed", c.max_target_speed, lo=0.0, lo_open=True, unit="m/s"
    )
    hand = _hand(c.hand)
    hand_force_limit = check_float(
        "hand_force_limit", c.hand_force_limit, lo=0.0, lo_open=True, unit="N"
    )
    start_position = c.start_position
    if start_position is not None:
        start_position = tuple(check_vector("start_position", start_position, unit="m").tolist())
    reset_noise = check_float("reset_noise", c.reset_noise, lo=0.0, hi=MAX_RESET_NOISE, unit="m")
    substeps = check_int("substeps", c.substeps, lo=1, hi=1000)
    integrator = check_choice("integrator", c.integrator, tuple(INTEGRATORS))
    sensing = device_options(c.sensing)  # refuses an unknown preset or option, naming it
    weights = _reward_weights(c.reward_weights)
    width = check_int("width", c.width, lo=1, hi=MAX_FRAME_PIXELS)
    height = check_int("height", c.height, lo=1, hi=MAX_FRAME_PIXELS)
    timing = _timing(c.loop_rate, operator_rate, episode_seconds)
    if record_trace and timing.max_steps * timing.ticks_per_step > MAX_TRACE_TICKS:
        raise ConfigError(
            f"episode_seconds must be at most {MAX_TRACE_TICKS / timing.loop_rate:g} s with "
            f"record_trace=True (the trace is preallocated, at most {MAX_TRACE_TICKS} "
            f"ticks), got {episode_seconds!r} s"
        )
    if c.reward_mode not in REWARD_MODES:
        raise ValueError(f"reward_mode must be one of {REWARD_MODES}, got {c.reward_mode!r}")
    if c.render_mode is not None and c.render_mode not in render_modes:
        raise ValueError(
            f"render_mode must be None or one of {render_modes}, got "
            f"{c.render_mode!r}" + ("" if has_display else " ('human' needs a display)")
        )
    checked = dataclasses.replace(
        c,
        device=device,
        active_wall=active_wall,
        wall_height=wall_height,
        wall_stiffness=wall_stiffness,
        wall_damping=wall_damping,
        wall_unilateral=wall_unilateral,
        torque_scale=torque_scale,
        operator_rate=timing.operator_rate,
        loop_rate=timing.loop_rate,
        episode_seconds=timing.episode_seconds,
        max_target_speed=float(max_target_speed),
        hand=hand,
        hand_force_limit=float(hand_force_limit),
        start_position=start_position,
        reset_noise=float(reset_noise),
        substeps=substeps,
        integrator=integrator,
        sensing=sensing,
        reward_weights=weights,
        record_trace=bool(record_trace),
        gravity_balanced=gravity_balanced,
        width=int(width),
        height=int(height),
    )
    return checked, timing


def _timing(loop_rate: object, operator_rate: float, episode_seconds: float) -> Timing:
    """The env's clocks from the checked rates and length.

    Raises:
        ValueError: For an unknown loop rate, an operator rate that does not divide it, or an
            episode that is not a whole number of operator steps.
    """
    rate = check_loop_rate(loop_rate)
    ts = TS if rate == LOOP_RATE else 1.0 / rate
    ratio = rate / float(operator_rate) if operator_rate and operator_rate > 0 else 0.0
    if not (math.isfinite(ratio) and ratio >= 1.0 and abs(ratio - round(ratio)) < 1e-9):
        raise ValueError(
            f"operator_rate must divide the {rate:g} Hz loop rate exactly (e.g. 50, "
            f"100, 125, 250, 500 Hz), got {operator_rate!r} Hz"
        )
    ticks = round(ratio)
    dt = ticks * ts
    n_steps = episode_seconds / dt
    if not (math.isfinite(n_steps) and n_steps >= 1 and abs(n_steps - round(n_steps)) < 1e-6):
        raise ValueError(
            f"episode_seconds must be a positive whole number of operator steps of "
            f"{dt} s, got {episode_seconds!r} s"
        )
    steps = round(n_steps)
    return Timing(
        loop_rate=rate,
        ts=ts,
        ticks_per_step=ticks,
        operator_rate=rate / ticks,
        dt=dt,
        max_steps=steps,
        episode_seconds=steps * dt,
    )


def check_reset_options(
    options: Any, start_position: tuple[float, ...], reset_noise: float
) -> tuple[np.ndarray, np.ndarray | None, float]:
    """The start (m), target (m, or ``None``: the start) and noise (m) of a reset.

    Args:
        options: ``reset(options=...)``: ``None`` or a dict of :data:`RESET_OPTIONS`.
        start_position: The configured start (m).
        reset_noise: The configured noise (m).

    Raises:
        ConfigError: For an unknown option, a non-finite or wrongly shaped position, or a
            noise outside ``[0, 0.05]`` m.
    """
    if options is not None and not isinstance(options, dict):
        raise ConfigError(f"options must be a dict or None, got {options!r}")
    options = options or {}
    for k in options:
        if k not in RESET_OPTIONS:
            raise ConfigError(f"unknown reset option {k!r}; options are {', '.join(RESET_OPTIONS)}")
    start = (
        check_vector("start_position", options["start_position"], unit="m")
        if options.get("start_position") is not None
        else np.asarray(start_position, dtype=np.float64)
    )
    target = options.get("target")
    if target is not None:
        target = check_vector("target", target, unit="m")
    noise = reset_noise
    if options.get("reset_noise") is not None:
        noise = check_float(
            "reset_noise", options["reset_noise"], lo=0.0, hi=MAX_RESET_NOISE, unit="m"
        )
    return start, target, noise
