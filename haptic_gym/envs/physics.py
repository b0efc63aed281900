"""The physics of a haptic wall env: the device, the wall, the hand and the haptic loop.

:func:`build_loop` turns a checked :class:`~haptic_gym.envs.config.HapticWallConfig` into the
:class:`haptic_gym.loop.HapticLoop` an env drives; what differs between the device kinds (the
MuJoCo model, the motor limit, the hand target's workspace, the reachable starts, the hand's
force, which action axes act) is a :class:`DevicePhysics`, one per kind in :data:`PHYSICS`.
:func:`make_pc` builds the passivity controller at the loop's tick period, or checks that a
given one runs at it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from haptic_gym.device.actuators import Actuators
from haptic_gym.device.model import DeltaDevice
from haptic_gym.device.slider import SliderDevice
from haptic_gym.envs.config import HapticWallConfig
from haptic_gym.loop import LOOP_RATE, TS, HapticLoop
from haptic_gym.validation import ConfigError
from haptic_gym.world.wall import Wall

__all__ = ["PHYSICS", "DeltaPhysics", "DevicePhysics", "SliderPhysics", "build_loop", "make_pc"]

#: Relative tolerance of the check that a PC's ``Ts`` is the loop's tick period (rounding of
#: ``1/rate`` against a typed literal, nothing more).
TS_RTOL = 1e-9


def make_pc(controller: Any, observer: str = "displacement", ts: float = TS) -> Any:
    """A passivity controller for a loop ticking every ``ts`` seconds.

    Args:
        controller: A registry name or ``"package.module:Class"`` (built at ``ts``; a
            plug-in is built in a child process when the isolation settings say so, see
            :mod:`haptic_gym.passivity.isolation`), an
            instance (returned as is if its ``ts`` is the loop's), or ``None`` (= ``"none"``).
        observer: Observer form for a name: ``"displacement"`` or ``"power"``.
        ts: The loop's tick period (s), ``1 / loop_rate``.

    Raises:
        ValueError: For an unknown name (the message lists the known ones), or
            (``ConfigError``) an instance whose ``ts`` is not ``ts``, naming both.
    """
    from haptic_gym.passivity import PassivityController, make_controller
    from haptic_gym.passivity.isolation import IsolatedController, isolates

    if controller is None:
        controller = "none"
    if isinstance(controller, str):
        if isolates(controller):  # a plug-in, under the harness: in a process of its own
            return IsolatedController(controller, ts=ts, observer=observer)
        return make_controller(controller, ts=ts, observer=observer)
    if isinstance(controller, PassivityController) or (
        hasattr(controller, "step") and hasattr(controller, "reset")
    ):
        check_pc_period(controller, ts)
        return controller
    raise ValueError(
        "controller must be a registry name, a PassivityController instance or None, "
        f"got {controller!r}"
    )


def check_pc_period(pc: Any, ts: float) -> None:
    """Refuse a PC whose sample period ``pc.ts`` (s) is not the loop's ``ts`` (s). A plug-in
    without a numeric ``ts`` is not checked.

    Raises:
        ConfigError: Naming the PC, its ``Ts`` and the loop's.
    """
    pc_ts = getattr(pc, "ts", None)
    if isinstance(pc_ts, bool) or not isinstance(pc_ts, (int, float, np.floating)):
        return
    if not math.isclose(float(pc_ts), ts, rel_tol=TS_RTOL, abs_tol=0.0):
        name = getattr(pc, "name", "") or type(pc).__name__
        raise ConfigError(
            f"controller {name!r} has Ts = {float(pc_ts):g} s but the loop ticks every "
            f"{ts:g} s ({1.0 / ts:g} Hz); build it with ts={ts:g} or pass its name"
        )


class DevicePhysics:
    """What a device kind adds to the env: its model, motors, workspace and hand readout."""

    #: Action axes that move the hand target (the others are ignored).
    acting_axes: tuple[int, ...] = (0, 1, 2)

    def build_device(self, config: HapticWallConfig) -> Any:
        """The MuJoCo device the loop drives."""
        raise NotImplementedError

    def motor_limit(self, config: HapticWallConfig) -> float | tuple[float, ...]:
        """Nominal motor limits before ``torque_scale`` (N·m per joint, or N)."""
        raise NotImplementedError

    def target_box(self, wall_height: float) -> tuple[np.ndarray, np.ndarray]:
        """The hand target's workspace box (m): lower and upper corners."""
        raise NotImplementedError

    def check_start(self, device: Any, start: tuple[float, ...], wall_height: float) -> None:
        """Refuse a start (m) the device cannot reach."""
        raise NotImplementedError

    def hand_force(self, loop: HapticLoop) -> np.ndarray:
        """Force of the hand on the handle (N, 3) from MuJoCo's true state."""
        raise NotImplementedError


class DeltaPhysics(DevicePhysics):
    """The 3-DoF Delta: three hinge motors, a 3-D workspace."""

    def build_device(self, config: HapticWallConfig) -> DeltaDevice:
        return DeltaDevice(gravity_balanced=config.gravity_balanced)

    def motor_limit(self, config: HapticWallConfig) -> float | tuple[float, ...]:
        return config.device.tau_max

    def target_box(self, wall_height: float) -> tuple[np.ndarray, np.ndarray]:
        return np.array([-0.06, -0.06, wall_height - 0.10]), np.array([0.06, 0.06, -0.11])

    def check_start(
        self, device: DeltaDevice, start: tuple[float, ...], wall_height: float
    ) -> None:
        """Refuse a start the device cannot reach (``KinematicsError`` from the IK)."""
        device.kin.ik(*start)

    def hand_force(self, loop: HapticLoop) -> np.ndarray:
        dev = loop.device
        qpos, qvel = dev.data.qpos.item, dev.data.qvel.item
        k, b = loop.hand.stiffness, loop.hand.damping
        t, tv, home = loop.target, loop.target_velocity, dev.home
        qa, da = dev.qadr_slide, dev.dadr_slide
        return np.array(
            (
                k * (t[0] - (home[0] + qpos(qa[0]))) + b * (tv[0] - qvel(da[0])),
                k * (t[1] - (home[1] + qpos(qa[1]))) + b * (tv[1] - qvel(da[1])),
                k * (t[2] - (home[2] + qpos(qa[2]))) + b * (tv[2] - qvel(da[2])),
            )
        )


class SliderPhysics(DevicePhysics):
    """The 1-DoF slider: one linear motor along ``z``; axes 0 and 1 are inert."""

    acting_axes = (2,)

    def build_device(self, config: HapticWallConfig) -> SliderDevice:
        dev = SliderDevice(mass=config.device.device_mass, damping=config.device.device_damping)
        dev.set_gravity_balanced(config.gravity_balanced)
        return dev

    def motor_limit(self, config: HapticWallConfig) -> float:
        return config.device.force_max

    def target_box(self, wall_height: float) -> tuple[np.ndarray, np.ndarray]:
        return np.array([0.0, 0.0, wall_height - 0.10]), np.array([0.0, 0.0, -0.11])

    def check_start(
        self, device: SliderDevice, start: tuple[float, ...], wall_height: float
    ) -> None:
        """Refuse a start whose ``z`` is off the slider's travel (``ValueError``)."""
        lo, hi = wall_height - 0.10, -0.11
        z = start[2]
        if not (lo <= z <= hi):
            raise ValueError(
                f"start_position z must lie in [{lo:g}, {hi:g}] m (the slider's travel), got {z!r}"
            )

    def hand_force(self, loop: HapticLoop) -> np.ndarray:
        dev = loop.device
        k, b = loop.hand.stiffness, loop.hand.damping
        z = dev.home[2] + float(dev.data.qpos[dev.qadr])
        zdot = float(dev.data.qvel[dev.dadr])
        fz = k * (loop.target[2] - z) + b * (loop.target_velocity[2] - zdot)
        return np.array((0.0, 0.0, fz))


#: The physics of each device kind (:data:`haptic_gym.envs.config.DEVICES`).
PHYSICS: dict[str, DevicePhysics] = {"delta": DeltaPhysics(), "slider": SliderPhysics()}


def build_loop(config: HapticWallConfig, ts: float) -> HapticLoop:
    """The haptic loop of a checked config (:func:`haptic_gym.envs.checks.check_config`).

    Below 5 kHz a tick runs ``substeps · 5000/loop_rate`` physics steps, so the physics step
    stays the converged ``0.2 ms / substeps``.

    Args:
        config: The checked configuration.
        ts: The tick period (s).

    Raises:
        ValueError: For an unknown controller name or a controller instance at another
            ``Ts`` (:func:`make_pc`).
    """
    c = config
    physics = PHYSICS[c.device.kind]
    wall = Wall(
        height=c.wall_height,
        stiffness=c.wall_stiffness,
        damping=c.wall_damping,
        active=c.active_wall,
        unilateral=c.wall_unilateral,
    )
    device = physics.build_device(c)
    return HapticLoop(
        make_pc(c.controller, c.observer, ts),
        device=device,
        wall=wall,
        hand=c.hand,
        actuators=Actuators(physics.motor_limit(c), c.torque_scale),
        port=c.port,
        substeps=c.substeps * max(1, round(LOOP_RATE / c.loop_rate)),
        integrator=c.integrator,
        sensing=c.sensing,
        rate=c.loop_rate,
    )
