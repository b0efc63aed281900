"""The physical limit: the most energy any command inside the actuator limits could dissipate.

Metrics divide a PC's dissipation by this number, so that "dissipated 40 % of what was possible"
means the same on every configuration.
"""

from __future__ import annotations

import numpy as np

from haptic_gym.passivity.base import check_inputs


def physical_limit(
    f_ref: np.ndarray, v: np.ndarray, energy: float, f_max: np.ndarray, ts: float = 2e-4
) -> float:
    """Most energy a command in the box ``|f_cmd_i| <= f_max_i`` can dissipate this tick (J).

    The dissipation of a command ``c`` is ``-Ts (c - f_ref)·v``, linear in ``c``, so over a box
    it is largest at the corner ``c_i = -f_max_i sign(v_i)``:
    ``Ts (f_ref·v + Σ f_max_i |v_i|)``. It is capped at the demand ``max(0, -energy)`` and
    floored at 0. This is the joint-port closed form; for a box in other coordinates see
    :func:`physical_limit_lp`.

    Args:
        f_ref: Reference (N or N·m), shape ``(n,)``.
        v: Velocity (m/s or rad/s), shape ``(n,)``.
        energy: Observer energy (J).
        f_max: Per-axis limits (> 0), shape ``(n,)``.
        ts: Sample time (s).
    """
    f, vv, e, m = check_inputs(f_ref, v, energy, f_max)
    if e >= 0.0:
        return 0.0
    best = ts * (float(f @ vv) + float(m @ np.abs(vv)))
    return min(-e, max(0.0, best))


def physical_limit_lp(
    f_ref: np.ndarray,
    v: np.ndarray,
    energy: float,
    a: np.ndarray,
    b: np.ndarray,
    ts: float = 2e-4,
) -> float:
    """The physical limit over a general polytope ``|A f_cmd| <= b`` (an LP, solved by HiGHS).

    Use it for a port whose actuator box is not axis-aligned, e.g. Cartesian forces with joint
    limits: ``A = Jᵀ``, ``b = τ_max``. (For square, invertible ``A`` the answer equals
    :func:`physical_limit` in the coordinates ``A f``, which the tests check.)

    Args:
        f_ref: Reference (N), shape ``(n,)``.
        v: Velocity (m/s), shape ``(n,)``.
        energy: Observer energy (J).
        a: Constraint matrix, shape ``(k, n)``.
        b: Limits (> 0), shape ``(k,)``.
        ts: Sample time (s).

    Raises:
        ValueError: on bad shapes or values.
        RuntimeError: if the LP solver fails.
    """
    from scipy.optimize import linprog

    f, vv, e, _ = check_inputs(f_ref, v, energy, np.ones(len(np.atleast_1d(f_ref))))
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != f.shape[0] or b.shape != (a.shape[0],):
        raise ValueError(f"a must be (k, {f.shape[0]}) and b (k,), got {a.shape} and {b.shape}")
    if not (np.isfinite(a).all() and np.isfinite(b).all() and (b > 0).all()):
        raise ValueError("a must be finite and b finite and > 0")
    if e >= 0.0:
        return 0.0
    scale = float(np.max(np.abs(vv)))
    if scale == 0.0:
        return 0.0
    # HiGHS treats tiny objective coefficients as zero: solve with the velocity normalized
    sol = linprog(
        vv / scale,
        A_ub=np.vstack([a, -a]),
        b_ub=np.concatenate([b, b]),
        bounds=(None, None),
        method="highs",
        options={"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10},
    )
    if sol.status != 0:
        raise RuntimeError(f"physical-limit LP failed: {sol.message}")
    best = ts * (float(f @ vv) - float(vv @ sol.x))
    return min(-e, max(0.0, best))
