"""The MuJoCo model of the Delta haptic device: loading, geometry, assembly.

The paper's device (a PERCRO Delta-like 3-DoF interface, Frisoli et al. 2004, FAULHABER 3890 024
CR motors through capstans) has no published geometry, so the numbers below are chosen to be
haptic-device sized and are documented here with their reasoning. ``envs/delta.xml`` holds them;
:class:`DeltaDevice` reads the geometry back from the compiled model so the closed-form
kinematics can never drift from the simulated mechanism.

=========================  ==========  =======================================================
quantity                   value       source / assumption
=========================  ==========  =======================================================
base radius ``R``          0.090 m     hinge-axis circle; desktop Deltas (Force Dimension
                                       delta.3/omega.3, Novint Falcon) sit at 0.05-0.12 m
platform radius ``r``      0.030 m     handle platform of a desktop device
upper arm ``L_a``          0.120 m     ``../shared/FACTS.md`` (prototype that simulated well)
forearm ``L_b``            0.200 m     ``../shared/FACTS.md``
leg azimuths               0/120/240°  symmetric Delta
home position              z = -0.15 m upper arms 22.5° below horizontal, well-conditioned J
upper-arm mass             0.08 kg     aluminium arm + capstan sector (assumption)
forearm mass               0.04 kg     carbon rod pair + joints (assumption)
platform + handle mass     0.07 kg     (assumption)
rotor inertia (armature)   1.4e-3      1.4e-5 kg·m² rotor (3890/3863 CR catalogue class:
                           kg·m²       3863 CR datasheet lists 120 g·cm²) × capstan 10²;
                                       0.16 / 0.16 / 0.12 kg apparent mass at the handle
joint viscous damping      0.005       bearings + capstan (assumption): 0.58 / 0.58 / 0.43
                           N·m·s/rad   N·s/m along x / y / z at home, small next to the hand's
                                       6.5 N·s/m and the 132 N·s/m an active wall needs
joint range                -50..95°    mechanical stops (assumption)
continuous motor torque    0.224 N·m   FAULHABER 3890 ... CR series rating (224 mNm; the
                                       smaller 3863 CR is rated 150-159 mNm)
capstan ratio              10:1        typical PERCRO capstan reduction (assumption)
joint torque limit         2.24 N·m    = 0.224 N·m × 10; ≈36 N vertically at home, above the
                                       paper's 25 N mean contact force
=========================  ==========  =======================================================

Coulomb friction of the motors (3863 CR: 6.5 mN·m, ×10 at the joint) is off in the ``ideal``
sensing preset and on in ``realistic`` (:mod:`haptic_gym.device.options`); the loop sets it with
:meth:`DeltaDevice.set_joint_friction` (MuJoCo ``frictionloss`` rows on the actuated hinges).

The loops are closed by ``<equality><connect>`` with ``solref="0.0004 1"`` and
``solimp="0.99 0.999 0.0001 0.5 2"`` (FACTS: the default softness behaves like a 1.2 kN/m spring);
the time constant 0.4 ms stays above MuJoCo's ``2·timestep`` clamp for every substep count
≥ 1 at 5 kHz.
"""

from __future__ import annotations

import importlib.resources
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import mujoco  # MUJOCO_GL is chosen before this by haptic_gym/__init__.py (choose_gl_backend)
import numpy as np

from haptic_gym.device.kinematics import (
    DeltaKinematics,
    cartesian_inertia,
    fk_jac,
    inv3,
    joint_inertia,
    sym3,
)

if TYPE_CHECKING:
    from haptic_gym.world.hand import HandImpedance

__all__ = ["HOME", "INTEGRATORS", "DeltaDevice", "load_model", "model_path"]

#: MuJoCo integrators by the names the project uses.
INTEGRATORS: dict[str, mujoco.mjtIntegrator] = {
    "Euler": mujoco.mjtIntegrator.mjINT_EULER,
    "RK4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}

#: Default handle position (m, base frame): the platform body's reference position.
HOME = (0.0, 0.0, -0.15)

# efc_type of an equality constraint, as a plain int: numpy compares an int array against the
# enum object through a slow conversion (~15 µs a call)
_CNSTR_EQUALITY = int(mujoco.mjtConstraint.mjCNSTR_EQUALITY)


def model_path() -> str:
    """Filesystem path of the packaged ``delta.xml``."""
    return str(importlib.resources.files("haptic_gym.assets") / "delta.xml")


def load_model() -> mujoco.MjModel:
    """Compile the packaged Delta model (``haptic_gym.assets/delta.xml``)."""
    ref = importlib.resources.files("haptic_gym.assets") / "delta.xml"
    return mujoco.MjModel.from_xml_string(ref.read_text())


def _rot_y(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_z(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class PhysicsSettings:
    """The MuJoCo solver settings every device model shares (``self.model``: its ``MjModel``)."""

    model: mujoco.MjModel

    def set_timestep(self, dt: float) -> None:
        """Physics timestep (s) of one substep."""
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"timestep must be > 0 s, got {dt!r}")
        self.model.opt.timestep = float(dt)

    def set_integrator(self, name: str) -> None:
        """MuJoCo integrator by name: ``"Euler"``, ``"RK4"``, ``"implicit"`` or ``"implicitfast"``.

        Raises:
            ValueError: For an unknown name (listing the known ones).
        """
        try:
            self.model.opt.integrator = INTEGRATORS[name]
        except (KeyError, TypeError):
            raise ValueError(
                f"unknown integrator {name!r}; known: {', '.join(INTEGRATORS)}"
            ) from None

    @property
    def integrator(self) -> str:
        """The model's integrator name (a key of :data:`INTEGRATORS`)."""
        code = int(self.model.opt.integrator)
        return next(k for k, v in INTEGRATORS.items() if int(v) == code)


class DeltaDevice(PhysicsSettings):
    """A compiled Delta model plus the index bookkeeping the haptic loop needs.

    Args:
        model: A compiled model; ``None`` loads the packaged ``delta.xml``.
        gravity_balanced: Cancel gravity on the device links (counterweights or software
            compensation outside the torque budget); the hand body is always compensated.

    Attributes:
        model, data: The MuJoCo model and data.
        kin: Closed-form kinematics with the geometry read from ``model``.
        home: Platform reference position (m), where the slide joints read zero.
        qadr_base, dadr_base: qpos / dof addresses of the three actuated hinges.
        qadr_slide, dadr_slide: qpos / dof addresses of the platform's x, y, z slides.
    """

    #: Degrees of freedom (the loop picks its tick on it; the slider has 1).
    dof = 3

    def __init__(
        self,
        model: mujoco.MjModel | None = None,
        gravity_balanced: bool = True,
    ) -> None:
        m = load_model() if model is None else model
        self.model = m
        self.data = mujoco.MjData(m)
        jid = [m.joint(f"base_{i}").id for i in range(3)]
        self.qadr_base = tuple(int(m.jnt_qposadr[j]) for j in jid)
        self.dadr_base = tuple(int(m.jnt_dofadr[j]) for j in jid)
        sid = [m.joint(f"slide_{a}").id for a in "xyz"]
        self.qadr_slide = tuple(int(m.jnt_qposadr[j]) for j in sid)
        self.dadr_slide = tuple(int(m.jnt_dofadr[j]) for j in sid)
        self.qadr_elbow = tuple(
            (
                int(m.jnt_qposadr[m.joint(f"elbow_{i}_a").id]),
                int(m.jnt_qposadr[m.joint(f"elbow_{i}_b").id]),
            )
            for i in range(3)
        )
        self.jid_slide = tuple(sid)
        self.body_platform = m.body("platform").id
        self.body_hand = m.body("hand").id
        self.mocap_target = int(m.body_mocapid[m.body("hand_target").id])
        self.geom_wall = m.geom("wall").id
        self.site_handle = m.site("handle").id
        self.actuator_ids = tuple(m.actuator(f"motor_{i}").id for i in range(3))
        self.home = tuple(float(v) for v in m.body_pos[self.body_platform])
        self.kin = self._read_kinematics()
        self._link_bodies = [
            m.body(f"{part}_{i}").id for i in range(3) for part in ("upper", "fore")
        ] + [self.body_platform]
        #: The model's own viscous damping of the actuated hinges (N·m·s/rad).
        self.model_joint_damping = tuple(float(m.dof_damping[a]) for a in self.dadr_base)
        self._scratch: mujoco.MjData | None = None
        self._ic: tuple | None = None
        self.set_gravity_balanced(gravity_balanced)

    # ------------------------------------------------------------------ geometry
    def _read_kinematics(self) -> DeltaKinematics:
        m = self.model
        radii, angles = [], []
        for i in range(3):
            bp = m.body_pos[m.body(f"upper_{i}").id]
            if abs(bp[2]) > 1e-12:
                raise ValueError("delta.xml: the base hinges must lie in the z = 0 plane")
            radii.append(math.hypot(bp[0], bp[1]))
            angles.append(math.atan2(bp[1], bp[0]))
        la = float(m.body_pos[m.body("fore_0").id][0])
        lb = float(-m.site_pos[m.site("fore_end_0").id][2])
        ap = m.site_pos[m.site("attach_0").id]
        r = math.hypot(ap[0], ap[1])
        if max(radii) - min(radii) > 1e-9:
            raise ValueError("delta.xml: the three legs must share one base radius")
        return DeltaKinematics(radii[0], r, la, lb, angles)

    def set_gravity_balanced(self, on: bool) -> None:
        """Cancel (``True``) or restore (``False``) gravity on the device links."""
        for b in self._link_bodies:
            self.model.body_gravcomp[b] = 1.0 if on else 0.0

    def set_joint_friction(self, coulomb: float, viscous: float | None) -> None:
        """Friction of the actuated hinges: Coulomb (N·m, MuJoCo ``frictionloss``) and viscous
        (N·m·s/rad; ``None`` restores the model's own damping)."""
        m = self.model
        for k, a in enumerate(self.dadr_base):
            m.dof_frictionloss[a] = float(coulomb)
            m.dof_damping[a] = self.model_joint_damping[k] if viscous is None else float(viscous)

    def inertia_consts(self) -> tuple:
        """The seven constants of the closed-form joint inertia
        (:func:`~haptic_gym.device.kinematics.joint_inertia`), read from the compiled model.

        Per leg ``j``: the upper arm's inertia ``I_j`` about its hinge axis (its body's inertia
        moved to the axis, plus the rotor armature), the forearm's mass ``m_f``, the fraction
        ``σ`` of its length at which its centre of mass lies, and its transverse inertia
        ``I_t`` about that centre (the smaller one across its axis); the platform's mass
        ``m_p`` (handle included, the operator's hand not).

        Returns:
            ``(d0, d1, d2, c_G, c0, c1, c2)`` as ``joint_inertia`` takes them.

        Raises:
            ValueError: if a forearm's centre of mass is off its axis or its axis is not a
                principal axis of inertia (the closed form assumes both).
        """
        m = self.model
        la, lb = self.kin.upper_arm, self.kin.forearm
        d, c = [], []
        cg = float(m.body_mass[self.body_platform])
        for j in range(3):
            up = m.body(f"upper_{j}").id
            jnt = m.joint(f"base_{j}").id
            rot = np.zeros(9)
            mujoco.mju_quat2Mat(rot, m.body_iquat[up])
            rot = rot.reshape(3, 3)
            axis = np.asarray(m.jnt_axis[jnt], dtype=float)
            axis = axis / np.linalg.norm(axis)
            arm = rot.T @ axis
            off = np.asarray(m.body_ipos[up]) - np.asarray(m.jnt_pos[jnt])
            i_arm = float(arm @ (m.body_inertia[up] * arm)) + float(m.body_mass[up]) * float(
                off @ off - (off @ axis) ** 2
            )
            i_arm += float(m.dof_armature[self.dadr_base[j]])
            fo = m.body(f"fore_{j}").id
            end = np.asarray(m.site_pos[m.site(f"fore_end_{j}").id], dtype=float)
            u = end / np.linalg.norm(end)
            com = np.asarray(m.body_ipos[fo], dtype=float)
            if np.linalg.norm(com - (com @ u) * u) > 1e-9 * lb:
                raise ValueError(f"delta.xml: forearm {j}'s centre of mass is off its axis")
            sigma = float(com @ u) / lb
            mujoco.mju_quat2Mat(rot.ravel(), m.body_iquat[fo])
            inertia = rot @ np.diag(m.body_inertia[fo]) @ rot.T
            along = inertia @ u
            scale = max(float(np.trace(inertia)), 1e-30)
            if np.linalg.norm(along - (u @ along) * u) > 1e-9 * scale:
                raise ValueError(f"delta.xml: forearm {j}'s axis is not a principal axis")
            perp = np.linalg.eigvalsh(inertia - np.outer(u, u) * float(u @ along))
            i_t = float(sorted(perp)[1])  # the two across the axis (the axial one zeroed)
            m_f = float(m.body_mass[fo])
            it = i_t / (lb * lb)
            d.append(i_arm + la * la * (m_f * (1.0 - sigma) ** 2 + it))
            c.append(m_f * sigma * (1.0 - sigma) - it)
            cg += m_f * sigma * sigma + it
        return (d[0], d[1], d[2], cg, c[0], c[1], c[2])

    def cached_inertia_consts(self) -> tuple:
        """:meth:`inertia_consts`, read from the model once (both ticks use these)."""
        if self._ic is None:
            self._ic = self.inertia_consts()
        return self._ic

    def joint_inertia(
        self, q: Sequence[float] | None = None, cartesian: bool = False
    ) -> np.ndarray:
        """The device's own inertia in closed form at the joint angles ``q`` (rad; default: the
        current ones): at the actuated joints (kg·m², 3×3), or at the handle with
        ``cartesian=True`` (``Λ = J⁻ᵀ M J⁻¹``, kg).

        :func:`~haptic_gym.device.kinematics.joint_inertia`: a lower bound of
        :meth:`reduced_inertia` (the forearms' spin about their own axes left out), within
        1e-4 of it (8e-6 in practice); what the loop sizes the sampled-damper bound on, at the
        encoders' angles (:func:`haptic_gym.loop.tick.port_inertia`).
        """
        qq = self.joint_angles() if q is None else q
        q0, q1, q2 = (float(v) for v in qq)
        consts = self.kin.consts
        r = fk_jac(q0, q1, q2, consts)
        iv = inv3(r[3], r[4], r[5], r[6], r[7], r[8], r[9], r[10], r[11])
        m = joint_inertia(r, iv, q0, q1, q2, consts, self.cached_inertia_consts())
        return sym3(cartesian_inertia(r, m) if cartesian else m)

    def reduced_inertia(self, include_hand: bool = False) -> np.ndarray:
        """The closed chain's inertia seen at the three actuated joints (kg·m², 3×3, SPD).

        ``Gᵀ M G``, with ``M`` MuJoCo's joint-space mass matrix (rotor armature included) at the
        current configuration and ``G`` the map from the actuated joints' velocities to all
        joints' velocities that keeps the loops closed (from the equality constraints'
        Jacobian: ``G = [I; -J_p⁻¹ J_a]`` over the passive joints). Without the hand
        (``include_hand=False``, the default) the hand body's mass on the handle is taken out:
        what is left is the device's own inertia, a lower bound of what a damper meets whatever
        the grasp (a sampled damper ``α <= 2m/Ts`` sized on it stays stable). Computed on a
        scratch ``MjData`` by ``mj_fwdPosition`` (the mass matrix and the constraint Jacobian are
        all it needs; no velocity stage or constraint solver), about 40 µs (most of it numpy's
        per-call overhead; the index arrays are built on the first call): call it at the
        operator rate, not in the tick.
        """
        m, d = self.model, self.data
        if self._scratch is None:
            self._scratch = mujoco.MjData(m)
            nv = m.nv
            act = list(self.dadr_base)
            self._ri_act = np.array(act)
            self._ri_passive = np.array([i for i in range(nv) if i not in act])
            self._ri_slides = np.array(self.dadr_slide)
        sd = self._scratch
        sd.qpos[:] = d.qpos
        sd.qvel[:] = 0.0
        mujoco.mj_fwdPosition(m, sd)  # qM and efc_J: what follows needs no more
        nv = m.nv
        full = np.zeros((nv, nv))
        mujoco.mj_fullM(m, sd, full)
        nefc = sd.nefc
        rows = sd.efc_type[:nefc] == _CNSTR_EQUALITY
        jc = sd.efc_J[: nefc * nv].reshape(nefc, nv)[rows]
        act = self._ri_act
        passive = self._ri_passive
        g = np.zeros((nv, 3))
        g[act, [0, 1, 2]] = 1.0
        g[passive] = -np.linalg.solve(jc[:, passive], jc[:, act])
        out = g.T @ full @ g
        if not include_hand:
            slides = g[self._ri_slides]
            out -= float(m.body_mass[self.body_hand]) * (slides.T @ slides)
        return 0.5 * (out + out.T)

    def set_hand(self, hand: HandImpedance) -> None:
        """Write the operator's hand into the model: its mass rides on the handle (body
        ``hand``), its stiffness (N/m) and damping (N·s/m) are those of the platform slides."""
        m = self.model
        m.body_mass[self.body_hand] = hand.mass
        inertia = max(hand.mass, 1e-9) * 1e-4
        m.body_inertia[self.body_hand] = (inertia, inertia, inertia)
        for j, dof in zip(self.jid_slide, self.dadr_slide, strict=True):
            m.jnt_stiffness[j] = hand.stiffness
            m.dof_damping[dof] = hand.damping

    def set_hand_target(self, target: tuple[float, float, float]) -> None:
        """Put the hand target at ``target`` (m): the slides' spring reference and the drawn
        marker."""
        for j in range(3):
            self.model.qpos_spring[self.qadr_slide[j]] = target[j] - self.home[j]
        self.data.mocap_pos[self.mocap_target] = target

    def set_hand_target_velocity(
        self, velocity: tuple[float, float, float], damping: float
    ) -> None:
        """The ``b·v_target`` half of the hand damper (N): a generalized force on each slide,
        for a target moving at ``velocity`` (m/s) with hand damping ``damping`` (N·s/m)."""
        for j in range(3):
            self.data.qfrc_applied[self.dadr_slide[j]] = damping * velocity[j]

    def set_torque_range(self, limits: tuple[float, float, float]) -> None:
        """MuJoCo-side actuator ranges (N·m); the loop saturates first, this is a backstop."""
        for a, lim in zip(self.actuator_ids, limits, strict=True):
            self.model.actuator_ctrlrange[a] = (-lim, lim)

    def set_wall_height(self, z: float) -> None:
        """Move the drawn wall plate to height ``z`` (m). Drawing only, it never collides."""
        self.model.geom_pos[self.geom_wall][2] = float(z)

    # ------------------------------------------------------------------ state
    def assemble(self, p: tuple[float, float, float] | np.ndarray) -> np.ndarray:
        """Put the device, at rest, with its handle at ``p`` (m), loops exactly closed.

        All joint positions (actuated, elbows, slides) are set from the closed-form IK, the
        velocities zeroed and ``mj_forward`` run. Returns the actuated joint angles (rad).

        Raises:
            KinematicsError: When ``p`` is outside the workspace.
        """
        m, d, kin = self.model, self.data, self.kin
        px, py, pz = (float(v) for v in p)
        q = kin.ik(px, py, pz)
        pvec = np.array([px, py, pz])
        la, r = kin.upper_arm, kin.platform_radius
        mujoco.mj_resetData(m, d)
        for i in range(3):
            phi = kin.leg_angles[i]
            u = np.array([math.cos(phi), math.sin(phi), 0.0])
            elbow = kin.base_radius * u + la * (
                math.cos(q[i]) * u - math.sin(q[i]) * np.array([0.0, 0.0, 1.0])
            )
            rod = (pvec + r * u - elbow) / kin.forearm
            # Forearm frame = R_y(alpha) R_x(beta) in the upper-arm frame; rod along its -z.
            du = _rot_y(q[i]).T @ _rot_z(phi).T @ rod
            d.qpos[self.qadr_base[i]] = q[i]
            d.qpos[self.qadr_elbow[i][0]] = math.atan2(-du[0], -du[2])
            d.qpos[self.qadr_elbow[i][1]] = math.asin(max(-1.0, min(1.0, du[1])))
        for j in range(3):
            d.qpos[self.qadr_slide[j]] = (px, py, pz)[j] - self.home[j]
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        return np.array(q)

    def joint_angles(self) -> np.ndarray:
        """Actuated joint angles (rad) in the simulation (no encoder model)."""
        return self.data.qpos[list(self.qadr_base)].copy()

    def handle_position(self) -> np.ndarray:
        """Handle position (m, base frame) as MuJoCo's slide joints give it."""
        return np.array(self.home) + self.data.qpos[list(self.qadr_slide)]

    def loop_closure_error(self) -> float:
        """Largest distance (m) between a forearm end and its platform attachment."""
        d, m = self.data, self.model
        err = 0.0
        for i in range(3):
            a = d.site_xpos[m.site(f"fore_end_{i}").id]
            b = d.site_xpos[m.site(f"attach_{i}").id]
            err = max(err, float(np.linalg.norm(a - b)))
        return err
