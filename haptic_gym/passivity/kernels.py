"""Compiled forms of the built-in passivity controllers and the observer, for a 3-DoF tick.

A compiled 5 kHz tick cannot call back into Python for its PC, so every built-in PC has a
kernel here that computes exactly what its Python ``dissipate`` computes (the tests hold them
to 1e-12 relative on random and edge-case ticks), plus the observer in both forms and the
``step`` composition (observe, then dissipate) with the controller's state in a small array.

The entry a compiled tick calls is :func:`pc_step`; :func:`kernel_spec` maps a Python PC to the
integer id and arrays it takes, or to ``None`` for a PC that has no kernel (a plug-in, a
subclass), which then runs through the Python tick; :func:`write_back` copies the state back
into the Python PC after a compiled run so that the object stays truthful.

Layouts (all float64, C-contiguous):

* ``params`` (length :data:`PARAMS_SIZE`): ``[ts (s), power (1.0: power observer, 0.0:
  displacement), alpha_cap (damping cap, port units; inf when none), dx_from_v (1.0: the
  displacement observer charges ``Ts·f_held·v`` as Python's ``step`` does with ``dx=None``;
  0.0: ``f_held·dx`` with the measured ``dx``)]``. ``alpha_cap`` is ``2·mass/ts`` for
  ``tdpa-sample-time`` and ``prioritized-box-sampled``, the instance's ``alpha_cap`` for
  ``prioritized-box`` (inf), and unused (inf) by the others.
* ``state`` (length :data:`STATE_SIZE`): ``[energy (J), f_cmd_0, f_cmd_1, f_cmd_2]``: the
  observer's energy and the last tick's command (N or N·m); pass ``state[1:4]`` as ``f_held``
  for Python's ``f_held=None``.
* ``out`` (length :data:`OUT_SIZE`): ``[f_cmd_0, f_cmd_1, f_cmd_2, energy, dissipated, alpha,
  alpha_o]``, the fields of :class:`~haptic_gym.passivity.Dissipation`.

numba is optional (``pip install haptic-gym[fast]``). Without it this module still imports and
:func:`kernel_spec`/:func:`write_back` work, the kernels run as plain (slow) Python, and
:data:`AVAILABLE` is ``False``: a loop should then run its Python tick.

Compilation (about 10 s for every kernel, on first call) is cached on disk (``cache=True``):
numba writes ``*.nbi``/``*.nbc`` files to the ``__pycache__`` folder next to this file when
that folder is writable (a source checkout, an editable or a user install), otherwise to the
user's cache folder (``~/.cache/numba/...`` on Linux); ``NUMBA_CACHE_DIR`` overrides both.
Later processes load from it in well under a second. The cache is keyed on this file's
contents only (and the CPU): changes in other files are not seen, which is why the thresholds
shared with ``base.py`` are copied here and checked at import rather than read from there.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from haptic_gym.passivity import base as _base
from haptic_gym.passivity.base import PassivityController
from haptic_gym.passivity.controllers import (
    TDPA,
    NoController,
    NormLimitedTDPA,
    Prioritized,
    PrioritizedBox,
    PrioritizedBoxSampled,
    ReferenceDirection,
    SampleTimeTDPA,
)
from haptic_gym.passivity.observer import EnergyObserver
from haptic_gym.passivity.qp import QPController
from haptic_gym.passivity.result import Dissipation

try:
    import numba
except ImportError:  # optional dependency: the kernels run as plain Python
    numba = None

#: True when numba is installed and the kernels are compiled.
AVAILABLE: bool = numba is not None


def _njit(fn: Callable[..., Any]) -> Callable[..., Any]:
    return numba.njit(cache=True)(fn) if numba is not None else fn


# Copies of base.py's thresholds: numba freezes globals into the on-disk cache, which is only
# invalidated when this file changes, so a change in base.py must show up here as an error.
_VV_REST = 1e-30
_DIRECTION_EPS = 1e-12
if _VV_REST != _base.VV_REST or _DIRECTION_EPS != _base.DIRECTION_EPS:
    raise RuntimeError(
        "haptic_gym.passivity.kernels: its copies of VV_REST/DIRECTION_EPS "
        f"({_VV_REST}, {_DIRECTION_EPS}) differ from base.py's "
        f"({_base.VV_REST}, {_base.DIRECTION_EPS}); update kernels.py"
    )
_INF = math.inf

#: Kernel id of each built-in PC (append only: ids are frozen into compiled callers).
PC_IDS: dict[str, int] = {
    "none": 0,
    "tdpa": 1,
    "tdpa-sample-time": 2,
    "norm-limited": 3,
    "reference-direction": 4,
    "prioritized": 5,
    "prioritized-box": 6,
    "prioritized-box-sampled": 7,
    "qp": 8,
}
_CLASSES: dict[type, int] = {
    NoController: 0,
    TDPA: 1,
    SampleTimeTDPA: 2,
    NormLimitedTDPA: 3,
    ReferenceDirection: 4,
    Prioritized: 5,
    PrioritizedBox: 6,
    PrioritizedBoxSampled: 7,
    QPController: 8,
}

PARAMS_SIZE = 4
STATE_SIZE = 4
OUT_SIZE = 7
#: Status codes of :func:`pc_step` and :func:`pc_dissipate`.
OK = 0
BAD_INPUT = 1

# ====================================================================== closed forms
# Each mirrors the ``_k3`` of its Python class line for line (same operations, same order), so
# the two agree to the last bit or two; only ``qp`` replaces numpy dot products by sums.


@_njit
def _none(f0, f1, f2, v0, v1, v2, e, m0, m1, m2):
    return f0, f1, f2, 0.0, 0.0, 0.0


@_njit
def _tdpa(ts, cap, norm_cap, f0, f1, f2, v0, v1, v2, e, m0, m1, m2):
    vv = v0 * v0 + v1 * v1 + v2 * v2
    if vv <= _VV_REST:
        return f0, f1, f2, 0.0, 0.0, 0.0
    a = -e / (ts * vv)
    if norm_cap:
        cap = math.sqrt((m0 * m0 + m1 * m1 + m2 * m2) / vv)
    if a > cap:
        a = cap
    return f0 - a * v0, f1 - a * v1, f2 - a * v2, ts * a * vv, a, 0.0


@_njit
def _reference_direction(ts, f0, f1, f2, v0, v1, v2, e, m0, m1, m2):
    ff = f0 * f0 + f1 * f1 + f2 * f2
    fv = f0 * v0 + f1 * v1 + f2 * v2
    vv = v0 * v0 + v1 * v1 + v2 * v2
    if ff <= _VV_REST:
        return f0, f1, f2, 0.0, 0.0, 0.0
    p = fv / ff
    vfv = fv * p
    if vfv <= _DIRECTION_EPS * vv or vfv <= _VV_REST:
        return f0, f1, f2, 0.0, 0.0, 0.0
    a = -e / (ts * vfv)
    s = 1.0 - a * p
    return s * f0, s * f1, s * f2, ts * a * vfv, a, 0.0


@_njit
def _prioritized(ts, f0, f1, f2, v0, v1, v2, e, m0, m1, m2):
    ff = f0 * f0 + f1 * f1 + f2 * f2
    vv = v0 * v0 + v1 * v1 + v2 * v2
    a = 0.0
    diss = 0.0
    c0, c1, c2 = f0, f1, f2
    o0, o1, o2 = v0, v1, v2
    if ff > _VV_REST:
        fv = f0 * v0 + f1 * v1 + f2 * v2
        p = fv / ff
        vfv = fv * p
        if vfv > _VV_REST:
            a = -e / (ts * vfv)
            amax = ff / abs(fv)
            if a > amax:
                a = amax
            s = 1.0 - a * p
            if s < 0.0:
                s = 0.0
            c0, c1, c2 = s * f0, s * f1, s * f2
            diss = ts * a * vfv
            e += diss
        o0, o1, o2 = v0 - p * f0, v1 - p * f1, v2 - p * f2
    if e >= 0.0:
        return c0, c1, c2, diss, a, 0.0
    oo = o0 * o0 + o1 * o1 + o2 * o2
    if oo <= _DIRECTION_EPS * vv or oo <= _VV_REST:
        return c0, c1, c2, diss, a, 0.0
    ao = -e / (ts * oo)
    if o0 != 0.0 and ao * abs(o0) > m0:
        ao = m0 / abs(o0)
    if o1 != 0.0 and ao * abs(o1) > m1:
        ao = m1 / abs(o1)
    if o2 != 0.0 and ao * abs(o2) > m2:
        ao = m2 / abs(o2)
    return c0 - ao * o0, c1 - ao * o1, c2 - ao * o2, diss + ts * ao * oo, a, ao


@_njit
def _prioritized_box(ts, cap, f0, f1, f2, v0, v1, v2, e, m0, m1, m2):
    ff = f0 * f0 + f1 * f1 + f2 * f2
    vv = v0 * v0 + v1 * v1 + v2 * v2
    a = 0.0
    diss = 0.0
    c0, c1, c2 = f0, f1, f2
    o0, o1, o2 = v0, v1, v2
    if ff > _VV_REST:
        fv = f0 * v0 + f1 * v1 + f2 * v2
        p = fv / ff
        vfv = fv * p
        if vfv > _VV_REST:
            a = -e / (ts * vfv)
            if a > cap:
                a = cap
            if p > 0.0:
                if a * p > 1.0:
                    a = 1.0 / p
            else:
                q = -p
                if f0 != 0.0 and (1.0 + a * q) * abs(f0) > m0:
                    a = (m0 / abs(f0) - 1.0) / q
                if f1 != 0.0 and (1.0 + a * q) * abs(f1) > m1:
                    a = (m1 / abs(f1) - 1.0) / q
                if f2 != 0.0 and (1.0 + a * q) * abs(f2) > m2:
                    a = (m2 / abs(f2) - 1.0) / q
                if a < 0.0:
                    a = 0.0
            s = 1.0 - a * p
            if s < 0.0:
                s = 0.0
            c0, c1, c2 = s * f0, s * f1, s * f2
            diss = ts * a * vfv
            e += diss
        o0, o1, o2 = v0 - p * f0, v1 - p * f1, v2 - p * f2
    ao = 0.0
    if e < 0.0:
        oo = o0 * o0 + o1 * o1 + o2 * o2
        if oo > _DIRECTION_EPS * vv and oo > _VV_REST:
            ao = -e / (ts * oo)
            if ao > cap:
                ao = cap
            if o0 > 0.0:
                if ao * o0 > m0 + c0:
                    ao = (m0 + c0) / o0
            elif o0 < 0.0 and -ao * o0 > m0 - c0:
                ao = (m0 - c0) / -o0
            if o1 > 0.0:
                if ao * o1 > m1 + c1:
                    ao = (m1 + c1) / o1
            elif o1 < 0.0 and -ao * o1 > m1 - c1:
                ao = (m1 - c1) / -o1
            if o2 > 0.0:
                if ao * o2 > m2 + c2:
                    ao = (m2 + c2) / o2
            elif o2 < 0.0 and -ao * o2 > m2 - c2:
                ao = (m2 - c2) / -o2
            if ao < 0.0:
                ao = 0.0
            c0 -= ao * o0
            c1 -= ao * o1
            c2 -= ao * o2
            diss += ts * ao * oo
    c0 = m0 if c0 > m0 else (-m0 if c0 < -m0 else c0)
    c1 = m1 if c1 > m1 else (-m1 if c1 < -m1 else c1)
    c2 = m2 if c2 > m2 else (-m2 if c2 < -m2 else c2)
    return c0, c1, c2, diss, a, ao


# ====================================================================== qp
# qp.py's exact KKT solve on three axes: the no-pull LP (fractional knapsack), the exact
# projection onto {box, a·c <= beta} by breakpoint search, and the root in μ of the pull by
# the same Brent iteration as scipy's brentq (so that both take the same steps).


@_njit
def _sign(x):
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@_njit
def _dot3(x, y):
    return x[0] * y[0] + x[1] * y[1] + x[2] * y[2]


@_njit
def _max_dissipation_no_pull(f, v, m, ts, c):
    """Three-axis ``max_dissipation_no_pull``: writes the maximizer into ``c``, returns J."""
    for i in range(3):
        sv = _sign(v[i])
        c[i] = -m[i] * sv if sv != 0.0 else m[i] * _sign(f[i])
    deficit = -_dot3(f, c) if _dot3(f, f) > _VV_REST else 0.0
    if deficit > 0.0:
        order = np.empty(3, dtype=np.int64)
        ratio = np.empty(3)
        k = 0
        for i in range(3):
            if c[i] * f[i] < 0.0:
                r = abs(v[i]) / abs(f[i])
                j = k  # insertion sort, stable: equal ratios keep index order
                while j > 0 and ratio[j - 1] > r:
                    ratio[j] = ratio[j - 1]
                    order[j] = order[j - 1]
                    j -= 1
                ratio[j] = r
                order[j] = i
                k += 1
        for j in range(k):
            i = order[j]
            gain_per_unit = abs(f[i])
            need = deficit / gain_per_unit
            if need <= 2.0 * m[i]:
                c[i] += need * _sign(f[i])
                break
            c[i] += 2.0 * m[i] * _sign(f[i])
            deficit -= 2.0 * m[i] * gain_per_unit
    return ts * (_dot3(f, v) - _dot3(v, c))


@_njit
def _clip_at(r, a, m, lam, c):
    for i in range(3):
        x = r[i] - lam * a[i]
        if -m[i] > x:
            x = -m[i]
        if m[i] < x:
            x = m[i]
        c[i] = x


@_njit
def _project_knapsack(r, a, beta, m, c, bps):
    """Three-axis ``qp._project_knapsack``: writes ``c``, returns ``λ`` (inf: infeasible).

    ``bps`` is scratch for the (up to 6) breakpoints, kept sorted by insertion; a repeated
    breakpoint changes nothing in the walk.
    """
    _clip_at(r, a, m, 0.0, c)
    p0 = _dot3(a, c)
    if p0 <= beta:
        return 0.0
    n = 0
    for i in range(3):
        if a[i] != 0.0:
            for bound in (m[i], -m[i]):
                lam = (r[i] - bound) / a[i]
                if lam > 0.0 and lam != _INF:
                    j = n
                    while j > 0 and bps[j - 1] > lam:
                        bps[j] = bps[j - 1]
                        j -= 1
                    bps[j] = lam
                    n += 1
    lam0 = 0.0
    for j in range(n):
        lam1 = bps[j]
        _clip_at(r, a, m, lam1, c)
        p1 = _dot3(a, c)
        if p1 <= beta:
            lam = lam1 if p0 == p1 else lam0 + (p0 - beta) / (p0 - p1) * (lam1 - lam0)
            _clip_at(r, a, m, lam, c)
            return lam
        lam0 = lam1
        p0 = p1
    _clip_at(r, a, m, lam0, c)
    return _INF


@_njit
def _pull(mu, f, g, a, beta, m, r, c, bps):
    for i in range(3):
        r[i] = f[i] + mu * g[i]
    _project_knapsack(r, a, beta, m, c, bps)
    return _dot3(g, c)


@_njit
def _brent_pull(hi, f, g, a, beta, m, r, c, bps):
    """Root in ``μ ∈ [0, hi]`` of the pull, by scipy's brentq iteration (xtol 1e-14, rtol 1e-13)."""
    xtol = 1e-14
    rtol = 1e-13
    xpre = 0.0
    xcur = hi
    xblk = 0.0
    fblk = 0.0
    spre = 0.0
    scur = 0.0
    fpre = _pull(xpre, f, g, a, beta, m, r, c, bps)
    fcur = _pull(xcur, f, g, a, beta, m, r, c, bps)
    if fpre == 0.0:
        return xpre
    if fcur == 0.0:
        return xcur
    for _ in range(100):
        if fpre != 0.0 and fcur != 0.0 and (math.copysign(1.0, fpre) != math.copysign(1.0, fcur)):
            xblk = xpre
            fblk = fpre
            spre = scur = xcur - xpre
        if abs(fblk) < abs(fcur):
            xpre = xcur
            xcur = xblk
            xblk = xpre
            fpre = fcur
            fcur = fblk
            fblk = fpre
        delta = (xtol + rtol * abs(xcur)) / 2.0
        sbis = (xblk - xcur) / 2.0
        if fcur == 0.0 or abs(sbis) < delta:
            return xcur
        if abs(spre) > delta and abs(fcur) < abs(fpre):
            if xpre == xblk:  # secant
                stry = -fcur * (xcur - xpre) / (fcur - fpre)
            else:  # inverse quadratic
                dpre = (fpre - fcur) / (xpre - xcur)
                dblk = (fblk - fcur) / (xblk - xcur)
                stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
            if 2.0 * abs(stry) < min(abs(spre), 3.0 * abs(sbis) - delta):
                spre = scur
                scur = stry
            else:
                spre = sbis
                scur = sbis
        else:
            spre = sbis
            scur = sbis
        xpre = xcur
        fpre = fcur
        if abs(scur) > delta:
            xcur += scur
        else:
            xcur += delta if sbis > 0.0 else -delta
        fcur = _pull(xcur, f, g, a, beta, m, r, c, bps)
    raise RuntimeError("qp kernel: the pull's root did not converge in 100 Brent iterations")


@_njit
def _qp(ts, f0, f1, f2, v0, v1, v2, e, m0, m1, m2):
    f = np.array([f0, f1, f2])
    v = np.array([v0, v1, v2])
    m = np.array([m0, m1, m2])
    demand = -e
    c_lp = np.empty(3)
    d_max = _max_dissipation_no_pull(f, v, m, ts, c_lp)
    target = d_max if d_max < demand else demand
    f_in = np.empty(3)
    for i in range(3):
        f_in[i] = min(max(f[i], -m[i]), m[i])
    fv = _dot3(f, v)
    d_in = ts * (fv - _dot3(v, f_in))
    if target <= 0.0 or d_in >= target or _dot3(v, v) <= _VV_REST:
        return f_in[0], f_in[1], f_in[2], d_in, 0.0, 0.0
    ff = _dot3(f, f)
    g = f.copy() if ff > _VV_REST else np.zeros(3)  # f_pull: no direction, nothing to pull
    a = np.empty(3)
    for i in range(3):
        a[i] = ts * v[i]
    beta = ts * fv - target * (1.0 - 1e-12)
    c = np.empty(3)
    r = np.empty(3)
    bps = np.empty(6)
    lam = _project_knapsack(f, a, beta, m, c, bps)
    if lam != _INF and _dot3(g, c) < 0.0:
        hi_mu = 1.0
        while _pull(hi_mu, f, g, a, beta, m, r, c, bps) < 0.0 and hi_mu < 1e30:
            hi_mu *= 8.0
        if _pull(hi_mu, f, g, a, beta, m, r, c, bps) >= 0.0:
            mu = _brent_pull(hi_mu, f, g, a, beta, m, r, c, bps)
            for i in range(3):
                r[i] = f[i] + mu * g[i]
            lam = _project_knapsack(r, a, beta, m, c, bps)
        else:
            lam = _INF
    if lam == _INF:
        c[:] = c_lp
    pull_now = _dot3(g, c)
    if pull_now < 0.0:
        k = pull_now / ff
        for i in range(3):
            x = c[i] - k * f[i]
            c[i] = min(max(x, -m[i]), m[i])
    pull_tol = -1e-12 * math.sqrt(_dot3(g, g)) * (math.sqrt(_dot3(m, m)) + 1.0)
    if ts * (fv - _dot3(v, c)) < target * (1.0 - 1e-9) or _dot3(g, c) < pull_tol:
        lo = 0.0
        hi = 1.0
        cm = np.empty(3)
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            for i in range(3):
                cm[i] = c[i] + mid * (c_lp[i] - c[i])
            if ts * (fv - _dot3(v, cm)) >= target * (1.0 - 1e-9) and _dot3(g, cm) >= pull_tol:
                hi = mid
            else:
                lo = mid
        for i in range(3):
            c[i] = c[i] + hi * (c_lp[i] - c[i])
    diss = ts * (fv - _dot3(v, c))
    if diss > demand:
        k = (demand - d_in) / (diss - d_in)
        for i in range(3):
            c[i] = f_in[i] + k * (c[i] - f_in[i])
        diss = ts * (fv - _dot3(v, c))
        if demand < diss:
            diss = demand
    return c[0], c[1], c[2], diss, 0.0, 0.0


# ====================================================================== dispatch


@_njit
def _k3(pc_id, ts, cap, f0, f1, f2, v0, v1, v2, e, m0, m1, m2):
    if pc_id == 0:
        return _none(f0, f1, f2, v0, v1, v2, e, m0, m1, m2)
    if pc_id == 1:
        return _tdpa(ts, _INF, False, f0, f1, f2, v0, v1, v2, e, m0, m1, m2)
    if pc_id == 2:
        return _tdpa(ts, cap, False, f0, f1, f2, v0, v1, v2, e, m0, m1, m2)
    if pc_id == 3:
        return _tdpa(ts, _INF, True, f0, f1, f2, v0, v1, v2, e, m0, m1, m2)
    if pc_id == 4:
        return _reference_direction(ts, f0, f1, f2, v0, v1, v2, e, m0, m1, m2)
    if pc_id == 5:
        return _prioritized(ts, f0, f1, f2, v0, v1, v2, e, m0, m1, m2)
    if pc_id == 6 or pc_id == 7:
        return _prioritized_box(ts, cap, f0, f1, f2, v0, v1, v2, e, m0, m1, m2)
    if pc_id == 8:
        return _qp(ts, f0, f1, f2, v0, v1, v2, e, m0, m1, m2)
    raise ValueError("pc kernel: unknown pc_id (expected 0..8, see PC_IDS)")


# The array-facing entries below are straight-line code: numba's reference-count pruning only
# removes the incref/decref of array arguments in functions without branches, and each kept
# pair cost ~10-20 ns here (a 3-DoF call went from ~170 ns to ~20). All the branching is
# in scalar functions.


@_njit
def _observe(power, dx_from_v, ts, f0, f1, f2, v0, v1, v2, d0, d1, d2, h0, h1, h2):
    if power:
        return ts * (f0 * v0 + f1 * v1 + f2 * v2)
    if dx_from_v:
        return ts * (h0 * v0 + h1 * v1 + h2 * v2)
    return h0 * d0 + h1 * d1 + h2 * d2


@_njit
def _finite_inputs(x, m0, m1, m2):
    """``x`` (a sum of every input) is finite and the limits are finite and > 0."""
    return not (x - x != 0.0 or not (m0 > 0.0 and m1 > 0.0 and m2 > 0.0) or m0 + m1 + m2 == _INF)


@_njit
def _dissipate_core(pc_id, ts, cap, f0, f1, f2, v0, v1, v2, e, m0, m1, m2):
    if not _finite_inputs(f0 + f1 + f2 + v0 + v1 + v2 + e, m0, m1, m2):
        return BAD_INPUT, f0, f1, f2, e, 0.0, 0.0, 0.0
    if e >= 0.0:
        return OK, f0, f1, f2, e, 0.0, 0.0, 0.0
    c0, c1, c2, diss, a, ao = _k3(pc_id, ts, cap, f0, f1, f2, v0, v1, v2, e, m0, m1, m2)
    return OK, c0, c1, c2, e, diss, a, ao


@_njit
def _step_core(
    pc_id, ts, power, dx_from_v, cap, state, f0, f1, f2, v0, v1, v2, m0, m1, m2, dx, held, old
):
    """One tick on scalars; returns ``(status, new state (4), new out (7))``."""
    s0 = state[0]
    d0, d1, d2 = dx
    h0, h1, h2 = held
    w = _observe(power, dx_from_v, ts, f0, f1, f2, v0, v1, v2, d0, d1, d2, h0, h1, h2)
    if not _finite_inputs(f0 + f1 + f2 + v0 + v1 + v2 + w, m0, m1, m2):
        return BAD_INPUT, state, old
    e = s0 - w
    if e < 0.0:
        c0, c1, c2, diss, a, ao = _k3(pc_id, ts, cap, f0, f1, f2, v0, v1, v2, e, m0, m1, m2)
        e_after = e + diss if power else e
    else:
        c0, c1, c2, diss, a, ao = f0, f1, f2, 0.0, 0.0, 0.0
        e_after = e
    return OK, (e_after, c0, c1, c2), (c0, c1, c2, e, diss, a, ao)


@_njit
def pc_dissipate(pc_id, params, f_ref, v, energy, f_max, out):
    """One tick's decision without state, as ``PassivityController.dissipate``.

    Args:
        pc_id: Kernel id (:data:`PC_IDS`).
        params: float64 ``[ts, power, alpha_cap, dx_from_v]`` (see the module docstring).
        f_ref: float64[3], reference force (N or N·m).
        v: float64[3], velocity (m/s or rad/s).
        energy: Observer energy (J); the PC acts only when it is negative.
        f_max: float64[3], per-axis limit (N or N·m), entries > 0.
        out: float64[7], receives ``[f_cmd (3), energy, dissipated, alpha, alpha_o]``.

    Returns:
        :data:`OK`, or :data:`BAD_INPUT` (a non-finite value or a limit <= 0; ``out`` then
        holds ``f_ref`` and nothing dissipated); the Python ``dissipate`` names the bad value.
        Lengths are not checked (compiled callers allocate them): pass exactly these.
    """
    status, c0, c1, c2, e, diss, a, ao = _dissipate_core(
        pc_id,
        params[0],
        params[2],
        f_ref[0],
        f_ref[1],
        f_ref[2],
        v[0],
        v[1],
        v[2],
        energy,
        f_max[0],
        f_max[1],
        f_max[2],
    )
    out[0] = c0
    out[1] = c1
    out[2] = c2
    out[3] = e
    out[4] = diss
    out[5] = a
    out[6] = ao
    return status


@_njit
def observer_work(params, f_ref, v, dx, f_held):
    """The work ``EnergyObserver.work`` charges for one tick (J), in the form ``params`` names.

    Power form: ``Ts·f_ref·v``. Displacement form: ``f_held·dx``, or ``Ts·f_held·v`` when
    ``params[3]`` (dx_from_v) is 1. All vectors float64[3].
    """
    return _observe(
        params[1] != 0.0,
        params[3] != 0.0,
        params[0],
        f_ref[0],
        f_ref[1],
        f_ref[2],
        v[0],
        v[1],
        v[2],
        dx[0],
        dx[1],
        dx[2],
        f_held[0],
        f_held[1],
        f_held[2],
    )


@_njit
def pc_step(pc_id, params, state, f_ref, v, f_max, dx, f_held, out):
    """One tick of observer then PC, as ``PassivityController.step``.

    Args:
        pc_id: Kernel id (:data:`PC_IDS`).
        params: float64 ``[ts, power, alpha_cap, dx_from_v]``.
        state: float64 ``[energy, last f_cmd (3)]``, updated in place.
        f_ref: float64[3], reference force of this tick (N or N·m).
        v: float64[3], velocity of this tick (m/s or rad/s).
        f_max: float64[3], per-axis limit (N or N·m), entries > 0.
        dx: float64[3], displacement since the last tick (m or rad), displacement form;
            ignored when ``params[3]`` (dx_from_v) is 1 (Python's ``dx=None``: ``Ts·v``).
        f_held: float64[3], force held over the last tick (N or N·m), displacement form;
            pass ``state[1:4]`` for Python's ``f_held=None`` (the last command).
        out: float64[7], receives ``[f_cmd (3), energy, dissipated, alpha, alpha_o]``.

    Returns:
        :data:`OK`, or :data:`BAD_INPUT` (a non-finite value or a limit <= 0) with ``state``
        and ``out`` unchanged; the Python ``step`` then names the bad value. Lengths are not
        checked (compiled callers allocate them): pass exactly these.
    """
    status, st, o = _step_core(
        pc_id,
        params[0],
        params[1] != 0.0,
        params[3] != 0.0,
        params[2],
        (state[0], state[1], state[2], state[3]),
        f_ref[0],
        f_ref[1],
        f_ref[2],
        v[0],
        v[1],
        v[2],
        f_max[0],
        f_max[1],
        f_max[2],
        (dx[0], dx[1], dx[2]),
        (f_held[0], f_held[1], f_held[2]),
        (out[0], out[1], out[2], out[3], out[4], out[5], out[6]),
    )
    state[0] = st[0]
    state[1] = st[1]
    state[2] = st[2]
    state[3] = st[3]
    out[0] = o[0]
    out[1] = o[1]
    out[2] = o[2]
    out[3] = o[3]
    out[4] = o[4]
    out[5] = o[5]
    out[6] = o[6]
    return status


@_njit
def pc_run(pc_id, params, state, f_ref, v, f_max, outs):
    """``pc_step`` over a recorded sequence as Python's ``step(f_ref, v, f_max)`` (``dx = Ts·v``,
    ``f_held`` the last command), all in compiled code: what a benchmark or a replay needs.

    Args:
        pc_id, params, state: As :func:`pc_step` (``params[3]`` is taken as 1); ``state`` is
            updated in place.
        f_ref, v, f_max: float64[n, 3], one row per tick.
        outs: float64[n, 7], receives each tick's ``out``.

    Returns:
        -1 when every tick ran, else the index of the first tick with bad input (the ticks
        before it ran).
    """
    ts = params[0]
    power = params[1] != 0.0
    cap = params[2]
    st = (state[0], state[1], state[2], state[3])
    first_bad = -1
    for k in range(f_ref.shape[0]):
        status, st, o = _step_core(
            pc_id,
            ts,
            power,
            True,
            cap,
            st,
            f_ref[k, 0],
            f_ref[k, 1],
            f_ref[k, 2],
            v[k, 0],
            v[k, 1],
            v[k, 2],
            f_max[k, 0],
            f_max[k, 1],
            f_max[k, 2],
            (0.0, 0.0, 0.0),
            (st[1], st[2], st[3]),
            (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        )
        if status != OK:
            first_bad = k
            break
        for i in range(7):
            outs[k, i] = o[i]
    state[0] = st[0]
    state[1] = st[1]
    state[2] = st[2]
    state[3] = st[3]
    return first_bad


# ====================================================================== Python side


def kernel_spec(pc: object, dx_from_v: bool = False) -> tuple[int, np.ndarray, np.ndarray] | None:
    """The kernel id, parameters and current state of a built-in PC, or ``None``.

    Args:
        pc: A passivity controller instance.
        dx_from_v: Whether the displacement observer charges ``Ts·f_held·v`` (Python's
            ``step`` without ``dx``) instead of the measured ``dx`` passed to :func:`pc_step`.

    Returns:
        ``(pc_id, params, state)`` (float64 arrays of :data:`PARAMS_SIZE` and
        :data:`STATE_SIZE`, fresh copies) when ``pc`` is exactly one of the nine built-in
        classes; ``None`` for anything else (a plug-in, a subclass of a built-in that may
        override its arithmetic, a PC whose observer was replaced), which must run through the
        Python tick.
    """
    pc_id = _CLASSES.get(type(pc))
    if pc_id is None or getattr(pc, "uses_geometry", False):
        return None  # no kernel, or it reads the port geometry (set_geometry): Python tick
    assert isinstance(pc, PassivityController)
    obs = pc.observer
    if type(obs) is not EnergyObserver or obs.ts != pc.ts:
        return None
    if pc_id == 2:
        cap = float(pc.alpha_max)  # type: ignore[attr-defined]
    elif pc_id in (6, 7):
        cap = float(pc.alpha_cap)  # type: ignore[attr-defined]
    else:
        cap = _INF
    params = np.array([pc.ts, 1.0 if obs.power else 0.0, cap, 1.0 if dx_from_v else 0.0])
    state = np.zeros(STATE_SIZE)
    state[0] = obs.energy
    if pc._held is None:  # else the last tick had another dimension: nothing held in 3-D
        state[1:4] = (pc._h0, pc._h1, pc._h2)
    return pc_id, params, state


def write_back(pc: PassivityController, state: np.ndarray, out: np.ndarray | None = None) -> None:
    """Copy a compiled run's state into the Python PC, so that it carries on from there.

    Args:
        pc: The PC :func:`kernel_spec` was taken from.
        state: The kernel's state ``[energy, f_held (3)]`` after the run.
        out: The last tick's ``out``; when given, the PC's reused :class:`Dissipation` (what
            its ``step`` last returned) is set from it too.

    Raises:
        ValueError: if ``state`` (or ``out``) is too short.
    """
    st = np.asarray(state, dtype=np.float64)
    if st.shape != (STATE_SIZE,):
        raise ValueError(f"state must have shape ({STATE_SIZE},), got {st.shape}")
    pc.observer.energy = float(st[0])
    pc._h0, pc._h1, pc._h2 = (float(x) for x in st[1:4])
    pc._held = None
    if out is None:
        return
    o = np.asarray(out, dtype=np.float64)
    if o.ndim != 1 or o.shape[0] < OUT_SIZE:
        raise ValueError(f"out must be a 1-D array of length >= {OUT_SIZE}, got {o.shape}")
    if pc._res.f_cmd.shape != (3,):
        pc._res = Dissipation(np.zeros(3))
        pc._out = memoryview(pc._res.f_cmd)
    res = pc._res
    res.f_cmd[:] = o[0:3]
    res.energy = float(o[3])
    res.dissipated = float(o[4])
    res.alpha = float(o[5])
    res.alpha_o = float(o[6])
