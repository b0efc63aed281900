"""The 5 kHz tick as one compiled kernel (numba), MuJoCo stepped through its C API.

:func:`run_kernel` runs ``n`` ticks without returning to Python: encoders, velocity estimate,
FK/Jacobian (:func:`haptic_gym.device.kinematics.fk_jac`, compiled from the same source), the
wall, the port mapping and feasible reference, the PC
(:func:`haptic_gym.passivity.kernels.pc_step`), saturation, delay and amplifier lag, the trace
row, and ``mj_step`` called through ``ctypes`` on the model's and data's addresses. It mirrors
:func:`haptic_gym.loop.tick.run_python` operation for operation, so the two give the same
trajectory (the tests hold them to 1e-12 over whole episodes for every built-in PC, both
observers and both ports).

Layouts (float64 unless noted; indices are the module constants below):

* ``cfg``: constants of a run (geometry, wall, limits, sensing, target velocity);
* ``idx`` (int64): qpos addresses of the three actuated hinges and the three platform slides;
* ``st``: state carried between runs (angles, velocity, held torque, amplifier, rings'
  positions, energies, target, last results), read and written in place;
* ``hist`` (nw × 3) and ``pend`` (nd × 3): the least-squares window and the delay ring;
* ``acc``: the run's accumulators (ticks, contact, violation, pull, scaled ticks, excess,
  dissipation, peak penetration, divergence code), written by the kernel.
* ``pc_params``, ``pc_state``: the PC's kernel arrays (:func:`kernel_spec`). For a PC with
  ``uses_geometry`` (``cfg[C_GEO]``) the kernel computes the damper inertia at the start of a
  run when an encoder angle has moved :data:`~haptic_gym.loop.tick.INERTIA_STEP` since the last
  time (the closed form :func:`~haptic_gym.device.kinematics.joint_inertia`, the cache in
  ``st[S_IV:S_IM + 6]`` mirroring the loop's ``_damper_inertia``, as the Python tick's
  :func:`~haptic_gym.loop.tick.damper_inertia`), writes the ``M⁻¹`` the Python PC would derive
  from it into ``pc_params``, and writes the pull slots every tick:
  ``g = J⁻¹ f_wall = f_z·(a02/b0, a12/b1, a22/b2)`` in the joint port
  while the wall pushes, else ``g = f_ref`` (``pull = 0``), and the PC object is left holding
  the last tick's ``g`` (:func:`~haptic_gym.passivity.kernels.write_back`).

numba is optional: :data:`AVAILABLE` is ``False`` without it and the loop runs its Python tick.
The first call compiles (about 10-20 s); ``cache=True`` keeps the machine code on disk (next to
this file, or under ``NUMBA_CACHE_DIR``), so later processes load it in about a second.
"""

from __future__ import annotations

import ctypes
import hashlib
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from haptic_gym.device import kinematics as _kin
from haptic_gym.loop.stats import RunStats
from haptic_gym.passivity import kernels as _pck

try:
    import numba
except ImportError:  # optional
    numba = None

AVAILABLE: bool = numba is not None and _pck.AVAILABLE

# ---------------------------------------------------------------- cfg layout
C_KIN = 0  # 9 geometry constants
C_ZW, C_KW, C_BW, C_UNI = 9, 10, 11, 12
C_LIM = 13  # 3
C_LT = 16  # 3 (limits × (1 + EXCESS_TOL))
C_IL = 19  # 3 (1 / limits)
C_PULL = 22
C_CART = 23
C_RES = 24  # encoder quantum (0: exact)
C_FILT, C_LP, C_LSQ = 25, 26, 27
C_AMP, C_AMP_A, C_AMP_G = 28, 29, 30
C_TS, C_INV_TS, C_NSUB = 31, 32, 33
C_TV = 34  # 3: target velocity (m/s)
C_MOVING = 37
C_HOME = 38  # 3
C_GEO = 41  # 1.0: the PC reads the port geometry (uses_geometry): g every tick into pc_params
C_IC = 42  # 7 constants of the closed-form joint inertia (DeltaDevice.inertia_consts)
C_ISCALE = 49  # Ts / (Ts + 2 T_d): the damper inertia's delay scaling (loop.tick.damper_inertia)
C_ISTEP = 50  # loop.tick.INERTIA_STEP (rad)
CFG_SIZE = 51
# ---------------------------------------------------------------- st layout
S_P = 0  # 3 true angles of the last read
S_O = 3  # 3 encoder angles of the last read
S_W = 6  # 3 velocity estimate
S_H = 9  # 3 torque applied over the last tick
S_XP = 12  # 3 handle position of the last tick (FK)
S_FH = 15  # 3 Cartesian force applied over the last tick
S_ETRUE = 18
S_TICK = 19
S_TGT = 20  # 3 hand target
S_Y = 23  # 3 amplifier output at the end of the last tick
S_HI = 26  # lsq ring position
S_PI = 27  # delay ring position
S_K = 28  # 3 last commanded torque
S_PEN = 31
S_ALPHA, S_ALPHA_O, S_E_AFTER = 32, 33, 34
S_TN = 35  # trace rows written
S_XDOT = 36  # 3 handle velocity J·q̇ after the run (m/s)
S_F = 39  # 3 rendered force J⁻ᵀ τ_applied after the run (N)
S_IV = 42  # 1.0: the damper inertia below is set (loop._damper_inertia)
S_IQ = 43  # 3 encoder angles it was computed at (rad)
S_IM = 46  # 6 its upper triangle (port units)
ST_SIZE = 52
# ---------------------------------------------------------------- acc layout
A_DONE, A_CONTACT, A_VIOL, A_INV, A_SCALED = 0, 1, 2, 3, 4
A_EXCESS, A_DISS, A_MAXPEN, A_DIVERGED, A_OVERFLOW = 5, 6, 7, 8, 9
A_INERTIA = 10  # 1.0: the run recomputed the damper inertia (st[S_IQ:S_IM + 6])
ACC_SIZE = 11
# The geometry slots of the PC's params (haptic_gym.passivity.kernels.P_PULL, P_G), copied:
# numba's cache of this file is keyed on this file only, so a change there must fail here.
_P_PULL = 4
_P_G = 5
_P_MINV = 8
if (_P_PULL, _P_G, _P_MINV) != (_pck.P_PULL, _pck.P_G, _pck.P_MINV):
    raise RuntimeError(
        "haptic_gym.loop.kernel: its copies of kernels.P_PULL/P_G/P_MINV "
        f"({_P_PULL}, {_P_G}, {_P_MINV}) differ from kernels.py's "
        f"({_pck.P_PULL}, {_pck.P_G}, {_pck.P_MINV}); update kernel.py"
    )
#: Divergence codes of ``acc[A_DIVERGED]``.
DIVERGED_REASONS = {
    1: "non-finite joint angles",
    2: "device left the workspace (no FK solution)",
    3: "the PC refused its input",
}


def _mj_step_fn():
    """``mj_step(const mjModel*, mjData*)`` of the loaded MuJoCo library, through ctypes."""
    import mujoco

    folder = os.path.dirname(mujoco.__file__)
    names = sorted(f for f in os.listdir(folder) if f.startswith("libmujoco.so"))
    if not names:  # other platforms: the symbol is in the extension's process image
        lib = ctypes.CDLL(None)
    else:
        lib = ctypes.CDLL(os.path.join(folder, names[-1]))
    fn = lib.mj_step
    fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    fn.restype = None
    return fn


MJ_STEP = _mj_step_fn() if AVAILABLE else None

if AVAILABLE:
    _fk_jac = numba.njit(cache=True, inline="always")(_kin.fk_jac)
    _joint_inertia = numba.njit(cache=True)(_kin.joint_inertia)
    _cartesian_inertia = numba.njit(cache=True)(_kin.cartesian_inertia)
    _pc_step = _pck.pc_step
    _njit = numba.njit(cache=True)
else:  # pragma: no cover - the loop does not call the kernel without numba
    _fk_jac = _kin.fk_jac
    _joint_inertia = _kin.joint_inertia
    _cartesian_inertia = _kin.cartesian_inertia
    _pc_step = _pck.pc_step

    def _njit(f):
        return f


kernel_spec = _pck.kernel_spec
read_state = _pck.read_state
#: The PCs the compiled tick runs (their kernel ids).
KERNEL_IDS = _pck.PC_IDS


def supports(pc: object) -> bool:
    """Whether ``pc`` has a kernel form (one of the built-in classes, unmodified)."""
    return _pck.kernel_spec(pc) is not None


def _tick_loop(
    n,
    step,
    m_addr,
    d_addr,
    qpos,
    ctrl,
    spring,
    idx,
    cfg,
    lsq_c,
    st,
    hist,
    pend,
    pc_id,
    pc_params,
    pc_state,
    buf,
    acc,
    fref,
    vv,
    fmax,
    dxa,
    fheld,
    pc_out,
):
    """``n`` ticks; mirrors :func:`haptic_gym.loop.tick.run_python` line for line."""
    ia = idx[0]
    ib = idx[1]
    ic = idx[2]
    sx = idx[3]
    sy = idx[4]
    sz = idx[5]
    consts = (
        cfg[0],
        cfg[1],
        cfg[2],
        cfg[3],
        cfg[4],
        cfg[5],
        cfg[6],
        cfg[7],
        cfg[8],
    )
    inc = (
        cfg[C_IC],
        cfg[C_IC + 1],
        cfg[C_IC + 2],
        cfg[C_IC + 3],
        cfg[C_IC + 4],
        cfg[C_IC + 5],
        cfg[C_IC + 6],
    )
    zw = cfg[C_ZW]
    kw = cfg[C_KW]
    bw = cfg[C_BW]
    unilateral = cfg[C_UNI] != 0.0
    lim0 = cfg[C_LIM]
    lim1 = cfg[C_LIM + 1]
    lim2 = cfg[C_LIM + 2]
    lt0 = cfg[C_LT]
    lt1 = cfg[C_LT + 1]
    lt2 = cfg[C_LT + 2]
    il0 = cfg[C_IL]
    il1 = cfg[C_IL + 1]
    il2 = cfg[C_IL + 2]
    pull_tol = cfg[C_PULL]
    cart = cfg[C_CART] != 0.0
    res_q = cfg[C_RES]
    quant = res_q != 0.0
    filt = cfg[C_FILT] != 0.0
    lp = cfg[C_LP]
    lsq = cfg[C_LSQ] != 0.0
    amp = cfg[C_AMP] != 0.0
    amp_a = cfg[C_AMP_A]
    amp_g = cfg[C_AMP_G]
    ts = cfg[C_TS]
    inv_ts = cfg[C_INV_TS]
    nsub = int(cfg[C_NSUB])
    tvx = cfg[C_TV]
    tvy = cfg[C_TV + 1]
    tvz = cfg[C_TV + 2]
    moving = cfg[C_MOVING] != 0.0
    geo = cfg[C_GEO] != 0.0
    hx = cfg[C_HOME]
    hy = cfg[C_HOME + 1]
    hz = cfg[C_HOME + 2]
    nw = lsq_c.shape[0]
    nd = pend.shape[0]
    hi = int(st[S_HI])
    pi_ = int(st[S_PI])
    tcap = buf.shape[0]
    tracing = tcap > 0
    tn = int(st[S_TN])
    overflow = acc[A_OVERFLOW] != 0.0
    p0 = st[S_P]
    p1 = st[S_P + 1]
    p2 = st[S_P + 2]
    o0 = st[S_O]
    o1 = st[S_O + 1]
    o2 = st[S_O + 2]
    w0 = st[S_W]
    w1 = st[S_W + 1]
    w2 = st[S_W + 2]
    h0 = st[S_H]
    h1 = st[S_H + 1]
    h2 = st[S_H + 2]
    xp = st[S_XP]
    yp = st[S_XP + 1]
    zp = st[S_XP + 2]
    fh0 = st[S_FH]
    fh1 = st[S_FH + 1]
    fh2 = st[S_FH + 2]
    e_true = st[S_ETRUE]
    tick = st[S_TICK]
    tx = st[S_TGT]
    ty = st[S_TGT + 1]
    tz = st[S_TGT + 2]
    y0 = st[S_Y]
    y1 = st[S_Y + 1]
    y2 = st[S_Y + 2]
    k0 = st[S_K]
    k1 = st[S_K + 1]
    k2 = st[S_K + 2]
    pen = st[S_PEN]
    n_contact = 0
    n_viol = 0
    n_inv = 0
    n_scaled = 0
    excess = 0.0
    dissipated = 0.0
    max_pen = -math.inf
    done = 0
    diverged = 0
    i00 = i01 = i02 = i10 = i11 = i12 = i20 = i21 = i22 = 0.0
    j20 = j21 = j22 = 0.0
    xd = yd = zd = 0.0
    r0 = r1 = r2 = 0.0
    u0 = u1 = u2 = 0.0
    a00 = a01 = a02 = a10 = a11 = a12 = a20 = a21 = a22 = 0.0
    b0 = b1 = b2 = 1.0
    if not cart:
        fmax[0] = lim0
        fmax[1] = lim1
        fmax[2] = lim2
    if geo:  # the damper inertia, once per run, as run_python (loop.tick.damper_inertia)
        stp = cfg[C_ISTEP]
        if (
            st[S_IV] == 0.0
            or max(abs(o0 - st[S_IQ]), abs(o1 - st[S_IQ + 1]), abs(o2 - st[S_IQ + 2])) >= stp
        ):
            ri = _fk_jac(o0, o1, o2, consts)
            iq = _inv3(ri[3], ri[4], ri[5], ri[6], ri[7], ri[8], ri[9], ri[10], ri[11])
            mi = _joint_inertia(ri, iq, o0, o1, o2, consts, inc)
            if cart:
                mi = _cartesian_inertia(ri, mi)
            sc = cfg[C_ISCALE]
            for k in range(6):
                st[S_IM + k] = mi[k] * sc
            st[S_IQ] = o0
            st[S_IQ + 1] = o1
            st[S_IQ + 2] = o2
            st[S_IV] = 1.0
            acc[A_INERTIA] = 1.0
        # M⁻¹ by cofactors, as PrioritizedActiveSet derives it from the inertia it is handed
        ma = st[S_IM]
        mb = st[S_IM + 1]
        mc = st[S_IM + 2]
        md = st[S_IM + 3]
        me = st[S_IM + 4]
        mf = st[S_IM + 5]
        q00 = md * mf - me * me
        q01 = mc * me - mb * mf
        q02 = mb * me - mc * md
        kd = 1.0 / (ma * q00 + mb * q01 + mc * q02)
        pc_params[_P_MINV] = q00 * kd
        pc_params[_P_MINV + 1] = q01 * kd
        pc_params[_P_MINV + 2] = q02 * kd
        pc_params[_P_MINV + 3] = (ma * mf - mc * mc) * kd
        pc_params[_P_MINV + 4] = (mb * mc - ma * me) * kd
        pc_params[_P_MINV + 5] = (ma * md - mb * mb) * kd
    for _ in range(n):
        # 1. encoders + true energy of the last tick
        t0 = qpos[ia]
        t1 = qpos[ib]
        t2 = qpos[ic]
        chk = t0 + t1 + t2
        if chk - chk != 0.0:
            diverged = 1
            break
        e_true -= h0 * (t0 - p0) + h1 * (t1 - p1) + h2 * (t2 - p2)
        p0 = t0
        p1 = t1
        p2 = t2
        if quant:
            # np.rint rounds half to even, as Python's round() in the Python tick does
            t0 = np.rint(t0 / res_q) * res_q
            t1 = np.rint(t1 / res_q) * res_q
            t2 = np.rint(t2 / res_q) * res_q
        # 2. velocity
        d0 = t0 - o0
        d1 = t1 - o1
        d2 = t2 - o2
        o0 = t0
        o1 = t1
        o2 = t2
        if filt:
            w0 = lp * w0 + (1.0 - lp) * d0 * inv_ts
            w1 = lp * w1 + (1.0 - lp) * d1 * inv_ts
            w2 = lp * w2 + (1.0 - lp) * d2 * inv_ts
        elif lsq:
            hist[hi, 0] = t0
            hist[hi, 1] = t1
            hist[hi, 2] = t2
            w0 = 0.0
            w1 = 0.0
            w2 = 0.0
            j = hi
            for ci in range(nw):
                c = lsq_c[ci]
                w0 += c * hist[j, 0]
                w1 += c * hist[j, 1]
                w2 += c * hist[j, 2]
                j = j - 1 if j else nw - 1
            hi = hi + 1 if hi + 1 < nw else 0
        else:
            w0 = d0 * inv_ts
            w1 = d1 * inv_ts
            w2 = d2 * inv_ts
        # 3. kinematics
        r = _fk_jac(t0, t1, t2, consts)
        x = r[0]
        if x != x:
            diverged = 2
            break
        y = r[1]
        z = r[2]
        a00 = r[3]
        a01 = r[4]
        a02 = r[5]
        a10 = r[6]
        a11 = r[7]
        a12 = r[8]
        a20 = r[9]
        a21 = r[10]
        a22 = r[11]
        b0 = r[12]
        b1 = r[13]
        b2 = r[14]
        pen = zw - z
        contact = pen > 0.0
        if cart or tracing or contact:
            iv = _inv3(a00, a01, a02, a10, a11, a12, a20, a21, a22)
            i00 = iv[0]
            i01 = iv[1]
            i02 = iv[2]
            i10 = iv[3]
            i11 = iv[4]
            i12 = iv[5]
            i20 = iv[6]
            i21 = iv[7]
            i22 = iv[8]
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
            r0 = 0.0
            r1 = 0.0
            r2 = 0.0
            s = 1.0
        if cart:
            xd = (i00 * b0) * w0 + (i01 * b1) * w1 + (i02 * b2) * w2
            yd = (i10 * b0) * w0 + (i11 * b1) * w1 + (i12 * b2) * w2
            fref[0] = 0.0
            fref[1] = 0.0
            fref[2] = s * fz
            vv[0] = xd
            vv[1] = yd
            vv[2] = zd
            u0 = abs(lim0 / b0)
            u1 = abs(lim1 / b1)
            u2 = abs(lim2 / b2)
            fmax[0] = abs(a00) * u0 + abs(a10) * u1 + abs(a20) * u2
            fmax[1] = abs(a01) * u0 + abs(a11) * u1 + abs(a21) * u2
            fmax[2] = abs(a02) * u0 + abs(a12) * u1 + abs(a22) * u2
            dxa[0] = x - xp
            dxa[1] = y - yp
            dxa[2] = z - zp
            fheld[0] = fh0
            fheld[1] = fh1
            fheld[2] = fh2
        else:
            fref[0] = r0
            fref[1] = r1
            fref[2] = r2
            vv[0] = w0
            vv[1] = w1
            vv[2] = w2
            dxa[0] = d0
            dxa[1] = d1
            dxa[2] = d2
            fheld[0] = h0
            fheld[1] = h1
            fheld[2] = h2
        xp = x
        yp = y
        zp = z
        # 7. passivity controller
        if geo:
            if contact and not cart:
                # g = J⁻¹ f_wall (the wall's normal while it renders nothing), as run_python
                gz = fz if fz != 0.0 else 1.0
                pc_params[_P_PULL] = 1.0
                pc_params[_P_G] = a02 / b0 * gz
                pc_params[_P_G + 1] = a12 / b1 * gz
                pc_params[_P_G + 2] = a22 / b2 * gz
            else:
                pc_params[_P_PULL] = 0.0  # set_geometry(None): g = f_ref
        if _pc_step(pc_id, pc_params, pc_state, fref, vv, fmax, dxa, fheld, pc_out) != 0:
            diverged = 3
            break
        c0 = pc_out[0]
        c1 = pc_out[1]
        c2 = pc_out[2]
        dissipated += pc_out[4]
        # 8. torque
        if cart:
            k0 = (i00 * c0 + i10 * c1 + i20 * c2) * b0
            k1 = (i01 * c0 + i11 * c1 + i21 * c2) * b1
            k2 = (i02 * c0 + i12 * c1 + i22 * c2) * b2
        else:
            k0 = c0
            k1 = c1
            k2 = c2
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
            u0 = pend[pi_, 0]
            u1 = pend[pi_, 1]
            u2 = pend[pi_, 2]
            pend[pi_, 0] = h0
            pend[pi_, 1] = h1
            pend[pi_, 2] = h2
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
            n_inv += 1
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
                e_obs = pc_out[3]
                ds = pc_out[4]
                row = buf[tn]
                row[0] = tick * ts
                row[1] = t0
                row[2] = t1
                row[3] = t2
                row[4] = w0
                row[5] = w1
                row[6] = w2
                row[7] = x
                row[8] = y
                row[9] = z
                row[10] = xd
                row[11] = yd
                row[12] = zd
                row[13] = pen
                row[14] = 1.0 if contact else 0.0
                row[15] = 0.0
                row[16] = 0.0
                row[17] = fz
                row[18] = s
                row[19] = fref[0]
                row[20] = fref[1]
                row[21] = fref[2]
                row[22] = vv[0]
                row[23] = vv[1]
                row[24] = vv[2]
                row[25] = fmax[0]
                row[26] = fmax[1]
                row[27] = fmax[2]
                row[28] = c0
                row[29] = c1
                row[30] = c2
                row[31] = r0 if not cart else s * fz * j20
                row[32] = r1 if not cart else s * fz * j21
                row[33] = r2 if not cart else s * fz * j22
                row[34] = k0
                row[35] = k1
                row[36] = k2
                row[37] = h0
                row[38] = h1
                row[39] = h2
                row[40] = lim0
                row[41] = lim1
                row[42] = lim2
                row[43] = a00 * u0 + a10 * u1 + a20 * u2
                row[44] = a01 * u0 + a11 * u1 + a21 * u2
                row[45] = a02 * u0 + a12 * u1 + a22 * u2
                row[46] = a00 * v0 + a10 * v1 + a20 * v2
                row[47] = a01 * v0 + a11 * v1 + a21 * v2
                row[48] = a02 * v0 + a12 * v1 + a22 * v2
                row[49] = e_obs
                row[50] = e_obs + ds
                row[51] = ds
                row[52] = pc_out[5]
                row[53] = pc_out[6]
                row[54] = e_true
                row[55] = tx
                row[56] = ty
                row[57] = tz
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
        for _s in range(nsub):
            step(m_addr, d_addr)
        tick += 1.0
        done += 1
    if done and diverged == 0:
        iv = _inv3(a00, a01, a02, a10, a11, a12, a20, a21, a22)
        st[S_XDOT] = (iv[0] * b0) * w0 + (iv[1] * b1) * w1 + (iv[2] * b2) * w2
        st[S_XDOT + 1] = (iv[3] * b0) * w0 + (iv[4] * b1) * w1 + (iv[5] * b2) * w2
        st[S_XDOT + 2] = (iv[6] * b0) * w0 + (iv[7] * b1) * w1 + (iv[8] * b2) * w2
        u0 = h0 / b0
        u1 = h1 / b1
        u2 = h2 / b2
        st[S_F] = a00 * u0 + a10 * u1 + a20 * u2
        st[S_F + 1] = a01 * u0 + a11 * u1 + a21 * u2
        st[S_F + 2] = a02 * u0 + a12 * u1 + a22 * u2
    st[S_P] = p0
    st[S_P + 1] = p1
    st[S_P + 2] = p2
    st[S_O] = o0
    st[S_O + 1] = o1
    st[S_O + 2] = o2
    st[S_W] = w0
    st[S_W + 1] = w1
    st[S_W + 2] = w2
    st[S_H] = h0
    st[S_H + 1] = h1
    st[S_H + 2] = h2
    st[S_XP] = xp
    st[S_XP + 1] = yp
    st[S_XP + 2] = zp
    st[S_FH] = fh0
    st[S_FH + 1] = fh1
    st[S_FH + 2] = fh2
    st[S_ETRUE] = e_true
    st[S_TICK] = tick
    st[S_TGT] = tx
    st[S_TGT + 1] = ty
    st[S_TGT + 2] = tz
    st[S_Y] = y0
    st[S_Y + 1] = y1
    st[S_Y + 2] = y2
    st[S_HI] = hi
    st[S_PI] = pi_
    st[S_K] = k0
    st[S_K + 1] = k1
    st[S_K + 2] = k2
    st[S_PEN] = pen
    st[S_TN] = tn
    acc[A_DONE] = done
    acc[A_CONTACT] = n_contact
    acc[A_VIOL] = n_viol
    acc[A_INV] = n_inv
    acc[A_SCALED] = n_scaled
    acc[A_EXCESS] = excess * ts
    acc[A_DISS] = dissipated
    acc[A_MAXPEN] = max_pen
    acc[A_DIVERGED] = diverged
    acc[A_OVERFLOW] = 1.0 if overflow else 0.0


_inv3 = numba.njit(cache=True, inline="always")(_kin.inv3) if AVAILABLE else _kin.inv3
_run = _njit(_tick_loop)

#: The files whose code ``_run`` compiles in (the PC kernels, the kinematics) besides this one.
_DEPENDENCIES = (_pck.__file__, _kin.__file__)
#: Name of the stamp file, next to ``_run``'s numba cache, holding the dependencies' digest.
DEPENDENCY_STAMP = "haptic_gym_loop_kernel.deps"


def dependency_digest() -> str:
    """SHA-256 of the source files ``_run`` compiles in besides this one (hex)."""
    h = hashlib.sha256()
    for path in _DEPENDENCIES:
        h.update(Path(path).read_bytes())
    return h.hexdigest()


def refresh_stale_cache(dispatcher: Any = None) -> bool:
    """Drop ``_run``'s on-disk machine code when a file it compiles in has changed.

    numba keys a function's cache on its own file's time stamp and size only: a change in
    ``passivity/kernels.py`` or ``device/kinematics.py`` (a ``git pull``, an edit) would
    otherwise leave this file's cached tick running the old PC code. The digest of those files
    is kept in :data:`DEPENDENCY_STAMP` beside the cache; when it differs, the cache index is
    emptied (the next call compiles again, 10-20 s, and saves) and the stamp rewritten. A cache
    folder that cannot be written is left alone (numba then does not save there either).

    Args:
        dispatcher: The cached dispatcher (default ``_run``).

    Returns:
        True when a stale cache was dropped.
    """
    disp = _run if dispatcher is None else dispatcher
    cache = getattr(disp, "_cache", None)
    folder = getattr(cache, "cache_path", None)
    if not folder:
        return False
    stamp = Path(folder) / DEPENDENCY_STAMP
    digest = dependency_digest()
    try:
        if stamp.read_text() == digest:
            return False
    except OSError:
        pass  # no stamp yet: a cache from before the stamp, or none
    try:
        Path(folder).mkdir(parents=True, exist_ok=True)
        cache.flush()
        stamp.write_text(digest)
    except OSError:
        return False
    return True


if AVAILABLE:
    refresh_stale_cache()


class CompiledTick:
    """The compiled tick bound to one :class:`~haptic_gym.loop.core.HapticLoop`.

    Built by the loop on its first compiled :meth:`~haptic_gym.loop.core.HapticLoop.run`
    (again after :meth:`~haptic_gym.loop.core.HapticLoop.configure`). Each :meth:`run` packs
    the loop's carried state into the kernel's arrays, runs the ticks, and writes the state
    back into the loop and its PC (:func:`haptic_gym.passivity.kernels.write_back`), so the
    Python objects stay truthful and the two ticks can alternate.
    """

    def __init__(self, loop) -> None:
        from haptic_gym.loop.tick import (
            INERTIA_STEP,
            damper_scale,
            lsq_coefficients,
            sensing_constants,
        )
        from haptic_gym.loop.trace import EXCESS_TOL, PULL_TOL

        self.loop = loop
        dev = loop.device
        o = loop.options
        cfg = np.zeros(CFG_SIZE)
        cfg[C_KIN : C_KIN + 9] = dev.kin.consts
        w = loop.wall
        cfg[C_ZW], cfg[C_KW], cfg[C_BW] = w.height, w.stiffness, w.signed_damping
        cfg[C_UNI] = 1.0 if w.unilateral else 0.0
        lims = loop.actuators.limits
        for j in range(3):
            cfg[C_LIM + j] = lims[j]
            cfg[C_LT + j] = lims[j] * (1.0 + EXCESS_TOL)
            cfg[C_IL + j] = 1.0 / lims[j]
        cfg[C_PULL] = -PULL_TOL
        cfg[C_CART] = 1.0 if loop.port == "cartesian" else 0.0
        cfg[C_RES] = o.quantum or 0.0
        ts = loop.ts
        cfg[C_FILT] = 1.0 if o.velocity == "lowpass" else 0.0
        cfg[C_LSQ] = 1.0 if o.velocity == "lsq" else 0.0
        cfg[C_AMP] = 1.0 if o.amplifier_bandwidth is not None else 0.0
        cfg[C_LP], cfg[C_AMP_A], cfg[C_AMP_G] = sensing_constants(o, ts)
        cfg[C_TS], cfg[C_INV_TS], cfg[C_NSUB] = ts, 1.0 / ts, loop.substeps
        cfg[C_HOME : C_HOME + 3] = dev.home
        cfg[C_IC : C_IC + 7] = dev.cached_inertia_consts()
        cfg[C_ISCALE] = damper_scale(loop)
        cfg[C_ISTEP] = INERTIA_STEP
        self.cfg = cfg
        self._inertia_sync: object = None  # the loop._damper_inertia that st holds
        #: True while st holds carried state newer than the loop's internal attributes
        #: (``_q_true``, ``_vel``, ...): the loop's ``_q_true`` object at that time is the token
        #: that nothing (a reset) has written them since; :meth:`materialize` writes them.
        self.fresh = False
        self._token: object = None
        self._target: object = None
        self.idx = np.array([*dev.qadr_base, *dev.qadr_slide], dtype=np.int64)
        nw = o.velocity_window if o.velocity == "lsq" else 0
        self.lsq_c = np.array(lsq_coefficients(nw, ts) if nw else [], dtype=np.float64)
        self.st = np.zeros(ST_SIZE)
        self.acc = np.zeros(ACC_SIZE)
        self.hist = np.zeros((nw, 3))
        self.pend = np.zeros((o.delay_ticks, 3))
        self.io = np.zeros((5, 3))
        self.pc_out = np.zeros(_pck.OUT_SIZE)
        self.no_trace = np.zeros((0, 58))
        self.m_addr = dev.model._address
        self.d_addr = dev.data._address

    def _pack(self) -> None:
        """Copy the loop's carried state into ``st`` (and the rings)."""
        loop = self.loop
        # one assignment for the carried state (S_P .. S_PEN are consecutive)
        self.st[S_P : S_PEN + 1] = (
            *loop._q_true,
            *loop._q_enc,
            *loop._vel,
            *loop._tau_held,
            *loop._x_prev,
            *loop._f_held_cart,
            loop.energy_true,
            loop.tick,
            *loop.target,
            *loop._tau_amp,
            loop._hist_i,
            loop._pending_i,
            *loop.last_tau_cmd,
            loop.last_penetration,
        )
        if len(loop._hist):
            self.hist[:] = loop._hist
        if len(loop._pending):
            self.pend[:] = loop._pending

    def materialize(self) -> None:
        """Write the internal state the last run left in ``st`` back into the loop's attributes
        (the Python tick, pickling and :meth:`HapticLoop.configure` read them); a no-op when
        the loop has been written since (a reset) or nothing is pending."""
        loop = self.loop
        if not self.fresh:
            return
        self.fresh = False
        if loop._q_true is not self._token:
            return
        v = self.st.tolist()
        loop._q_true = tuple(v[S_P : S_P + 3])
        loop._vel = tuple(v[S_W : S_W + 3])
        loop._tau_held = tuple(v[S_H : S_H + 3])
        loop._x_prev = tuple(v[S_XP : S_XP + 3])
        loop._f_held_cart = tuple(v[S_FH : S_FH + 3])
        loop._tau_amp = tuple(v[S_Y : S_Y + 3])
        loop._hist_i = int(v[S_HI])
        loop._pending_i = int(v[S_PI])
        for i in range(len(loop._hist)):
            loop._hist[i] = self.hist[i].tolist()
        for i in range(len(loop._pending)):
            loop._pending[i] = self.pend[i].tolist()

    def run(self, n: int, spec: tuple[int, np.ndarray, np.ndarray]):
        """Run ``n`` ticks with the PC's kernel ``spec`` (:func:`kernel_spec` of the loop's PC).

        Returns:
            ``(RunStats, divergence reason or "")``.
        """
        loop = self.loop
        pc_id, pc_params, pc_state = spec
        st, dev = self.st, loop.device
        pc = loop.pc
        geo = pc.uses_geometry
        if geo:  # the damper inertia the loop holds (either tick may have computed it)
            cache = loop._damper_inertia
            if cache is None:
                st[S_IV] = 0.0  # the kernel computes it
            elif cache is not self._inertia_sync:
                mm = cache[1]
                st[S_IV] = 1.0
                st[S_IQ : S_IM + 6] = (
                    *cache[0],
                    mm[0, 0],
                    mm[0, 1],
                    mm[0, 2],
                    mm[1, 1],
                    mm[1, 2],
                    mm[2, 2],
                )
            self._inertia_sync = cache
        if self.fresh and loop._q_true is self._token:
            # st holds the carried state as the last run left it (see materialize); only the
            # target can have been set since (HapticLoop.set_target)
            if loop.target is not self._target:
                st[S_TGT : S_TGT + 3] = loop.target
        else:  # the loop's attributes are the state (a reset, the Python tick, a new loop)
            self._pack()
        tb = loop.trace_buffer
        st[S_TN] = tb.n
        cfg = self.cfg
        tv = loop.target_velocity
        cfg[C_TV : C_TV + 3] = tv
        cfg[C_MOVING] = 1.0 if (tv[0] != 0.0 or tv[1] != 0.0 or tv[2] != 0.0) else 0.0
        cfg[C_GEO] = 1.0 if geo else 0.0
        acc = self.acc
        acc[:] = 0.0
        acc[A_OVERFLOW] = 1.0 if tb.overflow else 0.0
        io = self.io
        _run(
            n,
            MJ_STEP,
            self.m_addr,
            self.d_addr,
            dev.data.qpos,
            dev.data.ctrl,
            dev.model.qpos_spring,
            self.idx,
            cfg,
            self.lsq_c,
            st,
            self.hist,
            self.pend,
            pc_id,
            pc_params,
            pc_state,
            tb.buf if tb.buf is not None else self.no_trace,
            acc,
            io[0],
            io[1],
            io[2],
            io[3],
            io[4],
            self.pc_out,
        )
        done = int(acc[A_DONE])
        v = st.tolist()
        # what the loop publishes; the internals stay in st until something needs them
        loop._q_enc = tuple(v[S_O : S_O + 3])
        loop.energy_true = v[S_ETRUE]
        loop.tick = int(v[S_TICK])
        loop.target = self._target = tuple(v[S_TGT : S_TGT + 3])
        loop.last_tau_cmd = tuple(v[S_K : S_K + 3])
        loop.last_penetration = v[S_PEN]
        self.fresh = True
        self._token = loop._q_true
        tb.n = int(v[S_TN])
        tb.overflow = bool(acc[A_OVERFLOW])
        if acc[A_INERTIA]:  # a new damper inertia: the loop keeps it, the Python PC holds it
            m = _kin.sym3(v[S_IM : S_IM + 6])
            loop._damper_inertia = self._inertia_sync = (tuple(v[S_IQ : S_IQ + 3]), m)
            pc.set_geometry(None, m)  # (the pull direction is set by write_back below)
            loop._geo_for = m
        out = self.pc_out
        if done:
            loop.last_x = tuple(v[S_XP : S_XP + 3])
            if not acc[A_DIVERGED]:
                loop.last_xdot = tuple(v[S_XDOT : S_XDOT + 3])
                loop.last_force = tuple(v[S_F : S_F + 3])
            o = out.tolist()
            loop.last_alpha = o[5]
            loop.last_alpha_o = o[6]
            loop.last_energy_after = o[3] + o[4]
            _pck.write_back(pc, pc_state, out, pc_params if geo else None)
        else:
            _pck.write_back(pc, pc_state)
        code = int(acc[A_DIVERGED])
        reason = DIVERGED_REASONS.get(code, "")
        if code == 3:  # let the Python PC name the bad value
            io = self.io
            try:
                loop.pc.step(io[0], io[1], io[2], io[3], io[4])  # (its geometry is the last tick's)
            except ValueError as exc:
                raise ValueError(str(exc)) from None
        stats = RunStats(
            done,
            int(acc[A_CONTACT]),
            int(acc[A_VIOL]),
            float(acc[A_EXCESS]),
            int(acc[A_INV]),
            float(acc[A_DISS]),
            int(acc[A_SCALED]),
            float(acc[A_MAXPEN]),
        )
        return stats, reason
