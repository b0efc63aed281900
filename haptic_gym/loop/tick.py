"""The 5 kHz tick in Python: encoders → velocity → FK/J → wall → port → PC → torque → physics.

:func:`run_python` runs any PC, a plug-in written in Python included; the compiled tick
(:mod:`haptic_gym.loop.kernel`) mirrors it operation for operation for the built-in PCs, and
the tests hold the two to the same trajectory. One tick (``Ts = 0.2 ms``), in order:

1. read the three encoders (the actuated hinge angles, quantized to the encoder's quantum when
   the sensing options have one) and book the **true** port energy of the last tick,
   ``E_true -= τ_applied(k-1)·Δq_true`` (J; the work the motors really did);
2. velocity estimate (:mod:`haptic_gym.device.options`): backward difference
   ``q̇ = Δq_enc / Ts``, a first-order low-pass of it, or the slope of a least-squares line
   through the last few samples;
3. closed-form FK and the Jacobian pieces (:func:`haptic_gym.device.kinematics.fk_jac` and
   :func:`~haptic_gym.device.kinematics.inv3`: ``J = A⁻¹ diag(b)``);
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
attribute hoisted into locals once per call, no allocation of numpy arrays, and trace recording
behind a single branch (free when off).
"""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np

from haptic_gym.device.kinematics import fk_jac, inv3
from haptic_gym.loop.stats import RunStats
from haptic_gym.loop.trace import EXCESS_TOL, PULL_TOL

__all__ = ["damper_inertia", "loop_delay", "lsq_coefficients", "port_inertia", "run_python"]


def lsq_coefficients(window: int, ts: float) -> list[float]:
    """Weights ``c_i`` of the least-squares slope ``q̇ = Σ_i c_i q(k - i)`` over ``window``
    samples ``ts`` apart (``i`` = age in ticks; rad → rad/s)."""
    nw = window
    return [(0.5 * (nw - 1) - i) * 12.0 / (nw * (nw * nw - 1)) / ts for i in range(nw)]


def port_inertia(loop: Any) -> np.ndarray:
    """The device's own inertia in the loop's port coordinates at the encoders' configuration.

    The closed form of :func:`~haptic_gym.device.kinematics.joint_inertia` (kg·m², a lower
    bound of MuJoCo's ``Gᵀ M G`` within 1e-5 of it) in the joint port; in the Cartesian port
    :func:`~haptic_gym.device.kinematics.cartesian_inertia`, ``Λ = J⁻ᵀ M J⁻¹`` (kg). Plain
    floats: the compiled tick runs the same functions
    (:meth:`~haptic_gym.device.model.DeltaDevice.joint_inertia`).
    """
    return loop.device.joint_inertia(loop.encoder_angles, cartesian=loop.port == "cartesian")


def loop_delay(loop: Any) -> float:
    """The loop's known delay between a motion and the torque that answers it (s).

    The computation delay (``delay_ticks``), the velocity estimator's group delay at low
    frequency (a first-order low-pass ``1/(2π f_c)``; the least-squares window
    ``(N-1)/2`` samples) and the amplifier's lag ``1/(2π f_bw)``: 0 for the ``ideal`` preset,
    0.60 ms for ``realistic``.
    """
    o, ts = loop.options, loop.ts
    td = o.delay_ticks * ts
    if o.velocity == "lowpass":
        td += 1.0 / (2.0 * math.pi * o.velocity_cutoff)
    elif o.velocity == "lsq":
        td += 0.5 * (o.velocity_window - 1) * ts
    if o.amplifier_bandwidth is not None:
        td += 1.0 / (2.0 * math.pi * o.amplifier_bandwidth)
    return td


def damper_scale(loop: Any) -> float:
    """``Ts/(Ts + 2T_d)``: the factor the loop's known delay (:func:`loop_delay`) puts on the
    inertia a sampled damper is sized on (:func:`damper_inertia`; 1 for ideal sensing)."""
    ts = loop.ts
    return ts / (ts + 2.0 * loop_delay(loop))


def sensing_constants(opts: Any, ts: float) -> tuple[float, float, float]:
    """The per-run constants of the velocity filter and the amplifier lag.

    Returns:
        ``(lp, amp_a, amp_g)``: the first-order low-pass's ``exp(-2π f_c Ts)`` (0.0 unless
        ``opts.velocity == "lowpass"``), and the amplifier's ``exp(-λ)`` and ``(1 - exp(-λ))/λ``
        with ``λ = 2π f_bw Ts`` (its tick's mean response; both 0.0 without an amplifier lag).
    """
    lp = math.exp(-2.0 * math.pi * opts.velocity_cutoff * ts) if opts.velocity == "lowpass" else 0.0
    if opts.amplifier_bandwidth is None:
        return lp, 0.0, 0.0
    lam = 2.0 * math.pi * opts.amplifier_bandwidth * ts
    amp_a = math.exp(-lam)
    return lp, amp_a, (1.0 - amp_a) / lam


#: The damper inertia is recomputed when an encoder angle has moved this far (rad) since the
#: last computation: the device's inertia changes by about 0.3 % over 0.01 rad (3.0-3.5e-3
#: kg·m² at home to 3.3-3.8e-3 at the workspace's edge, ~0.3 rad away), and a MuJoCo mass
#: matrix per operator step would cost a fifth of the compiled tick.
INERTIA_STEP = 0.01


def damper_inertia(loop: Any) -> np.ndarray:
    """The inertia a geometry PC sizes its sampled-damper bound on (port units).

    A damper ``α`` held over ``Ts`` on an inertia ``m`` is stable for ``α < 2m/Ts``; with a
    delay ``T_d`` between the motion and the force the bound shrinks to ``2m/(Ts + 2T_d)``
    (Hulin et al., IEEE TCST 2014, the bound issue 12 checks). The PCs size their bounds on
    ``Ts`` alone (``prioritized-active-set`` takes half of ``2m/Ts``: the no-reversal bound
    ``m/Ts``), so the loop hands them ``m·Ts/(Ts + 2T_d)``: the device's own inertia
    (:func:`port_inertia`) scaled by the loop's known delay (:func:`loop_delay`); unscaled for
    ideal sensing. Kept until an encoder angle moves by :data:`INERTIA_STEP` (the state
    decides, so both ticks agree).
    """
    q = loop.encoder_angles
    cached = loop._damper_inertia
    if (
        cached is not None
        and max(abs(a - b) for a, b in zip(q, cached[0], strict=True)) < INERTIA_STEP
    ):
        return cached[1]
    m = port_inertia(loop) * damper_scale(loop)
    loop._damper_inertia = (q, m)
    return m


def _bad_command(pc: Any, res: Any) -> str:
    """The divergence reason for a PC whose ``step`` returned no usable command: its name and
    the offending value (the episode ends as a failure blamed on the PC, never clipped)."""
    name = getattr(pc, "name", "") or type(pc).__name__
    f = getattr(res, "f_cmd", res)
    try:
        shown = np.asarray(f, dtype=float).tolist()
    except (TypeError, ValueError):
        shown = repr(f)
    return (
        f"the PC {name!r} returned an unusable command {shown!r} "
        "(expected 3 finite numbers in Dissipation.f_cmd)"
    )


def _pc_raised(pc: Any, exc: BaseException) -> str:
    """The divergence reason for a PC whose ``step`` raised: its name and the exception."""
    name = getattr(pc, "name", "") or type(pc).__name__
    msg = " ".join(str(exc).split())
    return f"the PC {name!r} raised {type(exc).__name__}: {msg[:300]}"


def run_python(loop: Any, n: int) -> tuple[RunStats, str]:
    """Run ``n`` ticks of ``loop`` in Python (stops early on divergence).

    Returns:
        The run's :class:`~haptic_gym.loop.stats.RunStats` and the divergence reason (``""``
        when none).
    """
    dev = loop.device
    model, data = dev.model, dev.data
    step = mujoco.mj_step
    nsub = loop.substeps
    qpos = memoryview(data.qpos)
    ctrl = memoryview(data.ctrl)
    spring = memoryview(model.qpos_spring)
    ia, ib, ic = dev.qadr_base
    sx, sy, sz = dev.qadr_slide
    hx, hy, hz = dev.home
    consts = dev.kin.consts
    ts = loop.ts
    inv_ts = 1.0 / ts
    opts = loop.options
    res_q = opts.quantum
    quant = res_q is not None
    filt = opts.velocity == "lowpass"
    lsq = opts.velocity == "lsq"
    hist = loop._hist
    nw = len(hist)
    hi = loop._hist_i
    lsq_c = lsq_coefficients(nw, ts) if lsq else []
    pending = loop._pending
    nd = len(pending)
    pi_ = loop._pending_i
    amp = opts.amplifier_bandwidth is not None
    lp, amp_a, amp_g = sensing_constants(opts, ts)
    y0, y1, y2 = loop._tau_amp
    wall = loop.wall
    zw = wall.height
    kw = wall.stiffness
    bw = wall.signed_damping
    unilateral = wall.unilateral
    lim0, lim1, lim2 = loop.actuators.limits
    # counted as a violation beyond rounding, as the metrics do (saturation stays exact)
    lt0 = lim0 * (1.0 + EXCESS_TOL)
    lt1 = lim1 * (1.0 + EXCESS_TOL)
    lt2 = lim2 * (1.0 + EXCESS_TOL)
    pull_tol = -PULL_TOL
    il0, il1, il2 = 1.0 / lim0, 1.0 / lim1, 1.0 / lim2
    cart = loop.port == "cartesian"
    pc_step = loop.pc.step
    isfinite = math.isfinite
    # PCs that read the port geometry (uses_geometry): the pull direction every tick, the
    # device's own inertia once per run (it changes with the configuration, slowly)
    geo = bool(getattr(loop.pc, "uses_geometry", False))
    if geo:
        set_geo = loop.pc.set_geometry
        gvec = np.zeros(3)
        mg = memoryview(gvec)
        m_damp = damper_inertia(loop)
        if loop._geo_for is not m_damp:  # else the PC holds it already
            set_geo(None, m_damp)
            loop._geo_for = m_damp
    fref, vv, fmax, dxa, fheld = (np.zeros(3) for _ in range(5))
    mf, mv, mm, md, mh = (memoryview(a) for a in (fref, vv, fmax, dxa, fheld))
    if not cart:
        mm[0] = lim0
        mm[1] = lim1
        mm[2] = lim2
    tvx, tvy, tvz = loop.target_velocity
    tx, ty, tz = loop.target
    moving = tvx != 0.0 or tvy != 0.0 or tvz != 0.0
    tb = loop.trace_buffer
    buf = tb.buf
    tracing = buf is not None
    tn = tb.n
    tcap = buf.shape[0] if tracing else 0
    overflow = tb.overflow
    # carried state
    p0, p1, p2 = loop._q_true
    o0, o1, o2 = loop._q_enc
    w0, w1, w2 = loop._vel
    h0, h1, h2 = loop._tau_held
    xp, yp, zp = loop._x_prev
    fh0, fh1, fh2 = loop._f_held_cart
    e_true = loop.energy_true
    tick = loop.tick
    # run accumulators
    n_contact = n_viol = n_inv = n_scaled = 0
    excess = 0.0
    dissipated = 0.0
    max_pen = -math.inf
    done = 0
    diverged = ""
    res = ok = None
    pen = loop.last_penetration
    k0, k1, k2 = loop.last_tau_cmd
    i00 = i01 = i02 = i10 = i11 = i12 = i20 = i21 = i22 = 0.0
    j20 = j21 = j22 = 0.0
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
        # 3. kinematics: A ṗ = diag(b) q̇, J = A⁻¹ diag(b)
        r = fk_jac(t0, t1, t2, consts)
        x = r[0]
        if x != x:
            diverged = "device left the workspace (no FK solution)"
            break
        y = r[1]
        z = r[2]
        a00, a01, a02, a10, a11, a12, a20, a21, a22 = r[3:12]
        b0 = r[12]
        b1 = r[13]
        b2 = r[14]
        pen = zw - z
        contact = pen > 0.0
        if cart or tracing or contact:
            i00, i01, i02, i10, i11, i12, i20, i21, i22 = inv3(
                a00, a01, a02, a10, a11, a12, a20, a21, a22
            )
            j20 = i20 * b0
            j21 = i21 * b1
            j22 = i22 * b2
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
            u0 = abs(lim0 / b0)
            u1 = abs(lim1 / b1)
            u2 = abs(lim2 / b2)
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
        if geo:
            if contact and not cart:
                # g = J⁻¹ f_wall: g·τ is the Cartesian force's component along the wall force
                # (along the wall's normal while the wall renders nothing)
                gz = fz if fz != 0.0 else 1.0
                mg[0] = a02 / b0 * gz
                mg[1] = a12 / b1 * gz
                mg[2] = a22 / b2 * gz
                set_geo(gvec)
            else:
                set_geo(None)  # Cartesian port: g = f_ref, the wall force itself
        try:
            res = pc_step(fref, vv, fmax, dxa, fheld)
        except Exception as exc:  # a plug-in's bug: the episode fails, blamed on the PC
            diverged = _pc_raised(loop.pc, exc)
            break
        try:
            c0, c1, c2 = res.f_cmd.tolist()
        except (AttributeError, TypeError, ValueError):
            diverged = _bad_command(loop.pc, res)
            break
        if not (isfinite(c0) and isfinite(c1) and isfinite(c2)):
            diverged = _bad_command(loop.pc, res)
            break
        ok = res  # the last usable result (a bad one never reaches the loop's state)
        dissipated += res.dissipated
        # 8. torque
        if cart:
            k0 = (i00 * c0 + i10 * c1 + i20 * c2) * b0
            k1 = (i01 * c0 + i11 * c1 + i21 * c2) * b1
            k2 = (i02 * c0 + i12 * c1 + i22 * c2) * b2
        else:
            k0, k1, k2 = c0, c1, c2
        # 9. saturation, delay, amplifier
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
        if nd:
            slot = pending[pi_]
            u0 = slot[0]
            u1 = slot[1]
            u2 = slot[2]
            slot[0] = h0
            slot[1] = h1
            slot[2] = h2
            pi_ = pi_ + 1 if pi_ + 1 < nd else 0
            h0 = u0
            h1 = u1
            h2 = u2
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
                e_obs = res.energy
                ds = res.dissipated
                row = buf[tn]
                row[:] = (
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
                    mf[0],
                    mf[1],
                    mf[2],
                    mv[0],
                    mv[1],
                    mv[2],
                    mm[0],
                    mm[1],
                    mm[2],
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
                overflow = True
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
    loop._q_true = (p0, p1, p2)
    loop._q_enc = (o0, o1, o2)
    loop._vel = (w0, w1, w2)
    loop._tau_held = (h0, h1, h2)
    loop._tau_amp = (y0, y1, y2)
    loop._hist_i = hi
    loop._pending_i = pi_
    loop._x_prev = (xp, yp, zp)
    loop._f_held_cart = (fh0, fh1, fh2)
    loop.energy_true = e_true
    loop.tick = tick
    loop.target = (tx, ty, tz)
    tb.n = tn
    tb.overflow = overflow
    loop.last_penetration = pen
    loop.last_tau_cmd = (k0, k1, k2)
    if done:
        loop.last_x = (xp, yp, zp)
        loop.last_alpha = ok.alpha
        loop.last_alpha_o = ok.alpha_o
        loop.last_energy_after = ok.energy + ok.dissipated
        if not diverged:
            # what the operator perceives after the run: J·q̇ and J⁻ᵀ τ_applied at the last read
            i00, i01, i02, i10, i11, i12, i20, i21, i22 = inv3(
                a00, a01, a02, a10, a11, a12, a20, a21, a22
            )
            loop.last_xdot = (
                (i00 * b0) * w0 + (i01 * b1) * w1 + (i02 * b2) * w2,
                (i10 * b0) * w0 + (i11 * b1) * w1 + (i12 * b2) * w2,
                (i20 * b0) * w0 + (i21 * b1) * w1 + (i22 * b2) * w2,
            )
            u0 = h0 / b0
            u1 = h1 / b1
            u2 = h2 / b2
            loop.last_force = (
                a00 * u0 + a10 * u1 + a20 * u2,
                a01 * u0 + a11 * u1 + a21 * u2,
                a02 * u0 + a12 * u1 + a22 * u2,
            )
    stats = RunStats(done, n_contact, n_viol, excess * ts, n_inv, dissipated, n_scaled, max_pen)
    return stats, diverged
