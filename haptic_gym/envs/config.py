"""The configuration of a haptic wall env: one frozen record, the device kind inside it.

:class:`HapticWallConfig` holds every setting of :class:`~haptic_gym.envs.haptic_wall.
HapticWallEnv` with today's defaults; its ``device`` field is the hardware, a
:class:`DeltaConfig` (``HapticWall-v0``) or a :class:`SliderConfig` (``HapticSlider-v0``),
each with the settings only that device has. Overrides are flat keyword arguments, as
``gym.make`` passes them::

    cfg = default_config("slider").replace(wall_stiffness=5000.0, force_max=20.0)
    env = HapticWallEnv(config=cfg, episode_seconds=1.0)   # overrides on top of cfg

A key is looked up among the env's settings, then among the device's; an unknown one is
refused by :func:`apply_overrides`, naming it and listing the known ones. Nothing here checks
values: :mod:`haptic_gym.envs.checks` does, when an env is built.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar

from haptic_gym.device.actuators import TAU_MAX
from haptic_gym.device.slider import SLIDER_DAMPING, SLIDER_FORCE_MAX, SLIDER_MASS
from haptic_gym.envs.defaults import DEFAULT_CONTROLLER as _DEFAULT_CONTROLLER
from haptic_gym.loop import DEFAULT_INTEGRATOR, DEFAULT_SUBSTEPS, LOOP_RATE
from haptic_gym.validation import ConfigError
from haptic_gym.world.wall import PAPER_DAMPING, PAPER_STIFFNESS

__all__ = [
    "DEFAULT_CONTROLLER",
    "DEVICES",
    "DeltaConfig",
    "HapticWallConfig",
    "SliderConfig",
    "UnknownSettingError",
    "apply_overrides",
    "default_config",
]

#: Default stabilizer (defined in ``haptic_gym.envs.defaults``, which imports nothing, so
#: that the command line reads it without loading the loop).
DEFAULT_CONTROLLER = _DEFAULT_CONTROLLER


class UnknownSettingError(ConfigError, TypeError):
    """A keyword the env does not have (a ``TypeError`` too, as Python's own would be)."""


@dataclass(frozen=True)
class DeltaConfig:
    """The 3-DoF Delta haptic device (``envs/delta.xml``): three hinge motors.

    Attributes:
        tau_max: Nominal joint torque limits (N·m), one number or three.
    """

    kind: ClassVar[str] = "delta"
    tau_max: float | tuple[float, float, float] = TAU_MAX


@dataclass(frozen=True)
class SliderConfig:
    """The 1-DoF slider haptic device (``envs/slider.xml``): one carriage, one linear motor.

    Attributes:
        force_max: Motor force limit (N), > 0.
        device_mass: Moving mass without the hand (kg), > 0.
        device_damping: Physical damping ``b`` of the slide (N·s/m), > 0.
    """

    kind: ClassVar[str] = "slider"
    force_max: float = SLIDER_FORCE_MAX
    device_mass: float = SLIDER_MASS
    device_damping: float = SLIDER_DAMPING


#: The device kinds, by name: ``device="slider"`` is ``SliderConfig()``.
DEVICES: dict[str, type[DeltaConfig] | type[SliderConfig]] = {
    "delta": DeltaConfig,
    "slider": SliderConfig,
}
DeviceConfig = DeltaConfig | SliderConfig


@dataclass(frozen=True)
class HapticWallConfig:
    """Every setting of a haptic wall env (SI units); the defaults are the benchmark's.

    ``HapticWallEnv``'s docstring says what each does; ``docs/env.md`` has the measurements
    behind the defaults.

    Attributes:
        device: The hardware: :class:`DeltaConfig` (default, ``HapticWall-v0``) or
            :class:`SliderConfig` (``HapticSlider-v0``); as an override also a kind's name,
            ``"delta"`` or ``"slider"``.
        controller: Passivity controller: a name of ``haptic_gym.passivity.list_controllers()``,
            ``"package.module:Class"``, an instance (its ``ts`` must be the loop's tick period;
            shared by every env built from this config), or ``None`` (= ``"none"``).
        observer: ``"displacement"`` (default, sampled-data exact) or ``"power"``; used when
            ``controller`` is a name.
        port: ``"joint"`` (default: exact per-actuator limits) or ``"cartesian"``.
        active_wall: Flip the wall damping's sign (the paper's destabilizing wall; the
            default, as in every benchmark result). ``False`` renders the passive wall.
        wall_height: Wall surface height (m, base frame).
        wall_stiffness: ``K`` (N/m).
        wall_damping: ``b`` (N·s/m), >= 0 (the sign is set by ``active_wall``).
        wall_unilateral: The wall never pulls (force clamped at 0).
        torque_scale: Per-joint factor on the motor limits, one number or three (a motor
            preset's scales, :data:`haptic_gym.device.settings.MOTOR_PRESETS`; the paper's
            Experiment 2 is ``(1, 1/3, 1)``). On the slider only the third entry acts.
        operator_rate: Operator (agent) rate (Hz); must divide the loop rate exactly.
        loop_rate: Haptic loop rate (Hz), one of :data:`haptic_gym.loop.LOOP_RATES` (default
            5000; other rates are for update-rate studies such as ``haptic-gym zwidth
            --rate``). Below 5 kHz a tick runs ``substeps · 5000/loop_rate`` physics steps,
            so the physics step stays the converged ``0.2 ms / substeps``; at 10 kHz it is
            the 0.1 ms tick over ``substeps``. ``delay_ticks`` of ``sensing`` counts ticks.
        episode_seconds: Episode length (s); must be a whole number of operator steps.
        max_target_speed: Hand-target speed per unit action (m/s).
        hand: :class:`~haptic_gym.world.hand.HandImpedance` or a dict of its fields (mass kg,
            stiffness N/m, damping N·s/m); ``None`` = the default hand.
        hand_force_limit: Hand force above which ``cost_hand_force`` accrues (N).
        start_position: Handle start (m); ``None`` = home ``(0, 0, -0.15)``.
        reset_noise: Half-width of the uniform noise added to the start position (m), drawn
            from the env's ``np_random``; the target starts on the handle.
        substeps: Physics substeps per 0.2 ms tick (default 1, from the convergence study).
        integrator: MuJoCo integrator (default ``"RK4"``, from the convergence study).
        sensing: Sensing and actuation: ``"ideal"`` (default: exact encoders, backward
            difference, no friction beyond the joints' damping, no amplifier lag or delay),
            ``"realistic"`` (encoder quantum, filtered velocity, Coulomb friction, amplifier
            lag, one tick of delay; :mod:`haptic_gym.device.options`), a dict of overrides
            or a ``DeviceOptions``. On the slider, rotary quantities are read through its
            drum radius (:data:`haptic_gym.device.slider.LEVER`).
        reward_mode: ``"adversarial"``, ``"anisotropic"`` or ``"zero"``.
        reward_weights: Weights of the reward terms (dict, missing = the default in
            :data:`haptic_gym.envs.task.DEFAULT_REWARD_WEIGHTS`).
        record_trace: Record the per-tick trace of every episode.
        gravity_balanced: Device links gravity-compensated (default) or not.
        render_mode: ``None``, ``"rgb_array"`` (``mujoco.Renderer``, headless via EGL) or
            ``"human"`` (``mujoco.viewer``, needs a display).
        width: Frame width for ``"rgb_array"`` (pixels, at most 4096).
        height: Frame height for ``"rgb_array"`` (pixels, at most 4096).
    """

    device: DeviceConfig = field(default_factory=DeltaConfig)
    controller: Any = DEFAULT_CONTROLLER
    observer: str = "displacement"
    port: str = "joint"
    active_wall: bool = True
    wall_height: float = -0.17
    wall_stiffness: float = PAPER_STIFFNESS
    wall_damping: float = PAPER_DAMPING
    wall_unilateral: bool = True
    torque_scale: float | tuple[float, float, float] = 1.0
    operator_rate: float = 250.0
    loop_rate: float = LOOP_RATE
    episode_seconds: float = 4.0
    max_target_speed: float = 1.0
    hand: Any = None
    hand_force_limit: float = 40.0
    start_position: tuple[float, float, float] | None = None
    reset_noise: float = 0.002
    substeps: int = DEFAULT_SUBSTEPS
    integrator: str = DEFAULT_INTEGRATOR
    sensing: Any = "ideal"
    reward_mode: str = "adversarial"
    reward_weights: Mapping[str, float] | None = None
    record_trace: bool = False
    gravity_balanced: bool = True
    render_mode: str | None = None
    width: int = 480
    height: int = 480

    def replace(self, **overrides: Any) -> HapticWallConfig:
        """A copy with ``overrides`` applied (:func:`apply_overrides`)."""
        return apply_overrides(self, overrides)

    def to_kwargs(self) -> dict[str, Any]:
        """The flat keyword arguments that rebuild this config from the defaults (the device
        as its kind's name plus its own settings)."""
        out: dict[str, Any] = {"device": self.device.kind}
        out.update({f.name: getattr(self.device, f.name) for f in fields(self.device)})
        out.update({f.name: getattr(self, f.name) for f in fields(self) if f.name != "device"})
        return out


#: Names of the env-wide settings (those of every device kind).
ENV_SETTINGS: tuple[str, ...] = tuple(f.name for f in fields(HapticWallConfig))


def default_config(device: str = "delta") -> HapticWallConfig:
    """The benchmark's defaults on a device kind.

    Args:
        device: A key of :data:`DEVICES` (``"delta"``, the ``HapticWall-v0`` device, or
            ``"slider"``, the ``HapticSlider-v0`` one).

    Raises:
        ConfigError: For an unknown kind, listing the known ones.
    """
    return HapticWallConfig(device=_device(device, None))


def _device(value: object, current: DeviceConfig | None) -> DeviceConfig:
    """A device config from a kind's name or a device config; the same kind's name keeps
    ``current`` (``gym.make("HapticSlider-v0", config=cfg)`` keeps ``cfg``'s slider)."""
    if isinstance(value, (DeltaConfig, SliderConfig)):
        return value
    if isinstance(value, str) and value in DEVICES:
        if current is not None and current.kind == value:
            return current
        return DEVICES[value]()
    raise ConfigError(
        f"device must be one of {', '.join(DEVICES)} or a DeltaConfig / SliderConfig, got {value!r}"
    )


def apply_overrides(config: HapticWallConfig, overrides: Mapping[str, Any]) -> HapticWallConfig:
    """``config`` with flat keyword overrides: ``device`` first, then each key in the env's
    settings or the device's.

    Raises:
        UnknownSettingError: For a key neither has, naming it and listing the known ones (and
            the device kind it belongs to, if another device has it).
        ConfigError: For a ``device`` that is no known kind.
    """
    if not isinstance(config, HapticWallConfig):
        raise ConfigError(f"config must be a HapticWallConfig or None, got {config!r}")
    rest = dict(overrides)
    device = _device(rest.pop("device"), config.device) if "device" in rest else config.device
    own = tuple(f.name for f in fields(device))
    top: dict[str, Any] = {}
    sub: dict[str, Any] = {}
    for key, value in rest.items():
        if key in own:
            sub[key] = value
        elif key in ENV_SETTINGS:
            top[key] = value
        else:
            raise UnknownSettingError(_unknown(key, device, own))
    if sub:
        device = dataclasses.replace(device, **sub)
    return dataclasses.replace(config, device=device, **top)


def _unknown(key: str, device: DeviceConfig, own: tuple[str, ...]) -> str:
    others = [
        kind
        for kind, cls in DEVICES.items()
        if kind != device.kind and key in {f.name for f in fields(cls)}
    ]
    hint = f" ({key} is a setting of device={others[0]!r})" if others else ""
    known = ", ".join((*ENV_SETTINGS, *own))
    return f"unknown setting {key!r} for the {device.kind} env{hint}; known: {known}"
