"""Sensing and actuation of the device: encoders, velocity estimate, friction, amplifier, delay.

Everything between the mechanism and the passivity controller that a real haptic device adds
and an ideal simulation leaves out, as one frozen record (:class:`DeviceOptions`) with two
named presets, ``ideal`` and ``realistic`` (:data:`PRESETS`). The loop
(:class:`haptic_gym.loop.HapticLoop`) applies them; results record the preset's name.

=======================  =====================  ==============================================
option                   ``realistic`` value    source
=======================  =====================  ==============================================
encoder                  4096 counts/rev        a 1024-line motor encoder read in quadrature
                                                (the class fitted to FAULHABER 3863/3890 CR
                                                motors), behind the 10:1 capstan: quantum
                                                ``2π/(4096·10) = 1.53e-4 rad``
velocity estimate        backward difference    the common choice on impedance-type devices;
                         + 1st-order low-pass   Colgate & Schenkel (1997) and Diolaiti et al.
                         at 500 Hz              (IEEE T-RO 2006) analyse it; 100-1000 Hz
                                                cut-offs are typical (quantum 0.77 rad/s
                                                unfiltered at 5 kHz)
Coulomb friction         0.065 N·m per joint    3863 CR datasheet class: 6.5 mN·m motor
                                                friction × 10:1 capstan (bearing and capstan
                                                friction come on top and are left out)
viscous friction         0.005 N·m·s/rad        the model's joint damping (``envs/delta.xml``),
                                                kept in both presets: it is the device's
                                                physical damping ``b`` of the passivity
                                                condition ``b > K·T/2 + |B|``
amplifier                1st-order lag, 2 kHz   current-loop bandwidth of PWM servo
                                                amplifiers for motors of this class is in the
                                                1-5 kHz range; 2 kHz is an assumption inside
                                                it
computation delay        1 tick (0.2 ms)        read → compute → write in one period: the
                                                command reaches the amplifier at the next
                                                sample (Diolaiti et al. 2006; Hulin et al.,
                                                IEEE TCST 2014, ``T_d``)
=======================  =====================  ==============================================

The other velocity estimator, ``lsq``, is the slope of a least-squares line through the last
``velocity_window`` encoder samples (an FIR filter; the fixed-window form of Janabi-Sharifi,
Hayward & Chen, IEEE TCST 2000): it trades the low-pass's phase lag for a
``(window-1)/2``-sample delay and a quantization noise that falls as ``window^-1.5``.

The amplifier lag is exact in impulse per tick: over one tick the first-order response to a
held input ``u`` from ``y0`` averages ``u + (y0 - u)·(1 - a)/(λ·Ts)`` with ``a = e^{-λ·Ts}``,
``λ = 2π·bandwidth``, and the loop holds that mean torque over the tick (so the true port energy
``τ·Δq`` stays exact for what is simulated; the within-tick exponential itself is replaced by
its mean, an error of order ``(λ·Ts)²`` in the work).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

__all__ = [
    "PRESETS",
    "VELOCITY_ESTIMATORS",
    "DeviceOptions",
    "device_options",
]

#: Velocity estimators the loop implements.
VELOCITY_ESTIMATORS = ("backward-difference", "lowpass", "lsq")


@dataclass(frozen=True)
class DeviceOptions:
    """Sensing and actuation options of the haptic device (SI units).

    Attributes:
        name: Preset name, or ``"custom"`` after an override.
        encoder_cpr: Encoder counts per motor revolution after quadrature decoding; ``None``
            reads the exact joint angles.
        gear_ratio: Motor revolutions per joint revolution (capstan reduction).
        velocity: Velocity estimator, one of :data:`VELOCITY_ESTIMATORS`.
        velocity_cutoff: Cut-off of the ``lowpass`` estimator (Hz).
        velocity_window: Samples in the ``lsq`` estimator's window (>= 2).
        coulomb_friction: Coulomb friction torque at each actuated joint (N·m); 0 = none.
        viscous_friction: Viscous friction at each actuated joint (N·m·s/rad); ``None`` keeps
            the model's joint damping (0.005 N·m·s/rad).
        amplifier_bandwidth: Current-loop bandwidth of a first-order amplifier lag (Hz);
            ``None`` = the torque follows the command at once.
        delay_ticks: Computation delay (loop ticks): a command reaches the amplifier this
            many ticks after the encoder read it was computed from.
    """

    name: str = "custom"
    encoder_cpr: int | None = None
    gear_ratio: float = 10.0
    velocity: str = "backward-difference"
    velocity_cutoff: float = 500.0
    velocity_window: int = 8
    coulomb_friction: float = 0.0
    viscous_friction: float | None = None
    amplifier_bandwidth: float | None = None
    delay_ticks: int = 0

    def __post_init__(self) -> None:
        if self.encoder_cpr is not None and not (
            isinstance(self.encoder_cpr, int)
            and not isinstance(self.encoder_cpr, bool)
            and self.encoder_cpr >= 1
        ):
            raise ValueError(
                f"encoder_cpr must be a whole number of counts >= 1 or None, "
                f"got {self.encoder_cpr!r}"
            )
        _positive("gear_ratio", self.gear_ratio, "")
        if self.velocity not in VELOCITY_ESTIMATORS:
            raise ValueError(
                f"velocity must be one of {VELOCITY_ESTIMATORS}, got {self.velocity!r}"
            )
        _positive("velocity_cutoff", self.velocity_cutoff, " Hz")
        if not (
            isinstance(self.velocity_window, int)
            and not isinstance(self.velocity_window, bool)
            and 2 <= self.velocity_window <= 256
        ):
            raise ValueError(
                f"velocity_window must be a whole number of samples in [2, 256], "
                f"got {self.velocity_window!r}"
            )
        if not (_is_number(self.coulomb_friction) and self.coulomb_friction >= 0.0):
            raise ValueError(f"coulomb_friction must be >= 0 N·m, got {self.coulomb_friction!r}")
        if self.viscous_friction is not None and not (
            _is_number(self.viscous_friction) and self.viscous_friction >= 0.0
        ):
            raise ValueError(
                f"viscous_friction must be >= 0 N·m·s/rad or None, got {self.viscous_friction!r}"
            )
        if self.amplifier_bandwidth is not None:
            _positive("amplifier_bandwidth", self.amplifier_bandwidth, " Hz (or None)")
        if not (
            isinstance(self.delay_ticks, int)
            and not isinstance(self.delay_ticks, bool)
            and 0 <= self.delay_ticks <= 1000
        ):
            raise ValueError(
                f"delay_ticks must be a whole number of ticks in [0, 1000], "
                f"got {self.delay_ticks!r}"
            )

    @property
    def quantum(self) -> float | None:
        """Encoder quantum at the joint (rad), ``None`` for exact angles."""
        if self.encoder_cpr is None:
            return None
        return 2.0 * math.pi / (self.encoder_cpr * self.gear_ratio)

    def to_dict(self) -> dict[str, Any]:
        """The options as a plain dict (for results files and cards)."""
        return asdict(self)


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _positive(name: str, x: Any, unit: str) -> None:
    if not (_is_number(x) and x > 0.0):
        raise ValueError(f"{name} must be a finite number > 0{unit}, got {x!r}")


#: The named presets (see the module docstring for the sources).
PRESETS: dict[str, DeviceOptions] = {
    "ideal": DeviceOptions(name="ideal"),
    "realistic": DeviceOptions(
        name="realistic",
        encoder_cpr=4096,
        gear_ratio=10.0,
        velocity="lowpass",
        velocity_cutoff=500.0,
        coulomb_friction=0.065,
        amplifier_bandwidth=2000.0,
        delay_ticks=1,
    ),
}


def device_options(spec: DeviceOptions | str | Mapping[str, Any] | None = None) -> DeviceOptions:
    """Resolve a sensing/actuation spec into :class:`DeviceOptions`.

    Args:
        spec: ``None`` or ``"ideal"`` (the default), ``"realistic"``, a
            :class:`DeviceOptions`, or a mapping of fields that override a preset (its
            ``"preset"`` key, ``"ideal"`` when absent); an override names the result
            ``"<preset>+custom"`` unless it sets ``name``.

    Raises:
        ValueError: For an unknown preset or field, or a bad value (naming it).
    """
    if spec is None:
        return PRESETS["ideal"]
    if isinstance(spec, DeviceOptions):
        return spec
    if isinstance(spec, str):
        try:
            return PRESETS[spec]
        except KeyError:
            raise ValueError(
                f"unknown sensing preset {spec!r}; known presets: {', '.join(PRESETS)}"
            ) from None
    if isinstance(spec, Mapping):
        over = dict(spec)
        base = device_options(over.pop("preset", "ideal"))
        known = {f.name for f in fields(DeviceOptions)}
        bad = sorted(set(over) - known)
        if bad:
            raise ValueError(
                f"unknown sensing option(s) {', '.join(bad)}; known: {', '.join(sorted(known))}"
            )
        if not over:
            return base
        over.setdefault("name", f"{base.name}+custom")
        try:
            return replace(base, **over)
        except ValueError as exc:
            raise ValueError(f"sensing option {exc}") from None
    raise ValueError(
        f"sensing must be a preset name {tuple(PRESETS)}, a mapping of options or "
        f"DeviceOptions, got {spec!r}"
    )
