"""The 1-DoF slider haptic device: one carriage on one slide joint, one linear motor.

The simplest device of the benchmark (issue 12) and the one where the closed-form results of
sampled-data haptic rendering hold exactly: a mass ``m`` with viscous damping ``b`` driven by a
force held over each 0.2 ms tick. ``envs/slider.xml`` holds the model; :class:`SliderDevice`
gives the haptic loop (:class:`haptic_gym.loop.HapticLoop`) the same methods
:class:`~haptic_gym.device.model.DeltaDevice` does, so the loop, the PCs, the metrics and the
leaderboard run on it unchanged.

=========================  ==========  =======================================================
quantity                   default     source / assumption
=========================  ==========  =======================================================
moving mass ``m``          0.3 kg      the Delta's apparent mass at the handle, 0.30-0.35 kg
                                       (``../shared/FACTS.md``), without the hand
physical damping ``b``     1.0 N·s/m   bearings + motor (assumption); with ``T = 0.2 ms``
                                       Colgate & Schenkel's passivity bound ``2b/T`` is
                                       10 kN/m, half the paper's 20 kN/m wall, so a PC is
                                       needed there
force limit                30 N        close to the Delta's ~36 N vertically at home
=========================  ==========  =======================================================

**Padding to three axes.** The loop's trace, the PCs' fast path (``_k3``) and their compiled
kernels work on 3-vectors; the slider's one axis is axis 2 (``z``, the wall normal) and axes 0
and 1 are inert: zero position, velocity, reference and command, and a PC limit of
:data:`INERT_LIMIT_SHARE` times the slide's (a PC cannot take a zero limit, and a full one would
inflate a norm bound such as ``norm-limited``'s ``||f_max||`` by √3; with ``f_ref = v = 0``
there no PC commands anything). Padded this way every built-in PC computes bit for bit what it
computes on the 1-vectors of its ``_kn`` path (tested). Joint and Cartesian ports coincide
(``J = 1``): the joint coordinate ``q`` is the carriage's height above home (m), the port
force is the motor force (N).

**Sensing on a linear axis.** :class:`~haptic_gym.device.options.DeviceOptions` are written for
rotary joints behind a capstan; the slider reads them through a capstan drum of radius
:data:`LEVER` (m/rad): the encoder quantum ``2π/(cpr·gear)`` rad becomes ``LEVER·2π/(cpr·gear)``
m (9.2 µm for ``realistic``), a Coulomb friction torque ``τ_c`` becomes the force ``τ_c/LEVER``
(1.1 N), a viscous friction ``c`` (N·m·s/rad) the damping ``c/LEVER²``. The velocity estimator,
amplifier lag and computation delay are the Delta's, unchanged.
"""

from __future__ import annotations

import importlib.resources
import math
from typing import TYPE_CHECKING

import numpy as np

# mujoco through the Delta's model module (the headless MUJOCO_GL is picked by haptic_gym/__init__)
from haptic_gym.device.model import PhysicsSettings, mujoco

if TYPE_CHECKING:
    from haptic_gym.world.hand import HandImpedance

__all__ = [
    "INERT_LIMIT_SHARE",
    "LEVER",
    "SLIDER_DAMPING",
    "SLIDER_FORCE_MAX",
    "SLIDER_MASS",
    "SliderDevice",
    "load_slider_model",
]

#: Radius of the capstan drum the sensing options are read through (m/rad), about the Delta's
#: effective lever at home (2.24 N·m ↔ ~36 N).
LEVER = 0.06
#: The PC limit of the two inert padded axes, as a share of the slide's limit: small enough to
#: leave ``||f_max||`` equal to the slide's limit in floating point, > 0 as every PC requires.
INERT_LIMIT_SHARE = 1e-9
#: Default moving mass (kg), physical damping (N·s/m) and motor force limit (N).
SLIDER_MASS = 0.3
SLIDER_DAMPING = 1.0
SLIDER_FORCE_MAX = 30.0


def load_slider_model() -> mujoco.MjModel:
    """Compile the packaged slider model (``haptic_gym.assets/slider.xml``)."""
    ref = importlib.resources.files("haptic_gym.assets") / "slider.xml"
    return mujoco.MjModel.from_xml_string(ref.read_text())


def _positive(name: str, value: float, unit: str) -> float:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
        raise ValueError(f"slider {name} must be a finite number > 0 {unit}, got {value!r}")
    return float(value)


class SliderDevice(PhysicsSettings):
    """A compiled slider model plus what the haptic loop asks of a device.

    Args:
        mass: Moving mass (kg) without the hand; ``None`` keeps :data:`SLIDER_MASS`.
        damping: Physical viscous damping ``b`` of the slide (N·s/m); ``None`` keeps
            :data:`SLIDER_DAMPING`.
        model: A compiled model; ``None`` loads the packaged ``slider.xml``.

    Attributes:
        dof: 1 (the loop picks the slider's tick on it).
        model, data: The MuJoCo model and data.
        home: Handle position (m) where the slide reads 0.
        qadr, dadr: qpos / dof address of the slide.
        mass, damping: The device's own mass (kg) and damping (N·s/m).
    """

    dof = 1

    def __init__(
        self,
        mass: float | None = None,
        damping: float | None = None,
        model: mujoco.MjModel | None = None,
    ) -> None:
        m = load_slider_model() if model is None else model
        self.model = m
        self.data = mujoco.MjData(m)
        jid = m.joint("slide").id
        self.jid = int(jid)
        self.qadr = int(m.jnt_qposadr[jid])
        self.dadr = int(m.jnt_dofadr[jid])
        self.body_carriage = m.body("carriage").id
        self.body_hand = m.body("hand").id
        self.mocap_target = int(m.body_mocapid[m.body("hand_target").id])
        self.geom_wall = m.geom("wall").id
        self.actuator_id = m.actuator("motor").id
        self.home = tuple(float(v) for v in m.body_pos[self.body_carriage])
        if mass is not None:
            m.body_mass[self.body_carriage] = _positive("mass", mass, "kg")
        self.mass = float(m.body_mass[self.body_carriage])
        self.damping = (
            float(m.dof_damping[self.dadr])
            if damping is None
            else _positive("damping", damping, "N·s/m")
        )
        self._friction_damping: float | None = None  # from the sensing options (N·s/m)
        self._hand_damping = 0.0
        self._apply_damping()

    # ------------------------------------------------------------------ configuration
    def _apply_damping(self) -> None:
        b = self.damping if self._friction_damping is None else self._friction_damping
        self.model.dof_damping[self.dadr] = b + self._hand_damping

    def set_joint_friction(self, coulomb: float, viscous: float | None) -> None:
        """Friction of the slide from the rotary sensing options, through :data:`LEVER`:
        Coulomb ``coulomb/LEVER`` (N), viscous ``viscous/LEVER²`` (N·s/m; ``None`` keeps the
        device's own ``b``)."""
        self.model.dof_frictionloss[self.dadr] = float(coulomb) / LEVER
        self._friction_damping = None if viscous is None else float(viscous) / LEVER**2
        self._apply_damping()

    def set_torque_range(self, limits: tuple[float, float, float]) -> None:
        """MuJoCo-side motor range (N) from the loop's padded limits (axis 2 is the slide); the
        loop saturates first, this is a backstop."""
        lim = float(limits[2])
        self.model.actuator_ctrlrange[self.actuator_id] = (-lim, lim)

    def set_wall_height(self, z: float) -> None:
        """Move the drawn wall plate to height ``z`` (m). Drawing only, it never collides."""
        self.model.geom_pos[self.geom_wall][2] = float(z)

    def set_gravity_balanced(self, on: bool) -> None:
        """Cancel (``True``, the model's default) or restore gravity on the carriage."""
        self.model.body_gravcomp[self.body_carriage] = 1.0 if on else 0.0

    def set_hand(self, hand: HandImpedance) -> None:
        """Write the operator's hand into the model: its mass rides on the carriage (body
        ``hand``), its stiffness (N/m) and damping (N·s/m) add to the slide's."""
        m = self.model
        m.body_mass[self.body_hand] = hand.mass
        inertia = max(hand.mass, 1e-9) * 1e-4
        m.body_inertia[self.body_hand] = (inertia, inertia, inertia)
        m.jnt_stiffness[self.jid] = hand.stiffness
        self._hand_damping = float(hand.damping)
        self._apply_damping()

    def set_hand_target(self, target: tuple[float, float, float]) -> None:
        """Put the hand target at ``target`` (m; only ``z`` acts): the slide's spring reference
        and the drawn marker."""
        self.model.qpos_spring[self.qadr] = target[2] - self.home[2]
        self.data.mocap_pos[self.mocap_target] = (self.home[0], self.home[1], target[2])

    def set_hand_target_velocity(
        self, velocity: tuple[float, float, float], damping: float
    ) -> None:
        """The ``b·v_target`` half of the hand damper (N) on the slide (``z`` only)."""
        self.data.qfrc_applied[self.dadr] = damping * velocity[2]

    # ------------------------------------------------------------------ state
    def assemble(self, p: tuple[float, float, float] | np.ndarray) -> float:
        """Put the carriage at rest with its handle at height ``p[2]`` (m); ``p[0]``, ``p[1]``
        are ignored (the slider only moves along ``z``). Returns the slide position (m)."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[self.qadr] = float(p[2]) - self.home[2]
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        return float(d.qpos[self.qadr])

    def handle_position(self) -> np.ndarray:
        """Handle position (m, base frame) as MuJoCo's slide gives it."""
        return np.array(
            (self.home[0], self.home[1], self.home[2] + float(self.data.qpos[self.qadr]))
        )

    def inertia(self, include_hand: bool = False) -> float:
        """The device's moving mass (kg), with or without the hand's."""
        m = self.model
        out = float(m.body_mass[self.body_carriage])
        if include_hand:
            out += float(m.body_mass[self.body_hand])
        return out
