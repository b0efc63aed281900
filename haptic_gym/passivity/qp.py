"""An optimization-based reference PC: the slow optimum the closed forms are measured against."""

from __future__ import annotations

import numpy as np

from haptic_gym.passivity.base import VV_REST, PassivityController


def max_dissipation_no_pull(
    f: np.ndarray, v: np.ndarray, m: np.ndarray, ts: float
) -> tuple[float, np.ndarray]:
    """Most energy a command in the box that does not pull (``f·c >= 0``) can dissipate (J).

    The LP ``max -Ts (c - f)·v`` over ``|c_i| <= m_i``, ``f·c >= 0`` is a fractional knapsack:
    start at the box corner ``c_i = -m_i sign(v_i)`` (axes with ``v_i = 0`` go to
    ``m_i sign(f_i)``); if that pulls, buy back ``f·c`` on the axes where the corner opposes
    ``f``, cheapest first (cost ``|v_i|`` per unit of ``|f_i|`` gained). Exact; the tests check
    it against HiGHS.

    Returns:
        ``(dissipation in J, the maximizing command)``.
    """
    sv = np.sign(v)
    c = np.where(sv != 0.0, -m * sv, m * np.sign(f))
    # a reference with no direction (|f| < 1e-15) cannot be pulled against, as in the closed forms
    deficit = -float(f @ c) if float(f @ f) > VV_REST else 0.0
    if deficit > 0.0:
        # Axes where c_i opposes f_i can move by up to 2 m_i towards m_i sign(f_i).
        movable = np.flatnonzero((c * f) < 0.0)
        with np.errstate(over="ignore"):
            ratio = np.abs(v[movable]) / np.abs(f[movable])
        for i in movable[np.argsort(ratio, kind="stable")]:
            gain_per_unit = abs(f[i])
            t = min(2.0 * m[i], deficit / gain_per_unit)
            c[i] += t * np.sign(f[i])
            deficit -= t * gain_per_unit
            if deficit <= 0.0:
                break
    return ts * (float(f @ v) - float(v @ c)), c


class QPController(PassivityController):
    """Online optimization PC, in the spirit of Ott et al. 2011.

    Each tick: the command ``c`` inside the box ``|c_i| <= f_max_i`` that does not pull
    (``f_ref·c >= 0``), dissipates ``D* = min(demand, D_max)`` — the demand, or the most those
    constraints allow (:func:`max_dissipation_no_pull`) — and among those is closest to
    ``f_ref``::

        min ||c - f_ref||²  s.t.  |c_i| <= f_max_i,  f_ref·c >= 0,  -Ts (c - f_ref)·v >= D*

    solved with SLSQP from the LP's optimum (feasible by construction); if the solver's answer
    misses a constraint beyond rounding, it is moved along the segment to the LP point (which
    keeps it feasible). A reference outside the box is first projected into it. Slow (hundreds
    of µs); it is the yardstick, not a controller for a 5 kHz loop.
    """

    name = "qp"
    summary = (
        "Ott et al. 2011 spirit: closest command to f_ref in the box, no pull, that dissipates"
    )

    def _kn(self, f, v, e, m):
        from scipy.optimize import minimize

        ts = self.ts
        demand = -e
        d_max, c_lp = max_dissipation_no_pull(f, v, m, ts)
        target = min(demand, d_max)
        f_in = np.clip(f, -m, m)
        diss_of = lambda c: ts * float(f @ v - v @ c)  # noqa: E731
        if target <= 0.0 or diss_of(f_in) >= target:
            return f_in, diss_of(f_in), 0.0, 0.0
        if float(f @ f) <= VV_REST:
            f_pull = np.zeros_like(f)  # no direction: nothing to pull against
        else:
            f_pull = f
        scale = float(np.max(m))
        fs, ms, fp = f / scale, m / scale, f_pull / scale
        dscale = target / (ts * scale)

        def obj(y):
            r = y - fs
            return float(r @ r), 2.0 * r

        cons = (
            {
                "type": "ineq",
                "fun": lambda y: (float(fs @ v - v @ y) - dscale) / dscale * 1.0,
                "jac": lambda y: -v / dscale,
            },
            {"type": "ineq", "fun": lambda y: float(fp @ y), "jac": lambda y: fp},
        )
        sol = minimize(
            obj,
            c_lp / scale,
            jac=True,
            method="SLSQP",
            bounds=list(zip(-ms, ms, strict=True)),
            constraints=cons,
            options={"ftol": 1e-14, "maxiter": 200},
        )
        c = np.clip(sol.x * scale, -m, m)
        if diss_of(c) < target or float(f_pull @ c) < 0.0:
            # Move towards the LP point until both constraints hold (both hold there).
            lo, hi = 0.0, 1.0
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                cm = c + mid * (c_lp - c)
                if diss_of(cm) >= target and float(f_pull @ cm) >= 0.0:
                    hi = mid
                else:
                    lo = mid
            c = c + hi * (c_lp - c)
        pull = float(f_pull @ c)
        if pull < 0.0:  # rounding: remove the component that pulls
            c = np.clip(c - (pull / float(f @ f)) * f, -m, m)
        diss = diss_of(c)
        if diss > demand:
            # Rounding overshoot: slide back towards the (projected) reference, which dissipates
            # less than the target; dissipation is linear along the segment.
            d0 = diss_of(f_in)
            c = f_in + (demand - d0) / (diss - d0) * (c - f_in)
            diss = min(diss_of(c), demand)
        return c, diss, 0.0, 0.0
