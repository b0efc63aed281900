"""An optimization-based reference PC: the slow optimum the closed forms are measured against."""

from __future__ import annotations

import math

import numpy as np

from haptic_gym.passivity.base import VV_REST, PassivityController
from haptic_gym.passivity.kernels import PULL_ROUNDING


def _dot(x: list[float], y: list[float]) -> float:
    """``x·y`` summed left to right in plain float arithmetic.

    numpy's dot of short vectors is a BLAS kernel whose rounding (an FMA chain on machines that
    have one) differs from a plain sum; the compiled ``qp`` (``haptic_gym.passivity.kernels``)
    sums left to right, and so does this, so the two agree bit for bit.
    """
    s = x[0] * y[0]
    for i in range(1, len(x)):
        s += x[i] * y[i]
    return s


def max_dissipation_no_pull(
    f: np.ndarray, v: np.ndarray, m: np.ndarray, ts: float, g: np.ndarray | None = None
) -> tuple[float, np.ndarray]:
    """Most energy a command in the box that does not pull can dissipate (J).

    No pull means ``g·c >= min(0, g·f)`` with ``g`` the pull direction (``g = f`` when omitted:
    ``f·c >= 0``): ``g·c >= 0`` whenever ``g·f >= 0``, and a reference that already pulls along
    ``g`` is not made to pull more. The LP ``max -Ts (c - f)·v`` over ``|c_i| <= m_i`` and that
    constraint is a fractional knapsack: start at the box corner ``c_i = -m_i sign(v_i)`` (axes
    with ``v_i = 0``, which dissipate nothing, stay at the reference ``clip(f_i)``); if that
    pulls, buy back ``g·c`` on the axes that can still move towards ``m_i sign(g_i)``, cheapest
    first (cost ``|v_i|`` per unit of ``|g_i|`` gained: the motionless axes first, for free).
    An axis whose whole room buys less than :data:`PULL_ROUNDING` of ``|g|·|m|`` is left where it
    is: moving it would change ``g·c`` by rounding only (a reference entry of 1e-300 against a
    limit of 50 once sent such an axis to its limit for nothing). Exact otherwise; the tests
    check it against HiGHS.

    Args:
        f: Reference (N or N·m), shape ``(n,)``.
        v: Velocity (m/s or rad/s), shape ``(n,)``.
        m: Limits (> 0), shape ``(n,)``.
        ts: Sample time (s).
        g: Pull direction, shape ``(n,)``; ``None`` for ``g = f``. A ``g`` with ``gᵀg <= 1e-30``
            has no direction and constrains nothing.

    Returns:
        ``(dissipation in J, the maximizing command)``.
    """
    g = f if g is None else g
    fl, vl, ml, gl = f.tolist(), v.tolist(), m.tolist(), g.tolist()
    sv = np.sign(v)
    c = np.where(sv != 0.0, -m * sv, np.clip(f, -m, m))
    cl = c.tolist()
    # a pull direction with no direction (|g| < 1e-15) cannot be pulled against
    floor = min(0.0, _dot(gl, fl))
    gg = _dot(gl, gl)
    deficit = floor - _dot(gl, cl) if gg > VV_REST else 0.0
    if deficit > 0.0:
        # Each axis can move towards m_i sign(g_i) by its room m_i - sign(g_i) c_i.
        sg = np.sign(g)
        room = np.where(sg != 0.0, m - sg * c, 0.0)
        tiny = PULL_ROUNDING * math.sqrt(gg) * math.sqrt(_dot(ml, ml))
        movable = np.flatnonzero((room > 0.0) & (room * np.abs(g) > tiny))
        with np.errstate(over="ignore"):
            ratio = np.abs(v[movable]) / np.abs(g[movable])
        rl = room.tolist()
        for i in movable[np.argsort(ratio, kind="stable")].tolist():
            gain_per_unit = abs(gl[i])
            need = deficit / gain_per_unit
            if need <= rl[i]:  # this axis closes the deficit: solve g·c = floor for it
                cl[i] = 0.0
                cl[i] = min(ml[i], max(-ml[i], (floor - _dot(gl, cl)) / gl[i]))
                break
            cl[i] = ml[i] if gl[i] > 0.0 else -ml[i]
            deficit -= rl[i] * gain_per_unit
    return ts * (_dot(fl, vl) - _dot(vl, cl)), np.array(cl)


def _project_knapsack(
    r: list[float], a: list[float], beta: float, m: list[float]
) -> tuple[list[float], float]:
    """Exact ``argmin ||c - r||²`` over ``|c_i| <= m_i``, ``a·c <= beta`` (if feasible).

    The minimizer is ``c(λ) = clip(r - λ a, -m, m)`` for the smallest ``λ >= 0`` with
    ``a·c(λ) <= beta``; ``a·c(λ)`` is non-increasing and piecewise linear in ``λ`` with
    breakpoints where a coordinate reaches a bound, so ``λ`` is found exactly by walking the
    sorted breakpoints and interpolating on the crossing segment. Plain floats: the vectors
    are short and numpy's per-call overhead would dominate.

    Returns:
        ``(c, λ)``; ``λ = inf`` when the constraint cannot be met inside the box.
    """
    n = len(r)

    def at(lam: float) -> list[float]:
        return [min(max(r[i] - lam * a[i], -m[i]), m[i]) for i in range(n)]

    def phi(c: list[float]) -> float:
        return _dot(a, c)

    c = at(0.0)
    p0 = phi(c)
    if p0 <= beta:
        return c, 0.0
    bps = set()
    for i in range(n):
        if a[i] != 0.0:
            for bound in (m[i], -m[i]):
                lam = (r[i] - bound) / a[i]
                if lam > 0.0 and lam != math.inf:
                    bps.add(lam)
    lam0 = 0.0
    for lam1 in sorted(bps):
        c1 = at(lam1)
        p1 = phi(c1)
        if p1 <= beta:
            lam = lam1 if p0 == p1 else lam0 + (p0 - beta) / (p0 - p1) * (lam1 - lam0)
            return at(lam), lam
        lam0, p0 = lam1, p1
    return at(lam0), math.inf


class QPController(PassivityController):
    """Online optimization PC, in the spirit of Ott et al. 2011.

    Each tick: the command ``c`` inside the box ``|c_i| <= f_max_i`` that does not pull
    (``g·c >= min(0, g·f_ref)``, with ``g = f_ref`` unless a pull direction was set through
    :meth:`set_geometry`), dissipates ``D* = min(demand, D_max)`` — the demand, or the most
    those constraints allow (:func:`max_dissipation_no_pull`) — and among those is closest to
    ``f_ref``::

        min ||c - f_ref||²  s.t.  |c_i| <= f_max_i,  g·c >= min(0, g·f_ref),
                                  -Ts (c - f_ref)·v >= D*

    solved exactly through its KKT conditions: ``c = clip(f_ref - λ Ts v + μ g, ±f_max)``;
    for a given ``μ`` the smallest feasible ``λ`` comes from an exact breakpoint search
    (:func:`_project_knapsack`), and ``μ > 0`` (only when the ``μ = 0`` answer pulls) is the
    root of the monotone ``g·c(μ)`` (Brent). The tests check it against SLSQP. A reference
    outside the box is first projected into it. About a hundred µs per tick: the yardstick, not
    a controller for a 5 kHz loop. It ignores any inertia: it has no damping cap.

    Args:
        ts: Sample time (s).
        observer: Observer form.
        geometry: Announce ``uses_geometry`` to the loop, so that it hands this PC the port's
            pull direction (default False: ``g = f_ref``, the in-port no-pull). A pull
            direction set through :meth:`set_geometry` is used either way.
    """

    name = "qp"
    kernel = "qp"
    summary = (
        "Ott et al. 2011 spirit: closest command to f_ref in the box, no pull, that dissipates"
    )

    def __init__(
        self, ts: float = 2e-4, observer: str = "displacement", *, geometry: bool = False
    ) -> None:
        super().__init__(ts=ts, observer=observer)
        if not isinstance(geometry, bool):
            raise ValueError(f"geometry must be True or False, got {geometry!r}")
        self.uses_geometry = geometry  # type: ignore[misc]

    def _kn(self, f, v, e, m):
        ts = self.ts
        g = self._pull
        if g is None:
            g = f
        elif g.shape != f.shape:
            raise ValueError(
                f"pull_dir has {g.shape[0]} entries but the port has n = {f.shape[0]} axes"
            )
        demand = -e
        d_max, c_lp = max_dissipation_no_pull(f, v, m, ts, g)
        target = min(demand, d_max)
        # dot products summed left to right (_dot), as the compiled kernel does: bit-equal
        fl, vl, ml = f.tolist(), v.tolist(), m.tolist()
        fv = _dot(fl, vl)
        f_in = np.clip(f, -m, m)

        def diss_of(c: np.ndarray) -> float:
            return ts * (fv - _dot(vl, c.tolist()))

        if target <= 0.0 or diss_of(f_in) >= target or _dot(vl, vl) <= VV_REST:
            return f_in, diss_of(f_in), 0.0, 0.0  # nothing asked, or at rest (as the others)
        gl = g.tolist()
        if _dot(gl, gl) <= VV_REST:
            f_pull = np.zeros_like(f)  # no direction: nothing to pull against
        else:
            f_pull = g
        pl = f_pull.tolist()
        # no pull: f_pull·c >= floor (0, or the reference's own pull if it already pulls)
        floor = min(0.0, _dot(pl, fl))
        # Exact solve. KKT: c = clip(f - λ a + μ f_pull, -m, m) with λ, μ >= 0, where a·c <= β
        # is the dissipation constraint. μ = 0 first; if that pulls, find the μ that makes
        # f_pull·c = floor (a non-decreasing function of μ: the derivative of the concave dual).
        a = (ts * v).tolist()
        beta = ts * fv - target * (1.0 - 1e-12)
        cl, lam = _project_knapsack(fl, a, beta, ml)
        if lam != math.inf and _dot(pl, cl) < floor:
            from scipy.optimize import brentq

            def shifted(mu: float) -> list[float]:
                return [fi + mu * gi for fi, gi in zip(fl, pl, strict=True)]

            def pull(mu: float) -> float:
                return _dot(pl, _project_knapsack(shifted(mu), a, beta, ml)[0]) - floor

            hi_mu = 1.0
            # a tiny f_ref component against a large limit needs a large μ (~ f_max_i/|f_i|)
            while pull(hi_mu) < 0.0 and hi_mu < 1e30:
                hi_mu *= 8.0
            if pull(hi_mu) >= 0.0:
                mu = brentq(pull, 0.0, hi_mu, xtol=1e-14, rtol=1e-13)
                cl, lam = _project_knapsack(shifted(mu), a, beta, ml)
            else:
                lam = math.inf
        c = np.array(cl) if lam != math.inf else c_lp.copy()  # inf: the LP's optimum
        pp = _dot(pl, pl)
        pull_now = _dot(pl, c.tolist())
        if pull_now < floor:  # rounding: remove the component that pulls
            c = np.clip(c - ((pull_now - floor) / pp) * f_pull, -m, m)
        # rounding scale of f_pull·c: a pull below it is no pull
        pull_tol = -1e-12 * math.sqrt(pp) * (math.sqrt(_dot(ml, ml)) + 1.0)
        if diss_of(c) < target * (1.0 - 1e-9) or _dot(pl, c.tolist()) - floor < pull_tol:
            # Degenerate references (components 1e10 apart) lose the target to cancellation in
            # clip(f + μ f - λ a) (the solve aims at 1 - 1e-12 of it); move towards the LP
            # point, which meets both constraints.
            lo, hi = 0.0, 1.0
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                cm = c + mid * (c_lp - c)
                if (
                    diss_of(cm) >= target * (1.0 - 1e-9)
                    and _dot(pl, cm.tolist()) - floor >= pull_tol
                ):
                    hi = mid
                else:
                    lo = mid
            c = c + hi * (c_lp - c)
        diss = diss_of(c)
        if diss > demand:
            # Rounding overshoot: slide back towards the (projected) reference, which dissipates
            # less than the target; dissipation is linear along the segment.
            d0 = diss_of(f_in)
            c = f_in + (demand - d0) / (diss - d0) * (c - f_in)
            diss = min(diss_of(c), demand)
        return c, diss, 0.0, 0.0
