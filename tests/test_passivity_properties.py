"""Invariants of every PC, over random inputs in 1 to 7 dimensions (hypothesis).

Ticks that once failed are kept as ``@example``s (replayed on every run, whatever the profile;
see tests/conftest.py): each is a ``(f_ref, v, energy, f_max)`` tuple as ``ticks()`` builds it.
"""

import sys
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st
from pc_strategies import TS, ticks

from haptic_gym.passivity import BUILTIN, make_controller, max_dissipation_no_pull
from haptic_gym.passivity import kernels as K

CLOSED_FORMS = [n for n in BUILTIN if n != "qp"]
#: HiGHS's default feasibility tolerance (1e-7) accepts violations the exact greedy does not.
TIGHT = {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10}
PCS = {name: make_controller(name, ts=TS) for name in BUILTIN}

# --- ticks that once failed --------------------------------------------------------------
#: Issue 20, found on another machine: moving along the force (f·v = 2.25e-14 > 0) at
#: |v| = 1.8e-13, so vᵀFv = 9.57e-31 is below VV_REST (1e-30). The published law, in exact
#: arithmetic, saturates stage 1 (α = α_MAX = 1/p = 2.35e16: f_cmd = 0) and stage 2
#: (α_o = 0.25/1.8e-13 = 1.39e12) lands at (0, 0.25, 0.00136): in the box. `prioritized` used to
#: skip stage 1 below VV_REST, keep f_ref whole, and still project v off f_ref, so that
#: α_o·p·f_ref pushed axis 2 (at its limit, 23) to 23.0013587.
NEAR_REST = (
    np.array([0.0, -0.125, 23.0]),
    np.array([0.0, -1.8e-13, 0.0]),
    -1.0,
    np.array([1.0, 0.25, 23.0]),
)
#: The same skip one threshold up (fixed in cb862b6, "out of the box by 6e-8"; that commit kept
#: no values, this tick is built for the regime): vᵀFv = 9.6e-23 > VV_REST but below
#: DIRECTION_EPS·vᵀv = 1e-18, where stage 1 used to be skipped too (axis 2 at 23·(1 + 4.3e-10)).
SMALL_ALONG = (
    np.array([0.0, -0.125, 23.0]),
    np.array([1e-3, -1.8e-9, 0.0]),
    -1.0,
    np.array([1.0, 0.25, 23.0]),
)
#: 47fcf61: a huge demand on a near-rest velocity made tdpa's and reference-direction's damping
#: overflow (NaN commands, from inf·0). Built for that regime (the commit kept no tick): before
#: it, this tick gave tdpa (-inf, nan, nan) and reference-direction (-inf, nan, -inf).
HUGE_DEMAND = (np.array([0.5, 0.0, 1.0]), np.array([4e-15, 0.0, 0.0]), -9e303, np.ones(3))
#: a80facd: SLSQP beat qp by 8× (see test_qp_leaves_a_motionless_axis_alone_...).
QP_DEGENERATE = (
    np.array([0.0313641446820806, -1.6860303397419772e-06, -1.2262719524656811e-307]),
    np.array([7.086578235004787, 0.0, 0.0]),
    -0.6673555041790569,
    np.array([0.1, 14.143447590362767, 55.11151676054403]),
)


def in_box(c, m, rel=0.0):
    return bool(np.all(np.abs(c) <= m * (1.0 + rel)))


def pulls(c, f, rel=1e-12):
    if float(f @ f) <= 1e-30:  # no direction: the PCs treat it as f_ref = 0
        return False
    nf = float(np.linalg.norm(f))
    return float(c @ f) < -rel * nf * (float(np.linalg.norm(c)) + nf)


@pytest.mark.parametrize("name", BUILTIN)
@given(tick=ticks())
@example(tick=NEAR_REST)
@example(tick=SMALL_ALONG)
@example(tick=HUGE_DEMAND)
def test_energy_balance_and_bounds(name, tick):
    """dissipated is exactly -Ts·d·v of the returned command, >= 0, <= demand; dampings >= 0."""
    f, v, e, m = tick
    r = PCS[name].dissipate(f, v, e, m)
    d = r.f_cmd - f
    true_diss = -TS * float(d @ v)
    # rounding of f_cmd - f_ref is relative to |f_ref| and |f_cmd|, not to |d|
    scale = TS * float((np.abs(f) + np.abs(r.f_cmd)) @ np.abs(v))
    assert abs(r.dissipated - true_diss) <= 1e-9 * scale + 1e-300
    assert r.energy_after == r.energy + r.dissipated
    assert r.dissipated >= 0.0
    assert r.dissipated <= -e * (1 + 1e-9)
    assert r.alpha >= 0.0 and r.alpha_o >= 0.0
    assert np.all(np.isfinite(r.f_cmd))


@pytest.mark.parametrize("name", ["prioritized-box", "prioritized-box-sampled"])
@given(tick=ticks())
@example(tick=NEAR_REST)
@example(tick=SMALL_ALONG)
def test_prioritized_box_never_leaves_box_nor_pulls(name, tick):
    f, v, e, m = tick
    r = PCS[name].dissipate(f, v, e, m)
    assert in_box(r.f_cmd, m)  # exact, no tolerance
    assert not pulls(r.f_cmd, f)


@given(tick=ticks())
def test_sampled_variant_caps_both_dampings_and_equals_box_below_the_cap(tick):
    """Both dampings stay under 2m/Ts; where prioritized-box's already do, the two agree.
    (Capping stage 1 can leave more room to stage 2, so the capped PC may dissipate more.)"""
    f, v, e, m = tick
    capped = PCS["prioritized-box-sampled"]
    r = capped.dissipate(f, v, e, m)
    assert r.alpha <= capped.alpha_cap and r.alpha_o <= capped.alpha_cap
    b = PCS["prioritized-box"].dissipate(f, v, e, m)
    if b.alpha <= capped.alpha_cap and b.alpha_o <= capped.alpha_cap:
        np.testing.assert_array_equal(r.f_cmd, b.f_cmd)


@given(tick=ticks())
@example(tick=NEAR_REST)
@example(tick=SMALL_ALONG)
def test_published_prioritized_stays_in_box_when_moving_along_the_force(tick):
    """In exact arithmetic the law keeps the box whenever f_ref·v > 0: either stage 1 pays the
    whole demand with f_cmd = s·f_ref, s in [0, 1], or it saturates at f_cmd = 0 and stage 2
    adds at most f_max_i on each axis, orthogonally to f_ref (no pull)."""
    f, v, e, m = tick
    if float(f @ v) <= 0.0:
        return
    r = PCS["prioritized"].dissipate(f, v, e, m)
    assert in_box(r.f_cmd, m, rel=1e-12)
    assert not pulls(r.f_cmd, f)


def published_exact(f, v, e, m, ts=TS):
    """The paper's law (sections II-C, II-D) in exact rational arithmetic: ``(f_cmd, α, α_o)``.

    ``α_MAX = sqrt(fᵀf / vᵀFv) = fᵀf/|f·v|`` is rational; ``α_oMAX = min_i f_max_i/|v_o,i|``
    (with the absolute value). Stage 1 acts when ``E < 0`` and ``vᵀFv > 0``, stage 2 when
    ``E_res < 0`` and ``v_oᵀv_o > 0``, as printed.
    """
    f, v, m = ([Fraction(float(x)) for x in a] for a in (f, v, m))
    e, ts = Fraction(e), Fraction(ts)
    ff = sum(x * x for x in f)
    fv = sum(a * b for a, b in zip(f, v, strict=True))
    c, a, o = list(f), Fraction(0), list(v)
    if ff > 0 and fv != 0 and e < 0:
        p = fv / ff
        a = min(-e / (ts * fv * p), ff / abs(fv))
        c = [(1 - a * p) * x for x in f]
        e += ts * a * fv * p
        o = [vi - p * fi for vi, fi in zip(v, f, strict=True)]
    oo = sum(x * x for x in o)
    ao = Fraction(0)
    if e < 0 and oo > 0:
        ao = min([-e / (ts * oo)] + [mi / abs(oi) for mi, oi in zip(m, o, strict=True) if oi])
        c = [ci - ao * oi for ci, oi in zip(c, o, strict=True)]
    return np.array([float(x) for x in c]), _float(a), _float(ao)


def _float(x):
    """A damping as reported: the largest float64 for one beyond it."""
    return float(min(x, Fraction(sys.float_info.max)))


_UNSATURATED = (NEAR_REST[0], NEAR_REST[1], -1e-18, NEAR_REST[3])  # Ts·f·v = 4.5e-18 J
_AGAINST = (NEAR_REST[0], -NEAR_REST[1], -1.0, NEAR_REST[3])  # f·v < 0: stage 1 doubles f
#: vᵀFv underflows to 0.0 (f·v = 1.25e-171); stage 2 along axis 0, above rest
_UNDERFLOW = (NEAR_REST[0], np.array([1e-3, -1e-170, 0.0]), -1.0, NEAR_REST[3])
#: f·v = 1.25e-311 (subnormal): α = 1/p = 4.2e313 is reported as the largest float
_ALPHA_OVERFLOWS = (NEAR_REST[0], np.array([1e-3, -1e-310, 0.0]), -1.0, NEAR_REST[3])


@pytest.mark.parametrize(
    "tick",
    [NEAR_REST, _UNSATURATED, _AGAINST, _UNDERFLOW, _ALPHA_OVERFLOWS, SMALL_ALONG],
    ids=["saturated", "unsaturated", "against", "vFv-underflows", "alpha-overflows", "small"],
)
def test_published_prioritized_near_rest_is_the_exact_law(tick):
    """Below VV_REST (|F v| < 1e-15) stage 1 still acts, as the law says: the float fast path,
    the numpy path (the same tick padded to 4 axes) and the kernel give the exact-arithmetic
    command and dampings to 1e-12 (against the force, the law's command leaves the box: 2·f).
    These ticks keep stage 2 above its rest guards (v_oᵀv_o > VV_REST, > DIRECTION_EPS·vᵀv),
    where the implementation, not the law, stops."""
    f, v, e, m = tick
    c_x, a_x, ao_x = published_exact(f, v, e, m)
    pc = PCS["prioritized"]
    r = pc.dissipate(f, v, e, m)
    pid, params, _ = K.kernel_spec(pc)
    out = np.full(K.OUT_SIZE, np.nan)
    assert K.pc_dissipate(pid, params, f, v, e, m, out) == K.OK
    c4, d4, a4, ao4 = pc._kn(np.append(f, 0.0), np.append(v, 0.0), e, np.append(m, 1.0))
    tol = 1e-12 * float(np.max(m))
    for c, a, ao in ((r.f_cmd, r.alpha, r.alpha_o), (out[:3], out[5], out[6]), (c4, a4, ao4)):
        np.testing.assert_allclose(c[:3], c_x, rtol=0, atol=tol)
        assert a == pytest.approx(a_x, rel=1e-12) and ao == pytest.approx(ao_x, rel=1e-12)
    assert d4 == pytest.approx(r.dissipated, rel=1e-12) and out[4] == r.dissipated


@pytest.mark.parametrize("name", CLOSED_FORMS)
@given(tick=ticks(max_n=4))
@example(tick=NEAR_REST)
def test_qp_dissipates_at_least_any_feasible_closed_form(name, tick):
    f, v, e, m = tick
    r = PCS[name].dissipate(f, v, e, m)
    if not in_box(r.f_cmd, m, rel=1e-12) or pulls(r.f_cmd, f):
        return
    q = PCS["qp"].dissipate(f, v, e, m)
    assert q.dissipated >= r.dissipated * (1 - 1e-7) - 1e-15
    assert in_box(q.f_cmd, m, rel=1e-12) and not pulls(q.f_cmd, f, rel=1e-9)


@pytest.mark.parametrize("name", BUILTIN)
@given(tick=ticks(n=3))
@example(tick=NEAR_REST)
@example(tick=SMALL_ALONG)
@example(tick=HUGE_DEMAND)
def test_three_axis_fast_path_matches_general_path(name, tick):
    """The float kernel (n = 3) and the numpy path compute the same command."""
    f, v, e, m = tick
    pc = PCS[name]
    fast = pc.dissipate(f, v, e, m)
    c, diss, _, _ = pc._kn(f, v, e, m)
    tol = 1e-9 * (float(np.max(m)) + float(np.max(np.abs(fast.f_cmd))))
    np.testing.assert_allclose(fast.f_cmd, c, rtol=0, atol=tol)
    assert diss == pytest.approx(fast.dissipated, rel=1e-9, abs=1e-18)


@given(tick=ticks(max_n=5))
def test_no_pull_lp_matches_highs(tick):
    from scipy.optimize import linprog

    f, v, _, m = tick
    best, c = max_dissipation_no_pull(f, v, m, TS)
    nf = float(np.linalg.norm(f))
    if nf * nf > 1e-30:  # HiGHS drops tiny coefficients: normalize the no-pull row
        sol = linprog(v, A_ub=-(f / nf)[None, :], b_ub=[0.0], bounds=list(zip(-m, m, strict=True)),
                      options=TIGHT)  # fmt: skip
    else:  # no direction: no pull constraint, as in the PCs
        sol = linprog(v, bounds=list(zip(-m, m, strict=True)), options=TIGHT)
    assert sol.status == 0
    ref = TS * (float(f @ v) - float(v @ sol.x))
    assert best == pytest.approx(ref, rel=1e-7, abs=1e-12)
    assert in_box(c, m, rel=1e-12) and not pulls(c, f, rel=1e-9)


@pytest.mark.parametrize("name", BUILTIN)
@given(tick=ticks(), scale=st.floats(0.0, 5.0))
def test_no_demand_no_change(name, tick, scale):
    """energy >= 0: the PC renders f_ref untouched."""
    f, v, _, m = tick
    r = PCS[name].dissipate(f, v, scale, m)
    np.testing.assert_array_equal(r.f_cmd, f)
    assert r.dissipated == 0.0


def test_qp_leaves_a_motionless_axis_alone_in_a_degenerate_no_pull():
    """The tick hypothesis found (SLSQP beat qp by 8×): v along axis 0 only, a reference with
    entries of 1.7e-6 and 1.2e-307 on the motionless axes, demand beyond the no-pull maximum,
    so the only feasible commands pay it with axis 0 at -7.6e-4 and axis 1 at its limit, and
    axis 2 (f_2 ~ 1e-307: it cannot change f·c beyond rounding) should not move. qp used to
    blend towards an LP optimum that put axis 2 at -55 N·m (objective 1557 against 200)."""
    f = np.array([0.0313641446820806, -1.6860303397419772e-06, -1.2262719524656811e-307])
    v = np.array([7.086578235004787, 0.0, 0.0])
    m = np.array([0.1, 14.143447590362767, 55.11151676054403])
    r = PCS["qp"].dissipate(f, v, -0.6673555041790569, m)
    target, c_lp = max_dissipation_no_pull(f, v, m, TS)
    assert abs(c_lp[2]) < 1e-12  # the LP optimum leaves it too
    assert r.dissipated == pytest.approx(target, rel=1e-8)
    assert abs(r.f_cmd[2]) < 1e-12
    assert r.f_cmd[1] == pytest.approx(-m[1], rel=1e-12)
    # SLSQP's optimum of the same QP, from that run: 200.0380940288721 (qp had 1557.3)
    assert float((r.f_cmd - f) @ (r.f_cmd - f)) <= 200.0380940288721 * (1 + 1e-9)


@given(tick=ticks(max_n=4))
@example(tick=QP_DEGENERATE)
def test_qp_is_the_optimum_slsqp_finds(tick):
    """The exact KKT solve is at least as close to f_ref as SLSQP's answer to the same QP."""
    from scipy.optimize import minimize

    f, v, e, m = tick
    q = PCS["qp"].dissipate(f, v, e, m)
    target, _ = max_dissipation_no_pull(f, v, m, TS)
    target = min(-e, target)
    if target <= 0 or float(f @ f) <= 1e-30 or float(v @ v) <= 1e-30:
        return
    cons = [
        {"type": "ineq", "fun": lambda c: (TS * float(v @ (f - c)) - target) / target * 1e-3},
        {"type": "ineq", "fun": lambda c: float(f @ c)},
    ]
    ref = minimize(
        lambda c: float((c - f) @ (c - f)),
        q.f_cmd,
        method="SLSQP",
        bounds=list(zip(-m, m, strict=True)),
        constraints=cons,
        options={"ftol": 1e-15, "maxiter": 500},
    )
    if not ref.success:
        return
    ok = all(c["fun"](ref.x) >= -1e-9 for c in cons)
    if ok:
        obj_q = float((q.f_cmd - f) @ (q.f_cmd - f))
        assert obj_q <= ref.fun + 1e-7 * (1.0 + ref.fun)
    # the command is representable only to rounding of |f_ref| and |f_max|
    slack = 1e-12 * TS * float((np.abs(f) + m) @ np.abs(v))
    assert q.dissipated >= target * (1 - 1e-8) - slack
