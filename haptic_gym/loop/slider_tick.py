"""The 5 kHz tick of the 1-DoF slider (:class:`haptic_gym.device.slider.SliderDevice`).

The same tick as :mod:`haptic_gym.loop.tick`, step for step and with the same sensing options,
on one axis: the slide (axis 2 of the loop's 3-vectors; axes 0 and 1 are inert, see
:mod:`haptic_gym.device.slider`). The kinematics is the identity (``J = 1``), so the joint and
Cartesian ports are the same port. In order:

1. read the slide (``q``, m; quantized by the sensing options' quantum through the drum radius)
   and book the true port energy of the last tick ``E_true -= f_applied(k-1)·Δq_true`` (J);
2. velocity estimate: backward difference ``Δq_enc/Ts``, its first-order low-pass, or the
   least-squares slope (:func:`haptic_gym.loop.tick.lsq_coefficients`);
3. wall force along ``+z``: ``f = K·pen - B·q̇`` with ``pen = wall_height - z`` (unilateral
   unless the wall says otherwise);
4. the feasible reference: ``f_ref`` scaled into ``±f_max``;
5. ``pc.step(f_ref, v, f_max, dx, f_held)`` on padded 3-vectors (geometry PCs get
   ``g = (0, 0, f)`` in contact and the carriage's mass scaled for the loop's delay);
6. saturation, computation delay, amplifier lag give ``f_applied``;
7. zero-order hold: ``f_applied`` goes to ``data.ctrl`` and MuJoCo takes ``substeps`` steps.

Why a Python tick and not the compiled one: the compiled tick (:mod:`haptic_gym.loop.kernel`)
is built around the Delta's closed-form FK and Jacobian and its three motors; on one axis this
Python tick runs a few times faster than the Delta's Python tick (no kinematics), which is
enough for the analytic checks and stability sweeps (``docs/env.md``). Every PC, plug-ins
included, runs through its own ``step``.
"""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np

from haptic_gym.device.slider import INERT_LIMIT_SHARE, LEVER
from haptic_gym.loop.stats import RunStats
from haptic_gym.loop.tick import _bad_command, damper_scale, lsq_coefficients, sensing_constants
from haptic_gym.loop.trace import EXCESS_TOL, PULL_TOL

__all__ = ["run_slider", "slider_quantum"]


def slider_quantum(options: Any) -> float | None:
    """The slider's encoder quantum (m): the options' angular quantum times the drum radius."""
    q = options.quantum
    return None if q is None else q * LEVER


def run_slider(loop: Any, n: int) -> tuple[RunStats, str]:
    """Run ``n`` ticks of ``loop`` on its slider device (stops early on divergence).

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
    qa = dev.qadr
    act = dev.actuator_id
    hx, hy, hz = dev.home
    ts = loop.ts
    inv_ts = 1.0 / ts
    opts = loop.options
    res_q = slider_quantum(opts)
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
    y2 = loop._tau_amp[2]
    wall = loop.wall
    zw = wall.height
    kw = wall.stiffness
    bw = wall.signed_damping
    unilateral = wall.unilateral
    lims = loop.actuators.limits
    lim = lims[2]
    lt = lim * (1.0 + EXCESS_TOL)
    il = 1.0 / lim
    pull_tol = -PULL_TOL
    pc_step = loop.pc.step
    isfinite = math.isfinite
    geo = bool(getattr(loop.pc, "uses_geometry", False))
    if geo:
        set_geo = loop.pc.set_geometry
        gvec = np.zeros(3)
        mg = memoryview(gvec)
        if loop._geo_for is None:
            # the sampled-damper inertia, scaled for the loop's delay as loop.tick.damper_inertia
            m_damp = dev.inertia() * damper_scale(loop) * np.eye(3)
            set_geo(None, m_damp)
            loop._geo_for = m_damp
    fref, vv, fmax, dxa, fheld = (np.zeros(3) for _ in range(5))
    mf, mv, md, mh = (memoryview(a) for a in (fref, vv, dxa, fheld))
    fmax[0] = fmax[1] = lim * INERT_LIMIT_SHARE  # inert axes (device/slider.py)
    fmax[2] = lim
    tvz = loop.target_velocity[2]
    tx, ty, tz = loop.target
    moving = tvz != 0.0
    tb = loop.trace_buffer
    buf = tb.buf
    tracing = buf is not None
    tn = tb.n
    tcap = buf.shape[0] if tracing else 0
    overflow = tb.overflow
    p2 = loop._q_true[2]
    o2 = loop._q_enc[2]
    w2 = loop._vel[2]
    h2 = loop._tau_held[2]
    e_true = loop.energy_true
    tick = loop.tick
    n_contact = n_viol = n_inv = n_scaled = 0
    excess = 0.0
    dissipated = 0.0
    max_pen = -math.inf
    done = 0
    diverged = ""
    res = None
    pen = loop.last_penetration
    k2 = loop.last_tau_cmd[2]
    z = hz + o2
    for _ in range(n):
        # 1. encoder + true energy of the last tick
        t2 = qpos[qa]
        if t2 - t2 != 0.0:
            diverged = "non-finite slide position"
            break
        e_true -= h2 * (t2 - p2)
        p2 = t2
        if quant:
            t2 = round(t2 / res_q) * res_q
        # 2. velocity
        d2 = t2 - o2
        o2 = t2
        if filt:
            w2 = lp * w2 + (1.0 - lp) * d2 * inv_ts
        elif lsq:
            hist[hi][2] = t2
            w2 = 0.0
            j = hi
            for c in lsq_c:
                w2 += c * hist[j][2]
                j = j - 1 if j else nw - 1
            hi = hi + 1 if hi + 1 < nw else 0
        else:
            w2 = d2 * inv_ts
        # 3. wall
        z = hz + t2
        pen = zw - z
        contact = pen > 0.0
        fz = 0.0
        if contact:
            n_contact += 1
            if pen > max_pen:
                max_pen = pen
            fz = kw * pen - bw * w2
            if unilateral and fz < 0.0:
                fz = 0.0
        # 4. feasible reference
        s = 1.0
        r2 = fz
        if abs(r2) * il > 1.0:
            s = lim / abs(r2)
            r2 *= s
            n_scaled += 1
        mf[2] = r2
        mv[2] = w2
        md[2] = d2
        mh[2] = h2
        # 5. passivity controller
        if geo:
            if contact:
                mg[2] = fz if fz != 0.0 else 1.0
                set_geo(gvec)
            else:
                set_geo(None)
        res = pc_step(fref, vv, fmax, dxa, fheld)
        try:
            c0, c1, c2 = res.f_cmd.tolist()
        except (AttributeError, TypeError, ValueError):
            diverged = _bad_command(loop.pc, res)
            break
        if not (isfinite(c0) and isfinite(c1) and isfinite(c2)):
            diverged = _bad_command(loop.pc, res)
            break
        dissipated += res.dissipated
        # 6. saturation, delay, amplifier (the motor acts on axis 2 only)
        k2 = c2
        h2 = k2
        if h2 > lim:
            excess += (h2 - lim) * il
            if h2 > lt:
                n_viol += 1
            h2 = lim
        elif h2 < -lim:
            excess += (-lim - h2) * il
            if h2 < -lt:
                n_viol += 1
            h2 = -lim
        if nd:
            slot = pending[pi_]
            u2 = slot[2]
            slot[2] = h2
            pi_ = pi_ + 1 if pi_ + 1 < nd else 0
            h2 = u2
        if amp:
            u2 = h2
            h2 = u2 + (y2 - u2) * amp_g
            y2 = u2 + (y2 - u2) * amp_a
        if contact and k2 < pull_tol:
            n_inv += 1
        if tracing:
            if tn < tcap:
                e_obs = res.energy
                ds = res.dissipated
                buf[tn] = (
                    tick * ts,
                    0.0,
                    0.0,
                    t2,
                    0.0,
                    0.0,
                    w2,
                    hx,
                    hy,
                    z,
                    0.0,
                    0.0,
                    w2,
                    pen,
                    1.0 if contact else 0.0,
                    0.0,
                    0.0,
                    fz,
                    s,
                    0.0,
                    0.0,
                    r2,
                    0.0,
                    0.0,
                    w2,
                    fmax[0],
                    fmax[1],
                    lim,
                    c0,
                    c1,
                    c2,
                    0.0,
                    0.0,
                    r2,
                    0.0,
                    0.0,
                    k2,
                    0.0,
                    0.0,
                    h2,
                    lims[0],
                    lims[1],
                    lim,
                    0.0,
                    0.0,
                    h2,
                    0.0,
                    0.0,
                    k2,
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
        # 7. zero-order hold + physics
        ctrl[act] = h2
        if moving:
            tz += tvz * ts
            spring[qa] = tz - hz
        step(model, data, nsub)
        tick += 1
        done += 1
    loop._q_true = (0.0, 0.0, p2)
    loop._q_enc = (0.0, 0.0, o2)
    loop._vel = (0.0, 0.0, w2)
    loop._tau_held = (0.0, 0.0, h2)
    loop._tau_amp = (0.0, 0.0, y2)
    loop._hist_i = hi
    loop._pending_i = pi_
    loop._x_prev = (hx, hy, hz + o2)
    loop._f_held_cart = (0.0, 0.0, h2)
    loop.energy_true = e_true
    loop.tick = tick
    loop.target = (tx, ty, tz)
    data.mocap_pos[dev.mocap_target] = (hx, hy, tz)
    tb.n = tn
    tb.overflow = overflow
    loop.last_penetration = pen
    loop.last_tau_cmd = (0.0, 0.0, k2)
    if done:
        loop.last_x = (hx, hy, hz + o2)
        loop.last_alpha = res.alpha
        loop.last_alpha_o = res.alpha_o
        loop.last_energy_after = res.energy + res.dissipated
        if not diverged:
            loop.last_xdot = (0.0, 0.0, w2)
            loop.last_force = (0.0, 0.0, h2)
    stats = RunStats(done, n_contact, n_viol, excess * ts, n_inv, dissipated, n_scaled, max_pen)
    return stats, diverged
