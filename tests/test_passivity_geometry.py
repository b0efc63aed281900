"""The port-geometry hook (set_geometry) and prioritized-active-set, the PC that reads it."""

import pickle

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from pc_strategies import TS, geometries, ticks

from haptic_gym.passivity import BUILTIN, PassivityController, kernels, make_controller
from haptic_gym.passivity.qp import max_dissipation_no_pull

NAME = "prioritized-active-set"
TIGHT = {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10}


def pc_with(g, inertia, name=NAME, **kw):
    pc = make_controller(name, ts=TS, **kw)
    pc.set_geometry(g, inertia)
    return pc


def pull_floor(g, f):
    """The no-pull floor of g·c: 0, or g·f when the reference already pulls."""
    return min(0.0, float(g @ f))


def pull_tol(g, c, f, m):
    return (
        1e-12
        * float(np.linalg.norm(g))
        * (float(np.linalg.norm(c)) + float(np.linalg.norm(f)) + float(np.linalg.norm(m)))
    )


@st.composite
def geometric_ticks(draw, n=None, max_n=7):
    f, v, e, m = draw(ticks(n=n, max_n=max_n))
    g, inertia = draw(geometries(f.shape[0], f))
    return f, v, e, m, g, inertia


# ---------------------------------------------------------------- properties, 1-7 axes
@given(tick=geometric_ticks())
def test_box_no_pull_energy_balance_and_damper_bound(tick):
    """Exact box; g·c >= min(0, g·f); dissipated = -Ts·d·v; the damping force, held one tick on
    the inertia alone, does not reverse the motion it damps (Ts·dᵀM⁻¹d <= -d·v, i.e.
    d·(v + Ts M⁻¹d) <= 0), and stage 1's damping is within m/Ts for m = fᵀf/fᵀM⁻¹f, the inertia
    along f."""
    f, v, e, m, g, inertia = tick
    r = pc_with(g, inertia).dissipate(f, v, e, m)
    c = r.f_cmd
    assert np.all(np.abs(c) <= m)  # exact, no tolerance
    gg = f if g is None else g
    if float(gg @ gg) > 1e-30:
        assert float(gg @ c) >= pull_floor(gg, f) - pull_tol(gg, c, f, m)
    d = c - f
    true_diss = -TS * float(d @ v)
    scale = TS * float((np.abs(f) + np.abs(c)) @ np.abs(v))
    assert abs(r.dissipated - true_diss) <= 1e-9 * scale + 1e-300
    assert r.energy_after == r.energy + r.dissipated
    assert 0.0 <= r.dissipated <= -e * (1 + 1e-9)
    assert r.alpha >= 0.0 and r.alpha_o >= 0.0
    minv = np.linalg.inv(inertia)
    ke = TS * float(d @ minv @ d)
    work = -float(d @ v)
    # d = c - f is known to rounding of |f| and |c|, not of |d|: bound the effect of that
    ulp = 1e-14 * (float(np.linalg.norm(f)) + float(np.linalg.norm(c)))
    slope = 2.0 * TS * float(np.linalg.norm(minv @ d)) + float(np.linalg.norm(v))
    assert ke <= work + 1e-9 * ke + ulp * slope + 1e-300
    ff = float(f @ f)
    if r.alpha > 0.0:
        m_f = ff / float(f @ minv @ f)
        assert r.alpha <= m_f / TS * (1 + 1e-9)


@given(tick=geometric_ticks(max_n=5))
def test_never_dissipates_more_than_qp_with_the_same_pull_direction(tick):
    """qp (same g) solves the same problem without the damper bound: it dissipates at least as
    much, and both stay in the box without pulling along g."""
    f, v, e, m, g, inertia = tick
    r = pc_with(g, inertia).dissipate(f, v, e, m)
    q = pc_with(g, None, name="qp").dissipate(f, v, e, m)
    assert q.dissipated >= r.dissipated * (1 - 1e-7) - 1e-15
    gg = f if g is None else g
    if float(gg @ gg) > 1e-30:
        tol = 1e-9 * float(np.linalg.norm(gg)) * (float(np.linalg.norm(m)) + 1.0)
        assert float(gg @ q.f_cmd) >= pull_floor(gg, f) - tol
    assert np.all(np.abs(q.f_cmd) <= m * (1 + 1e-12))


@given(tick=geometric_ticks(max_n=5))
def test_qp_reaches_the_no_pull_optimum_highs_finds(tick):
    """max_dissipation_no_pull with g is the LP's optimum, and qp dissipates min(demand, it)."""
    from scipy.optimize import linprog

    f, v, e, m, g, _ = tick
    gg = f if g is None else g
    best, _ = max_dissipation_no_pull(f, v, m, TS, g)
    ng = float(np.linalg.norm(gg))
    bounds = list(zip(-m, m, strict=True))
    if ng * ng > 1e-30:  # normalized no-pull row: HiGHS drops tiny coefficients
        floor = pull_floor(gg, f) / ng
        sol = linprog(v, A_ub=-(gg / ng)[None, :], b_ub=[-floor], bounds=bounds, options=TIGHT)
    else:
        sol = linprog(v, bounds=bounds, options=TIGHT)
    assert sol.status == 0
    ref = TS * (float(f @ v) - float(v @ sol.x))
    assert best == pytest.approx(ref, rel=1e-7, abs=1e-12)
    q = pc_with(g, None, name="qp").dissipate(f, v, e, m)
    slack = 1e-12 * TS * float((np.abs(f) + m) @ np.abs(v))
    if float(v @ v) > 1e-30:
        assert q.dissipated >= min(-e, best) * (1 - 1e-8) - slack


@given(tick=geometric_ticks(n=3))
def test_three_axis_fast_path_matches_general_path(tick):
    f, v, e, m, g, inertia = tick
    for inert in (inertia, None, float(np.trace(inertia)) / 3.0):
        pc = pc_with(g, inert)
        fast = pc.dissipate(f, v, e, m)
        c, diss, a, _ = pc._kn(f, v, e, m)
        tol = 1e-9 * (float(np.max(m)) + float(np.max(np.abs(fast.f_cmd))))
        info = repr(
            (
                f.tolist(),
                v.tolist(),
                e,
                m.tolist(),
                g if g is None else g.tolist(),
                inertia.tolist(),
                inert,
            )
        )
        np.testing.assert_allclose(fast.f_cmd, c, rtol=0, atol=tol, err_msg=info)
        assert diss == pytest.approx(fast.dissipated, rel=1e-9, abs=1e-18)
        assert a == pytest.approx(fast.alpha, rel=1e-9, abs=1e-12)


@given(tick=geometric_ticks())
def test_without_geometry_it_keeps_the_in_port_no_pull_and_the_fallback_mass(tick):
    """No pull_dir: g = f_ref; no inertia: mass·I. Same answer as setting them explicitly."""
    f, v, e, m, _, _ = tick
    plain = make_controller(NAME, ts=TS, mass=3e-3).dissipate(f, v, e, m)
    explicit = pc_with(f.copy(), 3e-3, mass=1.0).dissipate(f, v, e, m)
    np.testing.assert_allclose(plain.f_cmd, explicit.f_cmd, rtol=0, atol=1e-12 * np.max(m))
    if float(f @ f) > 1e-30:  # a reference with no direction cannot be pulled against
        assert float(plain.f_cmd @ f) >= -pull_tol(f, plain.f_cmd, f, m)


@given(tick=geometric_ticks(max_n=4))
def test_at_least_prioritized_box_without_a_damper_bound(tick):
    """With the in-port no-pull (g = f) and no binding damper bound, the walk starts where
    prioritized-box's second stage does and only goes on: it dissipates at least as much."""
    f, v, e, m, _, _ = tick
    # Within a few decades of the at-rest threshold (vᵀv < 1e-30) the two PCs test rest on
    # different projections of v (stage 1's f-component, the walk's residual), so one may
    # book ~1e-16 J the other calls rest (hypothesis found v = 4e-15 rad/s); not the property.
    assume(float(v @ v) == 0.0 or float(v @ v) > 1e-24)
    r = pc_with(None, 1e12).dissipate(f, v, e, m)
    b = make_controller("prioritized-box", ts=TS).dissipate(f, v, e, m)
    assert r.dissipated >= b.dissipated * (1 - 1e-9) - 1e-18


# ---------------------------------------------------------------- worked by hand
def test_hand_example_walk_goes_on_past_the_first_limit():
    """2-D, f_ref = 0 (no direction, no pull constraint), v = (2, 1) rad/s,
    τ_max = (1, 3) N·m, demand 1 J, Ts = 2e-4 s, no binding damper bound.

    Step 1 along u = v: the box ratio test gives α = min(1/2, 3/1) = 0.5, c = (-1, -0.5),
    dissipating Ts·0.5·(4 + 1) = 5e-4 J; axis 0 is at its limit. prioritized-box stops here.
    Step 2 along u = (0, 1): α = (3 - 0.5)/1 = 2.5, c = (-1, -3), another Ts·2.5·1 = 5e-4 J.
    Total 1e-3 J = Ts·Σ τ_max,i |v_i|, the physical limit (the box corner).
    """
    f, v, m = np.zeros(2), np.array([2.0, 1.0]), np.array([1.0, 3.0])
    r = pc_with(None, 1e6).dissipate(f, v, -1.0, m)
    np.testing.assert_allclose(r.f_cmd, [-1.0, -3.0], rtol=0, atol=1e-12)
    assert r.dissipated == pytest.approx(1e-3, rel=1e-12)
    assert r.alpha_o == pytest.approx(0.5, rel=1e-12)
    b = make_controller("prioritized-box", ts=TS).dissipate(f, v, -1.0, m)
    assert b.dissipated == pytest.approx(5e-4, rel=1e-12)


def test_hand_example_no_pull_in_the_wall_frame():
    """2-D joint port with J = [[1, 1], [0, 1]] (ẋ = J q̇), wall force f_wall = (0, 1) N:
    τ_ref = Jᵀ f_wall = (0, 1) N·m, g = J⁻¹ f_wall = (-1, 1). v = q̇ = (-1, 0) rad/s,
    τ_max = (2, 2) N·m, demand 1 J, default fallback mass 2e-3 kg·m² (not binding here).

    f_ref·v = 0: no stage 1. Stage 2, u = v - (g·v/gᵀg) g = (-0.5, -0.5): ratio test
    (2 - 0)/0.5 = 4 on axis 0, (2 - 1)/0.5 = 2 on axis 1, so α = 2, c = (1, 2), g·c = 1
    (unchanged), Ts·2·0.5 = 2e-4 J. Axis 1 saturated, u = v_F - proj = 0: stage 3 drops
    g·x = 0, u = (-1, 0): box (2 - 1)/1 = 1, slack (g·c - 0)/(g·u) = 1/1 = 1, so α = 1,
    c = (2, 2), g·c = 0, another 2e-4 J. Total 4e-4 J, the LP optimum (max c_0 with
    c_0 <= c_1 <= 2), and the Cartesian force J⁻ᵀc = (2, 0) has no component against f_wall.
    prioritized-box (no pull in joint space only) moves along (v_0, 0): c = (2, 1), the same
    4e-4 J, but J⁻ᵀc = (2, -1) pulls the operator into the wall.
    """
    jac = np.array([[1.0, 1.0], [0.0, 1.0]])
    f_wall = np.array([0.0, 1.0])
    f = jac.T @ f_wall
    g = np.linalg.solve(jac, f_wall)
    np.testing.assert_allclose(g, [-1.0, 1.0])
    v, m = np.array([-1.0, 0.0]), np.array([2.0, 2.0])
    r = pc_with(g, None).dissipate(f, v, -1.0, m)
    np.testing.assert_allclose(r.f_cmd, [2.0, 2.0], rtol=0, atol=1e-12)
    assert r.dissipated == pytest.approx(4e-4, rel=1e-12)
    cart = np.linalg.solve(jac.T, r.f_cmd)
    assert float(f_wall @ cart) >= -1e-12
    q = pc_with(g, None, name="qp").dissipate(f, v, -1.0, m)
    assert q.dissipated == pytest.approx(4e-4, rel=1e-9)
    b = make_controller("prioritized-box", ts=TS).dissipate(f, v, -1.0, m)
    np.testing.assert_allclose(b.f_cmd, [2.0, 1.0], rtol=0, atol=1e-12)
    assert float(f_wall @ np.linalg.solve(jac.T, b.f_cmd)) == pytest.approx(-1.0)


def test_hand_example_no_reversal_damper_bound_from_the_inertia():
    """1-D, f_ref = 0, v = 1 rad/s, τ_max = 100 N·m, demand 1 J, inertia 4e-3 kg·m²:
    α <= m/Ts = 4e-3/2e-4 = 20 N·m·s/rad, so τ = -20 N·m and Ts·20·1 = 4e-3 J; one tick of it
    on the inertia alone takes v to 1 - Ts·20/4e-3 = 0 rad/s (the bound: stopped, not
    reversed; Colgate's 2m/Ts = 40 would take it to -1 rad/s, the sign flip every tick a PC at
    that cap chatters with). With a 2x2 inertia [[4, 2], [2, 4]]e-3 and v = (1, 0) the damper
    along e_0 feels m = 1/(M⁻¹)_00 = 3e-3 (not M_00 = 4e-3): α = 3e-3/Ts = 15, 3e-3 J."""
    r = pc_with(None, 4e-3).dissipate(np.zeros(1), np.ones(1), -1.0, np.array([100.0]))
    assert r.f_cmd[0] == pytest.approx(-20.0, rel=1e-12)
    assert r.dissipated == pytest.approx(4e-3, rel=1e-12)
    assert 1.0 + TS * r.f_cmd[0] / 4e-3 == pytest.approx(0.0, abs=1e-12)
    inertia = np.array([[4e-3, 2e-3], [2e-3, 4e-3]])
    r = pc_with(None, inertia).dissipate(np.zeros(2), np.array([1.0, 0.0]), -1.0, np.full(2, 1e3))
    np.testing.assert_allclose(r.f_cmd, [-15.0, 0.0], rtol=1e-12, atol=1e-9)
    assert r.dissipated == pytest.approx(3e-3, rel=1e-12)


def test_hand_example_the_reservoir_drains_over_the_horizon():
    """1-D, f_ref = 1 N·m, v = 1 rad/s held (the wall pushes the handle out: 1 W of outflow),
    a large box and inertia, E_0 = 1e-3 J, horizon 2e-3 s (N = 10 ticks). The demand
    Ts·f·v - E/N = 2e-4 - 1e-4 makes Ts·c·v = E/N: the energy falls by exactly a tenth per tick
    and the command c_k = E_k/(N·Ts·v) = 0.5·0.9^k N·m fades over ten-odd ticks; its largest
    step is the first one, 0.5 N·m. Without a horizon the command stays at 1 N·m for six ticks
    (nothing held on the first; E: 1e-3 → 0), then drops to 0 in one tick: a step of the whole
    force."""
    f, v, m = np.ones(1), np.ones(1), np.array([1e3])
    pc = make_controller(NAME, ts=TS)
    pc.set_geometry(None, 1.0)
    plain = make_controller(NAME, ts=TS, horizon=None)
    plain.set_geometry(None, 1.0)
    pc.reset(1e-3)
    plain.reset(1e-3)
    cmds, plain_cmds, energies = [], [], []
    for _ in range(30):
        r = pc.step(f, v, m)
        cmds.append(float(r.f_cmd[0]))
        energies.append(r.energy)
        plain_cmds.append(float(plain.step(f, v, m).f_cmd[0]))
    e = np.array(energies)
    np.testing.assert_allclose(e[1:] / e[:-1], 0.9, rtol=1e-9)
    np.testing.assert_allclose(cmds, 0.5 * 0.9 ** np.arange(30), rtol=1e-9)
    assert max(abs(np.diff([1.0, *cmds]))) == pytest.approx(0.5, rel=1e-9)
    np.testing.assert_allclose(plain_cmds[:6], 1.0, rtol=1e-12)
    assert plain_cmds[6] == pytest.approx(0.0, abs=1e-9)  # the whole force in one tick


@given(
    e=st.floats(-1.0, 1.0),
    fv=st.floats(-10.0, 10.0),
    horizon=st.floats(TS, 1.0),
)
def test_demand_is_the_horizons_and_never_below_the_plain_one(e, fv, horizon):
    """demand_energy: -D with D = Ts·max(0, f·v) - E·Ts/H (E > 0) or - E (E <= 0). It never asks
    for less than the plain -E once E < 0, asks for nothing while the predicted outflow stays
    within E·Ts/H, and is the plain energy for horizon=None and for every other PC."""
    f, v = np.array([fv, 0.0, 0.0]), np.array([1.0, 0.0, 0.0])
    pc = make_controller(NAME, ts=TS, horizon=horizon)
    out = max(0.0, TS * fv)
    expect = (e * TS / horizon if e > 0.0 else e) - out
    # e·(Ts/H) against (e·Ts)/H: rounding only (and a floor for subnormal energies, whose
    # products keep few significant bits)
    tol = 1e-15 * (abs(e) + out) + 1e-300
    assert pc.demand_energy(e, f, v) == pytest.approx(expect, rel=1e-12, abs=tol)
    if e < 0.0:
        assert pc.demand_energy(e, f, v) <= e
    if e > 0.0 and out <= e * TS / horizon:
        assert pc.demand_energy(e, f, v) >= 0.0
    assert make_controller(NAME, ts=TS, horizon=None).demand_energy(e, f, v) == e
    assert make_controller("prioritized-box", ts=TS).demand_energy(e, f, v) == e


@pytest.mark.parametrize("bad", [0.0, 1e-5, -1.0, float("nan"), float("inf"), True, "2e-3"])
def test_horizon_is_checked(bad):
    with pytest.raises(ValueError, match="horizon must be a finite number of seconds >= ts"):
        make_controller(NAME, ts=TS, horizon=bad)


# ---------------------------------------------------------------- the hook itself
def test_uses_geometry_flags():
    for name in BUILTIN:
        pc = make_controller(name)
        assert pc.uses_geometry is (name == NAME), name
    assert make_controller("qp", geometry=True).uses_geometry is True
    assert PassivityController.uses_geometry is False
    with pytest.raises(ValueError, match="geometry must be True or False"):
        make_controller("qp", geometry="yes")


def test_set_geometry_copies_into_kept_buffers_and_keeps_the_inertia_when_omitted():
    pc = make_controller(NAME)
    g = np.array([1.0, 2.0, 3.0])
    inertia = np.diag([1e-3, 2e-3, 3e-3])
    pc.set_geometry(g, inertia)
    buf_g, buf_m = pc._pull, pc._inertia
    assert buf_g is not g and buf_m is not inertia  # copies: the caller may reuse its arrays
    g[:] = [4.0, 5.0, 6.0]
    inertia[0, 0] = 5e-3
    np.testing.assert_array_equal(pc._pull, [1.0, 2.0, 3.0])
    pc.set_geometry(g, inertia)
    assert pc._pull is buf_g and pc._inertia is buf_m  # same buffers, new values
    np.testing.assert_array_equal(pc._pull, g)
    assert pc._w00 == pytest.approx(1.0 / 5e-3)
    pc.set_geometry(np.array([0.0, 0.0, 1.0]))  # inertia omitted: kept
    assert pc._inertia is buf_m
    pc.set_geometry(None, None)  # both cleared: g = f_ref, fallback mass
    assert pc._pull is None and pc._inertia is None and pc._w00 == pytest.approx(1.0 / pc.mass)


def test_step_reads_the_geometry_as_dissipate_does():
    """step() with the geometry set equals the observer, then the horizon's demand
    (demand_energy), then dissipate()."""
    rng = np.random.default_rng(5)
    for n in (2, 3, 4):
        pc, ref = make_controller(NAME, ts=TS), make_controller(NAME, ts=TS)
        held = np.zeros(n)
        energy = 0.0
        for _ in range(100):
            f, v, m = rng.normal(size=n), rng.normal(size=n), rng.uniform(1, 2, n)
            f = np.clip(f, -m, m)
            a = rng.normal(size=(n, n))
            g, inertia = rng.normal(size=n), 1e-3 * (a @ a.T + np.eye(n))
            pc.set_geometry(g, inertia)
            ref.set_geometry(g, inertia)
            r = pc.step(f, v, m)
            energy -= TS * float(held @ v)
            expect = ref.dissipate(f, v, ref.demand_energy(energy, f, v), m)
            np.testing.assert_allclose(r.f_cmd, expect.f_cmd, rtol=0, atol=1e-12)
            assert r.energy == pytest.approx(energy, rel=1e-12, abs=1e-15)
            energy = r.energy
            held = r.f_cmd.copy()


def test_geometry_survives_pickling():
    pc = pc_with(np.array([0.0, 1.0, 1.0]), np.diag([1e-3, 2e-3, 3e-3]))
    twin = pickle.loads(pickle.dumps(pc))
    f, v, m = np.array([1.0, 1.0, 0.5]), np.array([0.3, -2.0, 0.1]), np.full(3, 2.0)
    a, b = pc.dissipate(f, v, -1e-2, m), twin.dissipate(f, v, -1e-2, m)
    np.testing.assert_array_equal(a.f_cmd, b.f_cmd)


@pytest.mark.parametrize(
    ("pull_dir", "inertia", "match"),
    [
        (np.array([0.0, np.nan, 1.0]), None, r"pull_dir\[1\] = nan"),
        (np.zeros((3, 1)), None, "pull_dir must be a non-empty 1-D"),
        (None, -1e-3, "inertia must be a finite scalar > 0"),
        (None, np.ones((3, 2)), r"square \(n, n\)"),
        (None, np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]), "symmetric"),
        (None, -np.eye(3), "positive definite"),
        (None, np.diag([1.0, 1.0, 0.0]), "positive definite"),
        (None, -np.eye(4), "positive definite"),
        (None, np.full((3, 3), np.inf), "finite"),
    ],
)
def test_bad_geometry_names_the_value(pull_dir, inertia, match):
    pc = make_controller(NAME)
    with pytest.raises(ValueError, match=match):
        pc.set_geometry(pull_dir, inertia)


def test_bad_pull_dir_is_refused_also_on_the_buffer_path():
    pc = make_controller(NAME)
    pc.set_geometry(np.ones(3))
    with pytest.raises(ValueError, match=r"pull_dir\[2\] = inf"):
        pc.set_geometry(np.array([1.0, 1.0, np.inf]))


@pytest.mark.parametrize("name", [NAME, "qp"])
def test_geometry_of_another_dimension_is_refused_at_use(name):
    pc = make_controller(name)
    pc.set_geometry(np.ones(2), None)
    args = (np.ones(3), np.ones(3), -1.0, np.full(3, 2.0))
    with pytest.raises(ValueError, match="pull_dir has 2 entries but the port has n = 3"):
        pc.dissipate(*args)
    if name == NAME:
        pc.set_geometry(None, np.eye(2))
        with pytest.raises(ValueError, match="inertia is 2x2 but the port has n = 3"):
            pc.dissipate(*args)


def test_bench_scores_the_geometry_pc_against_qp_with_the_same_pull_direction():
    from haptic_gym.bench import bench_controllers

    table = bench_controllers(n_ticks=40, qp_ticks=5)
    assert "| share of qp |" in table and "| ticks pulling along g |" in table
    lines = table.splitlines()
    head = next(line for line in lines if line.startswith("| controller |"))
    row = next(line for line in lines if line.startswith(f"| {NAME} (g, M) |"))
    cells = dict(
        zip(
            (x.strip() for x in head.strip("|").split("|")),
            (x.strip() for x in row.strip("|").split("|")),
            strict=True,
        )
    )  # by column name: the table gained a column (ns/step compiled)
    # never outside the box, never pulls along g
    assert cells["ticks outside box"] == "0.0%" and cells["ticks pulling along g"] == "0.0%"
    assert 0.0 < float(cells["share of qp"]) <= 1.0 + 1e-9  # never above qp on the same problem
    assert cells["ns/step compiled"] != "n/a" or not kernels.AVAILABLE  # it has a kernel now
    assert any(line.startswith("| qp-geometry (g) |") for line in table.splitlines())
