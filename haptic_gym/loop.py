"""The 5 kHz haptic loop: encoders → velocity → FK/J → wall → port → PC → torque → physics.

One tick (``Ts = 0.2 ms``), in order:

1. read the three encoders (the actuated hinge angles, quantized to the encoder's quantum when
   the sensing options have one) and book the **true** port energy of the last tick,
   ``E_true -= τ_applied(k-1)·Δq_true`` (J; the work the motors really did);
2. velocity estimate (:mod:`haptic_gym.device.options`): backward difference
   ``q̇ = Δq_enc / Ts``, a first-order low-pass of it, or the slope of a least-squares line
   through the last few samples;
3. closed-form FK and the Jacobian pieces (:func:`haptic_gym.device.kinematics.fk_jac`);
4. wall force along ``+z`` (:class:`haptic_gym.world.wall.Wall`; ``K``, ``±b``, unilateral);
5. map to the controller's port: joint (``f_ref = Jᵀ f``, ``v = q̇``, ``f_max = τ_max``) or
   Cartesian (``f_ref = f``, ``v = J q̇``, ``f_max = |J⁻ᵀ| τ_max``, entry-wise absolute
   value of the matrix: the largest ``|f_j|`` any torque inside the box renders; the vector
   form ``|J⁻ᵀ τ_max|`` is 0 along x and y at the symmetric home pose, where equal torques
   render a purely vertical force, and a PC cannot take a zero limit);
6. scale ``f_ref`` along its own direction into the actuator box (the paper's feasible
   reference; the unscaled wall force is kept in the trace);
7. ``pc.step(f_ref, v, f_max, dx, f_held)``: the displacement observer charges the torque
   (force) actually held over the last tick against the measured displacement ``dx``;
8. ``τ_cmd = f_cmd`` (joint port) or ``Jᵀ f_cmd`` (Cartesian port);
9. saturation ``clip(τ_cmd, ±τ_max·scale)``; then the computation delay (the command reaches
   the amplifier ``delay_ticks`` later) and the amplifier's first-order lag (the tick's mean of
   its response) give ``τ_applied``, the torque the motors apply over this tick;
10. zero-order hold: ``τ_applied`` goes to ``data.ctrl`` and MuJoCo takes ``substeps`` steps of
    ``Ts / substeps`` with the chosen integrator (one ``mj_step(..., nstep=substeps)`` call).

Physics defaults: MuJoCo's RK4 with one substep per tick, chosen by the convergence study
(:mod:`haptic_gym.convergence`, ``docs/env.md``): every scored metric of the default suite
within its tolerance of RK4 with 4 substeps.

The operator's hand (mass on the handle, stiffness and damping of the platform slides towards
the hand target) is integrated by MuJoCo; the loop moves the target by ``v_target·Ts`` per tick.

The tick is the hot path: plain Python floats, memoryviews onto MuJoCo's arrays, every
attribute hoisted into locals once per :meth:`HapticLoop.run` call, no allocation of numpy
arrays, and trace recording behind a single branch (free when off).

Sign conventions are the project's (``docs/architecture.md``): ``f`` renders on the operator,
``f·v`` is the power delivered to the operator, energies are what the port absorbed (passive
while >= 0).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from haptic_gym.device.actuators import Actuators
from haptic_gym.device.kinematics import fk_jac, inv3
from haptic_gym.device.model import INTEGRATORS, DeltaDevice
from haptic_gym.device.options import DeviceOptions, device_options
from haptic_gym.envs.hand import HandImpedance
from haptic_gym.metrics import EXCESS_TOL, PULL_TOL
from haptic_gym.world.wall import Wall

__all__ = [
    "DEFAULT_INTEGRATOR",
    "DEFAULT_SUBSTEPS",
    "LOOP_RATE",
    "PORTS",
    "TRACE_FIELDS",
    "TS",
    "HapticLoop",
]

#: Haptic loop rate (Hz) and period (s).
LOOP_RATE = 5000
TS = 1.0 / LOOP_RATE
#: MuJoCo integrator and physics substeps per tick, chosen by the convergence study
#: (``docs/env.md``, ``haptic-gym bench convergence``).
DEFAULT_INTEGRATOR = "RK4"
DEFAULT_SUBSTEPS = 1
PORTS = ("joint", "cartesian")

#: Per-tick trace columns: (name, width, unit, meaning). "port" = the controller's coordinates
#: (N·m and rad/s in the joint port, N and m/s in the Cartesian port).
TRACE_FIELDS: tuple[tuple[str, int, str, str], ...] = (
    ("t", 1, "s", "time of the tick (encoder read)"),
    ("q", 3, "rad", "encoder joint angles"),
    ("qdot", 3, "rad/s", "estimated joint velocity"),
    ("x", 3, "m", "handle position from FK (base frame)"),
    ("xdot", 3, "m/s", "handle velocity J·qdot"),
    ("penetration", 1, "m", "wall height - z (> 0 in contact)"),
    ("contact", 1, "bool", "penetration > 0"),
    ("f_wall", 3, "N", "wall force before feasibility scaling (Cartesian)"),
    ("ref_scale", 1, "1", "factor that put the reference into the actuator box (<= 1)"),
    ("f_ref", 3, "port", "scaled reference given to the PC"),
    ("v", 3, "port", "velocity given to the PC"),
    ("f_max", 3, "port", "per-axis limit given to the PC"),
    ("f_cmd", 3, "port", "PC output"),
    ("tau_ref", 3, "N·m", "scaled reference in joint torques"),
    ("tau_cmd", 3, "N·m", "commanded joint torques (before saturation)"),
    ("tau_applied", 3, "N·m", "torques the motors applied this tick (saturated, delayed, lagged)"),
    ("tau_max", 3, "N·m", "effective per-joint limits"),
    ("f_applied", 3, "N", "Cartesian force the applied torques render, J^-T tau_applied"),
    ("f_cmd_cart", 3, "N", "Cartesian force the commanded torques would render, J^-T tau_cmd"),
    ("energy_obs", 1, "J", "observer energy before the PC (res.energy)"),
    ("energy_obs_after", 1, "J", "observer energy after the PC's predicted dissipation"),
    ("dissipated", 1, "J", "dissipation the PC predicts for this tick"),
    ("alpha", 1, "port", "high-priority / total damping (N·s/m or N·m·s/rad)"),
    ("alpha_o", 1, "port", "low-priority damping"),
    ("energy_true", 1, "J", "true port energy up to this tick, -sum tau_applied·dq_true"),
    ("target", 3, "m", "hand target position"),
)
_TRACE_SLICES: dict[str, slice] = {}
_col = 0
for _name, _w, _u, _d in TRACE_FIELDS:
    _TRACE_SLICES[_name] = slice(_col, _col + _w)
    _col += _w
TRACE_WIDTH = _col
del _col, _name, _w, _u, _d


class HapticLoop:
    """The haptic device, its wall, the operator's hand and a PC, ticked at 5 kHz.

    Args:
        controller: A :class:`haptic_gym.passivity.PassivityController` (or anything with its
            ``step``/``reset``/``energy``).
        device: The MuJoCo device; a new :class:`DeltaDevice` when ``None``.
        wall: The virtual wall; the paper's passive wall when ``None``.
        hand: The operator's hand impedance; literature defaults when ``None``.
        actuators: Torque limits and scales; FAULHABER/capstan defaults when ``None``.
        port: ``"joint"`` (default) or ``"cartesian"``.
        substeps: Physics steps per tick (>= 1).
        integrator: MuJoCo integrator (:data:`haptic_gym.device.model.INTEGRATORS`).
        sensing: Sensing and actuation options: a preset name (``"ideal"``, the default, or
            ``"realistic"``), a mapping of overrides, or
            :class:`haptic_gym.device.options.DeviceOptions`.

    Attributes:
        tick: Ticks run since :meth:`reset`.
        diverged: Set when the state became non-finite or MuJoCo raised a warning.
        energy_true: True port energy so far (J).
        Per-``run`` accumulators (reset at the start of each :meth:`run`): ``run_ticks``,
        ``run_contact_ticks``, ``run_violation_ticks`` (ticks with any ``|τ_cmd| > τ_max``),
        ``run_excess`` (Σ over ticks and joints of ``excess/τ_max·Ts``, s),
        ``run_inversion_ticks`` (contact ticks where the commanded force pulls into the wall),
        ``run_dissipated`` (J, PC's predictions), ``run_scaled_ticks`` (reference scaled into
        the box), ``run_max_penetration`` (m).
    """

    def __init__(
        self,
        controller,
        device: DeltaDevice | None = None,
        wall: Wall | None = None,
        hand: HandImpedance | None = None,
        actuators: Actuators | None = None,
        port: str = "joint",
        substeps: int = DEFAULT_SUBSTEPS,
        integrator: str = DEFAULT_INTEGRATOR,
        sensing: DeviceOptions | str | dict | None = None,
    ) -> None:
        if port not in PORTS:
            raise ValueError(f"port must be one of {PORTS}, got {port!r}")
        if not (isinstance(substeps, (int, np.integer)) and substeps >= 1):
            raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
        if integrator not in INTEGRATORS:
            raise ValueError(f"unknown integrator {integrator!r}; known: {', '.join(INTEGRATORS)}")
        self.options = device_options(sensing)
        self.device = device if device is not None else DeltaDevice()
        self.wall = wall if wall is not None else Wall()
        self.hand = hand if hand is not None else HandImpedance()
        self.actuators = actuators if actuators is not None else Actuators()
        self.port = port
        self.substeps = int(substeps)
        self.integrator = integrator
        self.ts = TS
        self.pc = controller
        self._trace_buf: np.ndarray | None = None
        self._trace_n = 0
        self.trace_overflow = False
        self.configure()
        self.reset()

    # ------------------------------------------------------------------ configuration
    def configure(self) -> None:
        """Push the wall, hand, limits and timestep into the MuJoCo model (call after edits)."""
        dev, m = self.device, self.device.model
        dev.set_timestep(self.ts / self.substeps)
        dev.set_integrator(self.integrator)
        o = self.options
        dev.set_joint_friction(o.coulomb_friction, o.viscous_friction)
        dev.set_torque_range(self.actuators.limits)
        dev.set_wall_height(self.wall.height)
        h = self.hand
        m.body_mass[dev.body_hand] = h.mass
        inertia = max(h.mass, 1e-9) * 1e-4
        m.body_inertia[dev.body_hand] = (inertia, inertia, inertia)
        for j, dof in zip(dev.jid_slide, dev.dadr_slide, strict=True):
            m.jnt_stiffness[j] = h.stiffness
            m.dof_damping[dof] = h.damping
        self._bind()

    def _bind(self) -> None:
        """(Re)create the memoryviews onto MuJoCo's arrays (after construction or unpickling)."""
        d, m = self.device.data, self.device.model
        self._qpos = memoryview(d.qpos)
        self._ctrl = memoryview(d.ctrl)
        self._spring = memoryview(m.qpos_spring)
        self._qfrc = memoryview(d.qfrc_applied)
        self._fref = np.zeros(3)
        self._v = np.zeros(3)
        self._fmax = np.array(self.actuators.limits, dtype=np.float64)
        self._dx = np.zeros(3)
        self._fheld = np.zeros(3)
        self._mv_fref = memoryview(self._fref)
        self._mv_v = memoryview(self._v)
        self._mv_fmax = memoryview(self._fmax)
        self._mv_dx = memoryview(self._dx)
        self._mv_fheld = memoryview(self._fheld)

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        for k in list(state):
            if isinstance(state[k], memoryview):
                del state[k]
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        fref, v, fmax, dx, fheld = self._fref, self._v, self._fmax, self._dx, self._fheld
        self._bind()
        self._fref[:], self._v[:], self._fmax[:], self._dx[:], self._fheld[:] = (
            fref,
            v,
            fmax,
            dx,
            fheld,
        )

    def set_controller(self, controller) -> None:
        """Swap the PC (takes effect at the next tick; call :meth:`reset` for a clean start)."""
        self.pc = controller

    # ------------------------------------------------------------------ state
    def reset(
        self,
        position: tuple[float, float, float] | None = None,
        target: tuple[float, float, float] | None = None,
    ) -> None:
        """Start an episode: device at rest at ``position`` (m), hand target at ``target`` (m).

        Both default to the device's home position; the target defaults to ``position``.
        The PC is reset (observer energy 0 J), the trace emptied.
        """
        dev = self.device
        p = tuple(dev.home) if position is None else tuple(float(v) for v in position)
        tgt = p if target is None else tuple(float(v) for v in target)
        dev.assemble(p)
        self.pc.reset()
        q = tuple(self._qpos[a] for a in dev.qadr_base)
        qe = self._quantize(q)
        self._q_true = q
        self._q_enc = qe
        self._vel = (0.0, 0.0, 0.0)
        self._tau_held = (0.0, 0.0, 0.0)
        o = self.options
        # least-squares window: the last ``velocity_window`` encoder samples (a device at rest)
        nw = o.velocity_window if o.velocity == "lsq" else 0
        self._hist = [list(qe) for _ in range(nw)]
        self._hist_i = 0
        # computation delay: commands waiting for the amplifier, oldest first (ring)
        self._pending = [(0.0, 0.0, 0.0) for _ in range(o.delay_ticks)]
        self._pending_i = 0
        self._tau_amp = (0.0, 0.0, 0.0)  # amplifier output at the end of the last tick (N·m)
        r = fk_jac(qe[0], qe[1], qe[2], dev.kin.consts)
        self._x_prev = (r[0], r[1], r[2])
        self._f_held_cart = (0.0, 0.0, 0.0)
        self.tick = 0
        self.energy_true = 0.0
        self.diverged = False
        self.diverged_reason = ""
        self._warn0 = int(np.sum(dev.data.warning.number))
        self.last_tau_cmd = (0.0, 0.0, 0.0)
        self.last_alpha = 0.0
        self.last_alpha_o = 0.0
        self.last_energy_after = 0.0
        self.last_x = self._x_prev
        self.last_xdot = (0.0, 0.0, 0.0)
        self.last_penetration = self.wall.height - r[2]
        self.target = tgt
        self.set_target_velocity((0.0, 0.0, 0.0))
        self._write_target()
        self._trace_n = 0
        self.trace_overflow = False
        self._clear_run_stats()

    @property
    def physics(self) -> dict[str, object]:
        """The physics and sensing settings a result depends on (for results files)."""
        return {
            "integrator": self.integrator,
            "substeps": self.substeps,
            "timestep_s": self.ts / self.substeps,
            "sensing": self.options.name,
            "sensing_options": self.options.to_dict(),
        }

    @property
    def encoder_angles(self) -> tuple[float, float, float]:
        """The actuated joint angles as the encoders last read them (rad)."""
        return self._q_enc

    def _quantize(self, q: tuple[float, float, float]) -> tuple[float, float, float]:
        res = self.options.quantum
        if res is None:
            return q
        return tuple(round(a / res) * res for a in q)  # type: ignore[return-value]

    def _write_target(self) -> None:
        dev = self.device
        for j in range(3):
            self._spring[dev.qadr_slide[j]] = self.target[j] - dev.home[j]
        dev.data.mocap_pos[dev.mocap_target] = self.target

    def set_target_velocity(self, v: tuple[float, float, float]) -> None:
        """Hand-target velocity (m/s) held until the next call; moves the target every tick."""
        vx, vy, vz = (float(a) for a in v)
        self.target_velocity = (vx, vy, vz)
        b = self.hand.damping
        dev = self.device
        for j, a in enumerate((vx, vy, vz)):
            self._qfrc[dev.dadr_slide[j]] = b * a  # the b·v_target half of the hand damper

    def set_target(self, target: tuple[float, float, float]) -> None:
        """Jump the hand target to ``target`` (m)."""
        self.target = tuple(float(a) for a in target)
        self._write_target()

    def _clear_run_stats(self) -> None:
        self.run_ticks = 0
        self.run_contact_ticks = 0
        self.run_violation_ticks = 0
        self.run_excess = 0.0
        self.run_inversion_ticks = 0
        self.run_dissipated = 0.0
        self.run_scaled_ticks = 0
        self.run_max_penetration = -math.inf

    # ------------------------------------------------------------------ trace
    def enable_trace(self, capacity: int) -> None:
        """Record every tick into a preallocated buffer of at least ``capacity`` ticks (from now
        on). A buffer that is already large enough is reused, not reallocated."""
        if capacity < 1:
            raise ValueError(f"trace capacity must be >= 1 tick, got {capacity}")
        if self._trace_buf is None or self._trace_buf.shape[0] < capacity:
            self._trace_buf = np.zeros((int(capacity), TRACE_WIDTH))
        self._trace_n = 0
        self.trace_overflow = False

    def disable_trace(self) -> None:
        """Stop recording and free the buffer."""
        self._trace_buf = None
        self._trace_n = 0

    @property
    def tracing(self) -> bool:
        """Whether ticks are being recorded."""
        return self._trace_buf is not None

    @property
    def trace(self) -> dict[str, np.ndarray]:
        """The recorded ticks as a dict of arrays (copies), keyed by :data:`TRACE_FIELDS` names.

        Width-1 fields have shape ``(n,)``, width-3 fields ``(n, 3)``; ``contact`` is bool.
        Extra keys: ``ts`` (s), ``port`` (str), ``controller`` (str), ``wall_height`` (m),
        ``wall_stiffness`` (N/m), ``wall_damping`` (N·s/m, signed as applied).
        """
        n = self._trace_n
        buf = self._trace_buf
        out: dict = {}
        if buf is None:
            buf = np.zeros((0, TRACE_WIDTH))
            n = 0
        for name, w, _u, _d in TRACE_FIELDS:
            col = buf[:n, _TRACE_SLICES[name]]
            if w == 1:
                col = col[:, 0]
            out[name] = col.astype(bool) if name == "contact" else col.copy()
        out["ts"] = self.ts
        out["port"] = self.port
        out["controller"] = getattr(self.pc, "name", type(self.pc).__name__)
        out["wall_height"] = self.wall.height
        out["wall_stiffness"] = self.wall.stiffness
        out["wall_damping"] = self.wall.signed_damping
        return out

    # ------------------------------------------------------------------ the tick
    def run(self, n: int) -> int:
        """Run ``n`` ticks (stops early on divergence). Returns the number of ticks run."""
        self._clear_run_stats()
        if self.diverged:
            return 0
        dev = self.device
        model, data = dev.model, dev.data
        step = mujoco.mj_step
        nsub = self.substeps
        qpos = self._qpos
        ctrl = self._ctrl
        spring = self._spring
        ia, ib, ic = dev.qadr_base
        sx, sy, sz = dev.qadr_slide
        hx, hy, hz = dev.home
        gd, gla, glb2, gc0, gs0, gc1, gs1, gc2, gs2 = dev.kin.consts
        sin, cos, sqrt = math.sin, math.cos, math.sqrt
        ts = self.ts
        inv_ts = 1.0 / ts
        opts = self.options
        res_q = opts.quantum
        quant = res_q is not None
        filt = opts.velocity == "lowpass"
        lp = math.exp(-2.0 * math.pi * opts.velocity_cutoff * ts) if filt else 0.0
        lsq = opts.velocity == "lsq"
        hist = self._hist
        nw = len(hist)
        hi = self._hist_i
        # slope of the least-squares line through samples aged 0..nw-1 ticks: sum_i c_i q_i
        lsq_c = [(0.5 * (nw - 1) - i) * 12.0 / (nw * (nw * nw - 1)) * inv_ts for i in range(nw)]
        pending = self._pending
        nd = len(pending)
        pi_ = self._pending_i
        amp = opts.amplifier_bandwidth is not None
        if amp:
            lam = 2.0 * math.pi * opts.amplifier_bandwidth * ts
            amp_a = math.exp(-lam)
            amp_g = (1.0 - amp_a) / lam  # the tick's mean of the first-order response
        else:
            amp_a = amp_g = 0.0
        y0, y1, y2 = self._tau_amp
        wall = self.wall
        zw = wall.height
        kw = wall.stiffness
        bw = wall.signed_damping
        unilateral = wall.unilateral
        lim0, lim1, lim2 = self.actuators.limits
        # counted as a violation beyond rounding, as the metrics do (saturation stays exact)
        lt0, lt1, lt2 = (lim * (1.0 + EXCESS_TOL) for lim in (lim0, lim1, lim2))
        pull_tol = -PULL_TOL
        il0, il1, il2 = 1.0 / lim0, 1.0 / lim1, 1.0 / lim2
        cart = self.port == "cartesian"
        pc_step = self.pc.step
        fref, vv, fmax, dxa, fheld = self._fref, self._v, self._fmax, self._dx, self._fheld
        mf, mv, mm, md, mh = self._mv_fref, self._mv_v, self._mv_fmax, self._mv_dx, self._mv_fheld
        if not cart:
            mm[0] = lim0
            mm[1] = lim1
            mm[2] = lim2
        tvx, tvy, tvz = self.target_velocity
        tx, ty, tz = self.target
        moving = tvx != 0.0 or tvy != 0.0 or tvz != 0.0
        buf = self._trace_buf
        tracing = buf is not None
        tn = self._trace_n
        tcap = buf.shape[0] if tracing else 0
        # carried state
        p0, p1, p2 = self._q_true
        o0, o1, o2 = self._q_enc
        w0, w1, w2 = self._vel
        h0, h1, h2 = self._tau_held
        xp, yp, zp = self._x_prev
        fh0, fh1, fh2 = self._f_held_cart
        e_true = self.energy_true
        tick = self.tick
        # run accumulators
        n_contact = n_viol = n_inv = n_scaled = 0
        excess = 0.0
        dissipated = 0.0
        max_pen = -math.inf
        done = 0
        diverged = ""
        res = None
        pen = zw - zp
        c0 = c1 = c2 = 0.0
        k0, k1, k2 = self.last_tau_cmd
        xd = yd = zd = 0.0
        for _ in range(n):
            # 1. encoders + true energy of the last tick
            t0 = qpos[ia]
            t1 = qpos[ib]
            t2 = qpos[ic]
            chk = t0 + t1 + t2
            if chk - chk != 0.0:
                diverged = "non-finite joint angles"
                break
            e_true -= h0 * (t0 - p0) + h1 * (t1 - p1) + h2 * (t2 - p2)
            p0, p1, p2 = t0, t1, t2
            if quant:
                t0 = round(t0 / res_q) * res_q
                t1 = round(t1 / res_q) * res_q
                t2 = round(t2 / res_q) * res_q
            # 2. velocity
            d0 = t0 - o0
            d1 = t1 - o1
            d2 = t2 - o2
            o0, o1, o2 = t0, t1, t2
            if filt:
                w0 = lp * w0 + (1.0 - lp) * d0 * inv_ts
                w1 = lp * w1 + (1.0 - lp) * d1 * inv_ts
                w2 = lp * w2 + (1.0 - lp) * d2 * inv_ts
            elif lsq:
                slot = hist[hi]
                slot[0] = t0
                slot[1] = t1
                slot[2] = t2
                w0 = w1 = w2 = 0.0
                j = hi
                for c in lsq_c:
                    slot = hist[j]
                    w0 += c * slot[0]
                    w1 += c * slot[1]
                    w2 += c * slot[2]
                    j = j - 1 if j else nw - 1
                hi = hi + 1 if hi + 1 < nw else 0
            else:
                w0 = d0 * inv_ts
                w1 = d1 * inv_ts
                w2 = d2 * inv_ts
            # 3. kinematics: fk_jac inlined (saves a call and a 15-tuple per tick; the tests
            #    check the trace's x against fk_jac and MuJoCo)
            sq0 = sin(t0)
            cq0 = cos(t0)
            sq1 = sin(t1)
            cq1 = cos(t1)
            sq2 = sin(t2)
            cq2 = cos(t2)
            g0 = gd + gla * cq0
            g1 = gd + gla * cq1
            g2 = gd + gla * cq2
            cx0 = g0 * gc0
            cy0 = g0 * gs0
            cz0 = -gla * sq0
            cx1 = g1 * gc1
            cy1 = g1 * gs1
            cz1 = -gla * sq1
            cx2 = g2 * gc2
            cy2 = g2 * gs2
            cz2 = -gla * sq2
            ww = cx0 * cx0 + cy0 * cy0 + cz0 * cz0
            ea1 = 2.0 * (cx1 - cx0)
            eb1 = 2.0 * (cy1 - cy0)
            ec1 = 2.0 * (cz1 - cz0)
            ee1 = cx1 * cx1 + cy1 * cy1 + cz1 * cz1 - ww
            ea2 = 2.0 * (cx2 - cx0)
            eb2 = 2.0 * (cy2 - cy0)
            ec2 = 2.0 * (cz2 - cz0)
            ee2 = cx2 * cx2 + cy2 * cy2 + cz2 * cz2 - ww
            det = ea1 * eb2 - ea2 * eb1
            kx = (eb1 * ec2 - eb2 * ec1) / det
            ky = (ea2 * ec1 - ea1 * ec2) / det
            ux = (ee1 * eb2 - ee2 * eb1) / det
            uy = (ea1 * ee2 - ea2 * ee1) / det
            vx_ = ux - cx0
            vy_ = uy - cy0
            qa = kx * kx + ky * ky + 1.0
            qb = 2.0 * (kx * vx_ + ky * vy_ - cz0)
            disc = qb * qb - 4.0 * qa * (vx_ * vx_ + vy_ * vy_ + cz0 * cz0 - glb2)
            if disc < 0.0:
                diverged = "device left the workspace (no FK solution)"
                break
            z = (-qb - sqrt(disc)) / (2.0 * qa)
            x = kx * z + ux
            y = ky * z + uy
            a00 = x - cx0
            a01 = y - cy0
            a02 = z - cz0
            a10 = x - cx1
            a11 = y - cy1
            a12 = z - cz1
            a20 = x - cx2
            a21 = y - cy2
            a22 = z - cz2
            b0 = -gla * (sq0 * (a00 * gc0 + a01 * gs0) + cq0 * a02)
            b1 = -gla * (sq1 * (a10 * gc1 + a11 * gs1) + cq1 * a12)
            b2 = -gla * (sq2 * (a20 * gc2 + a21 * gs2) + cq2 * a22)
            pen = zw - z
            contact = pen > 0.0
            if cart or tracing:
                # inverse of A by cofactors: J = A^-1 diag(b)
                i00 = a11 * a22 - a12 * a21
                i10 = a12 * a20 - a10 * a22
                i20 = a10 * a21 - a11 * a20
                det = 1.0 / (a00 * i00 + a01 * i10 + a02 * i20)
                i00 *= det
                i10 *= det
                i20 *= det
                i01 = (a02 * a21 - a01 * a22) * det
                i02 = (a01 * a12 - a02 * a11) * det
                i11 = (a00 * a22 - a02 * a20) * det
                i12 = (a02 * a10 - a00 * a12) * det
                i21 = (a01 * a20 - a00 * a21) * det
                i22 = (a00 * a11 - a01 * a10) * det
                j20 = i20 * b0
                j21 = i21 * b1
                j22 = i22 * b2
                zd = j20 * w0 + j21 * w1 + j22 * w2
            elif contact:
                # joint port in contact: only the z row of A^-1 (cofactors of A's column 2)
                i20 = a10 * a21 - a11 * a20
                i21 = a01 * a20 - a00 * a21
                i22 = a00 * a11 - a01 * a10
                det = 1.0 / (a02 * i20 + a12 * i21 + a22 * i22)
                j20 = i20 * det * b0
                j21 = i21 * det * b1
                j22 = i22 * det * b2
                zd = j20 * w0 + j21 * w1 + j22 * w2
            # 4. wall
            fz = 0.0
            if contact:
                n_contact += 1
                if pen > max_pen:
                    max_pen = pen
                fz = kw * pen - bw * zd
                if unilateral and fz < 0.0:
                    fz = 0.0
            # 5./6. port mapping and feasible reference
            if fz != 0.0:
                r0 = j20 * fz
                r1 = j21 * fz
                r2 = j22 * fz
                s = 1.0
                a = abs(r0) * il0
                if a > 1.0:
                    s = 1.0 / a
                a = abs(r1) * il1
                if a * s > 1.0:
                    s = 1.0 / a
                a = abs(r2) * il2
                if a * s > 1.0:
                    s = 1.0 / a
                if s < 1.0:
                    n_scaled += 1
                    r0 *= s
                    r1 *= s
                    r2 *= s
            else:
                r0 = r1 = r2 = 0.0
                s = 1.0
            if cart:
                xd = (i00 * b0) * w0 + (i01 * b1) * w1 + (i02 * b2) * w2
                yd = (i10 * b0) * w0 + (i11 * b1) * w1 + (i12 * b2) * w2
                mf[0] = 0.0
                mf[1] = 0.0
                mf[2] = s * fz
                mv[0] = xd
                mv[1] = yd
                mv[2] = zd
                u0 = lim0 / b0
                u1 = lim1 / b1
                u2 = lim2 / b2
                if u0 < 0.0:
                    u0 = -u0
                if u1 < 0.0:
                    u1 = -u1
                if u2 < 0.0:
                    u2 = -u2
                mm[0] = abs(a00) * u0 + abs(a10) * u1 + abs(a20) * u2
                mm[1] = abs(a01) * u0 + abs(a11) * u1 + abs(a21) * u2
                mm[2] = abs(a02) * u0 + abs(a12) * u1 + abs(a22) * u2
                md[0] = x - xp
                md[1] = y - yp
                md[2] = z - zp
                mh[0] = fh0
                mh[1] = fh1
                mh[2] = fh2
            else:
                mf[0] = r0
                mf[1] = r1
                mf[2] = r2
                mv[0] = w0
                mv[1] = w1
                mv[2] = w2
                md[0] = d0
                md[1] = d1
                md[2] = d2
                mh[0] = h0
                mh[1] = h1
                mh[2] = h2
            xp = x
            yp = y
            zp = z
            # 7. passivity controller
            res = pc_step(fref, vv, fmax, dxa, fheld)
            c0, c1, c2 = res.f_cmd.tolist()
            dissipated += res.dissipated
            # 8. torque
            if cart:
                k0 = (i00 * c0 + i10 * c1 + i20 * c2) * b0
                k1 = (i01 * c0 + i11 * c1 + i21 * c2) * b1
                k2 = (i02 * c0 + i12 * c1 + i22 * c2) * b2
            else:
                k0, k1, k2 = c0, c1, c2
            # 9. saturation
            h0 = k0
            h1 = k1
            h2 = k2
            over = False
            if h0 > lim0:
                excess += (h0 - lim0) * il0
                over = over or h0 > lt0
                h0 = lim0
            elif h0 < -lim0:
                excess += (-lim0 - h0) * il0
                over = over or h0 < -lt0
                h0 = -lim0
            if h1 > lim1:
                excess += (h1 - lim1) * il1
                over = over or h1 > lt1
                h1 = lim1
            elif h1 < -lim1:
                excess += (-lim1 - h1) * il1
                over = over or h1 < -lt1
                h1 = -lim1
            if h2 > lim2:
                excess += (h2 - lim2) * il2
                over = over or h2 > lt2
                h2 = lim2
            elif h2 < -lim2:
                excess += (-lim2 - h2) * il2
                over = over or h2 < -lt2
                h2 = -lim2
            if over:
                n_viol += 1
            # computation delay, then the amplifier: the torque applied over this tick
            if nd:
                u0, u1, u2 = pending[pi_]
                pending[pi_] = (h0, h1, h2)
                pi_ = pi_ + 1 if pi_ + 1 < nd else 0
                h0, h1, h2 = u0, u1, u2
            if amp:
                u0 = h0
                u1 = h1
                u2 = h2
                h0 = u0 + (y0 - u0) * amp_g
                h1 = u1 + (y1 - u1) * amp_g
                h2 = u2 + (y2 - u2) * amp_g
                y0 = u0 + (y0 - u0) * amp_a
                y1 = u1 + (y1 - u1) * amp_a
                y2 = u2 + (y2 - u2) * amp_a
            if contact and (a02 * k0 / b0 + a12 * k1 / b1 + a22 * k2 / b2) < pull_tol:
                n_inv += 1  # commanded force pulls into the wall
            if cart:
                u0 = h0 / b0
                u1 = h1 / b1
                u2 = h2 / b2
                fh0 = a00 * u0 + a10 * u1 + a20 * u2
                fh1 = a01 * u0 + a11 * u1 + a21 * u2
                fh2 = a02 * u0 + a12 * u1 + a22 * u2
            # trace
            if tracing:
                if tn < tcap:
                    if not cart:
                        xd = (i00 * b0) * w0 + (i01 * b1) * w1 + (i02 * b2) * w2
                        yd = (i10 * b0) * w0 + (i11 * b1) * w1 + (i12 * b2) * w2
                        u0 = h0 / b0
                        u1 = h1 / b1
                        u2 = h2 / b2
                    v0 = k0 / b0
                    v1 = k1 / b1
                    v2 = k2 / b2
                    fv = fref.tolist()
                    vl = vv.tolist()
                    ml = fmax.tolist()
                    e_obs = res.energy
                    ds = res.dissipated
                    buf[tn] = (
                        tick * ts,
                        t0,
                        t1,
                        t2,
                        w0,
                        w1,
                        w2,
                        x,
                        y,
                        z,
                        xd,
                        yd,
                        zd,
                        pen,
                        1.0 if contact else 0.0,
                        0.0,
                        0.0,
                        fz,
                        s,
                        fv[0],
                        fv[1],
                        fv[2],
                        vl[0],
                        vl[1],
                        vl[2],
                        ml[0],
                        ml[1],
                        ml[2],
                        c0,
                        c1,
                        c2,
                        r0 if not cart else s * fz * j20,
                        r1 if not cart else s * fz * j21,
                        r2 if not cart else s * fz * j22,
                        k0,
                        k1,
                        k2,
                        h0,
                        h1,
                        h2,
                        lim0,
                        lim1,
                        lim2,
                        a00 * u0 + a10 * u1 + a20 * u2,
                        a01 * u0 + a11 * u1 + a21 * u2,
                        a02 * u0 + a12 * u1 + a22 * u2,
                        a00 * v0 + a10 * v1 + a20 * v2,
                        a01 * v0 + a11 * v1 + a21 * v2,
                        a02 * v0 + a12 * v1 + a22 * v2,
                        e_obs,
                        e_obs + ds,
                        ds,
                        res.alpha,
                        res.alpha_o,
                        e_true,
                        tx,
                        ty,
                        tz,
                    )
                    tn += 1
                else:
                    self.trace_overflow = True
            # 10. zero-order hold + physics
            ctrl[0] = h0
            ctrl[1] = h1
            ctrl[2] = h2
            if moving:
                tx += tvx * ts
                ty += tvy * ts
                tz += tvz * ts
                spring[sx] = tx - hx
                spring[sy] = ty - hy
                spring[sz] = tz - hz
            step(model, data, nsub)
            tick += 1
            done += 1
        # write the carried state back
        self._q_true = (p0, p1, p2)
        self._q_enc = (o0, o1, o2)
        self._vel = (w0, w1, w2)
        self._tau_held = (h0, h1, h2)
        self._tau_amp = (y0, y1, y2)
        self._hist_i = hi
        self._pending_i = pi_
        self._x_prev = (xp, yp, zp)
        self._f_held_cart = (fh0, fh1, fh2)
        self.energy_true = e_true
        self.tick = tick
        self.target = (tx, ty, tz)
        self._trace_n = tn
        self.run_ticks = done
        self.run_contact_ticks = n_contact
        self.run_violation_ticks = n_viol
        self.run_excess = excess * ts
        self.run_inversion_ticks = n_inv
        self.run_dissipated = dissipated
        self.run_scaled_ticks = n_scaled
        self.run_max_penetration = max_pen
        self.last_penetration = pen
        self.last_tau_cmd = (k0, k1, k2)
        if done:
            self.last_x = (xp, yp, zp)
            self.last_alpha = res.alpha
            self.last_alpha_o = res.alpha_o
            self.last_energy_after = res.energy + res.dissipated
        data.mocap_pos[dev.mocap_target] = (tx, ty, tz)
        if not diverged:
            warn = int(np.sum(data.warning.number))
            if warn > self._warn0:
                diverged = "MuJoCo warning: " + ", ".join(
                    mujoco.mjtWarning(i).name
                    for i in range(int(mujoco.mjtWarning.mjNWARNING))
                    if data.warning[i].number > 0
                )
        if diverged:
            self.diverged = True
            self.diverged_reason = diverged
        return done

    # ------------------------------------------------------------------ observation helpers
    def device_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Handle position (m) and velocity (m/s) from encoders + FK, rendered force (N).

        The velocity is ``J·q̇`` with the loop's velocity estimate; the rendered force is
        ``J⁻ᵀ τ_applied`` with the torques held over the last tick. Computed on demand (at the
        operator rate), not in the tick.
        """
        q = self._q_enc
        r = fk_jac(q[0], q[1], q[2], self.device.kin.consts)
        if not math.isfinite(r[0]):
            nan3 = np.full(3, np.nan)
            return nan3, nan3.copy(), nan3.copy()
        a = r[3:12]
        b = r[12:15]
        inv = inv3(*a)
        w = self._vel
        xdot = [sum(inv[3 * i + j] * b[j] * w[j] for j in range(3)) for i in range(3)]
        h = self._tau_held
        u = [h[i] / b[i] for i in range(3)]
        f = [sum(a[3 * i + j] * u[i] for i in range(3)) for j in range(3)]
        return np.array(r[:3]), np.array(xdot), np.array(f)
