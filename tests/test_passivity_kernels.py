"""The compiled PC kernels compute what the Python controllers compute.

Every built-in PC's kernel is held to its Python ``dissipate`` on thousands of random and
edge-case ticks, and ``pc_step`` to the Python ``step`` over whole sequences (both observer
forms, with and without ``dx``/``f_held``), to 1e-12 relative with a 1e-15 absolute floor.
Without numba the kernels run as plain Python and the same checks still hold; the tests that
are about the compiled code itself skip.
"""

import copy
import zlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from pc_strategies import ticks

from haptic_gym.passivity import (
    BUILTIN,
    PassivityController,
    PrioritizedBox,
    make_controller,
)
from haptic_gym.passivity import kernels as K

needs_numba = pytest.mark.skipif(
    not K.AVAILABLE,
    reason="numba is not installed (a dependency of haptic-gym): no compiled kernels to test",
)

REL = 1e-12
ABS = 1e-15

# Constructions that exercise every parameter a kernel takes (ts, mass/cap, observer form).
CONFIGS = [
    {},
    {"ts": 1e-3},
    {"observer": "power"},
]
EXTRA = {
    "tdpa-sample-time": [{"mass": 0.5, "ts": 1e-3}, {"mass": 1e-6}],
    "prioritized-box-sampled": [{"mass": 0.5, "ts": 1e-3}, {"mass": 1e-6}],
}


#: Built-in PCs that have no kernel yet and run through the Python tick (this list must stay
#: empty: every built-in PC has a kernel form, the geometry PCs included).
NO_KERNEL_YET = ()
KERNEL_PCS = tuple(n for n in BUILTIN if n not in NO_KERNEL_YET)


def _seed(name: str, kw: dict, *extra: str) -> int:
    """A seed from the case's name and options, the same in every process (``hash`` of a
    string is salted per process, which drew other ticks on every run)."""
    return zlib.crc32(repr((name, sorted(kw.items()), *extra)).encode())


def _controllers():
    for name in KERNEL_PCS:
        for kw in CONFIGS + EXTRA.get(name, []):
            yield pytest.param(name, kw, id=f"{name}-{'-'.join(f'{k}={v}' for k, v in kw.items())}")


def _assert_matches(out, res, f_ref, f_max, what):
    """``out`` (kernel) equals the Dissipation ``res`` (Python) to REL relative, ABS floor.

    No allowance for ill-conditioned problems: every kernel does its Python PC's arithmetic in
    the same order (``qp`` sums its dot products left to right in both forms, ``qp._dot``), so
    the two agree to the last bit; REL only keeps the comparison a tolerance.
    """
    c = res.f_cmd
    scale_c = max(np.max(np.abs(c)), np.max(np.abs(f_ref)), np.max(np.abs(f_max)))
    ref = [*c, res.energy, res.dissipated, res.alpha, res.alpha_o]
    scales = [scale_c] * 3 + [
        abs(res.energy),
        max(abs(res.dissipated), abs(res.energy)),
        abs(res.alpha),
        abs(res.alpha_o),
    ]
    names = ["f_cmd[0]", "f_cmd[1]", "f_cmd[2]", "energy", "dissipated", "alpha", "alpha_o"]
    for k, p, s, n in zip(out[:7], ref, scales, names, strict=True):
        assert abs(k - p) <= REL * s + ABS, f"{what}: {n} kernel {k!r} != python {p!r}"


def _edge_tick(rng):
    """One tick (f_ref, v, energy, f_max) drawn to hit the branches' edges often."""
    m = rng.choice(
        [
            rng.uniform(0.1, 100.0, 3),
            np.full(3, rng.uniform(0.1, 100.0)),
            10.0 ** rng.uniform(-6, 6, 3),
        ]
    )
    u = rng.uniform(-1.0, 1.0, 3)
    kind = rng.integers(8)
    if kind == 0:
        f = np.zeros(3)
    elif kind == 1:  # at the box on some axes
        f = np.where(rng.random(3) < 0.6, np.sign(u) * m, u * m)
    elif kind == 2:
        f = u * 1e-16
    elif kind == 3:  # outside the box
        f = 3.0 * u * m
    elif kind == 4:  # one axis only
        f = np.zeros(3)
        f[rng.integers(3)] = u[0] * m[0]
    else:
        f = u * m
    kind = rng.integers(9)
    w = rng.uniform(-10.0, 10.0, 3)
    fn = f / np.linalg.norm(f) if f @ f > 0 else np.array([1.0, 0.0, 0.0])
    if kind == 0:
        v = np.zeros(3)
    elif kind == 1:
        v = np.where(rng.random(3) < 0.5, 0.0, w)
    elif kind == 2:
        v = w * 10.0 ** rng.uniform(-16, -13)
    elif kind == 3:  # along f_ref, either way
        v = rng.uniform(-10.0, 10.0) * fn
    elif kind == 4:  # orthogonal to f_ref
        v = w - (w @ fn) * fn
    elif kind == 5:
        v = w * 1e3
    else:
        v = w
    kind = rng.integers(6)
    if kind == 0:
        e = 0.0
    elif kind == 1:
        e = 10.0 ** rng.uniform(-12, 0)
    elif kind == 2:
        e = -1e-300
    else:
        e = -(10.0 ** rng.uniform(-12, 1))
    return f, v, e, m


@pytest.mark.parametrize(("name", "kw"), list(_controllers()))
def test_dissipate_kernel_matches_python_on_edge_ticks(name, kw):
    pc = make_controller(name, **kw)
    pc_id, params, _ = K.kernel_spec(pc)
    rng = np.random.default_rng(_seed(name, kw))
    out = np.full(K.OUT_SIZE, np.nan)
    for i in range(3000 if name != "qp" else 1500):
        f, v, e, m = _edge_tick(rng)
        res = pc.dissipate(f, v, e, m)
        assert K.pc_dissipate(pc_id, params, f, v, e, m, out) == K.OK
        what = f"{name} {kw} tick {i}: f={f!r} v={v!r} e={e!r} m={m!r}"
        _assert_matches(out, res, f, m, what)


@pytest.mark.parametrize("name", KERNEL_PCS)
@given(tick=st.one_of(ticks(n=3), ticks(n=3, feasible=False)))
def test_dissipate_kernel_matches_python_property(name, tick):
    f, v, e, m = tick
    pc = make_controller(name)
    pc_id, params, _ = K.kernel_spec(pc)
    out = np.full(K.OUT_SIZE, np.nan)
    assert K.pc_dissipate(pc_id, params, f, v, e, m, out) == K.OK
    res = pc.dissipate(f, v, e, m)
    _assert_matches(out, res, f, m, name)


def _sequence(rng, n):
    """A contact-like sequence of (f_ref, v, f_max, dx, f_held): smooth, with sign changes."""
    m = rng.uniform(0.5, 5.0, 3)
    t = np.arange(n)
    ph = rng.uniform(0, 2 * np.pi, (2, 3))
    fr = rng.uniform(0.002, 0.02, (2, 3))
    v = 0.2 * np.sin(fr[1] * t[:, None] + ph[1]) + 0.02 * rng.standard_normal((n, 3))
    # mostly along v (the port delivers energy: demand), leaving the box now and then
    f_ref = m * (0.4 * np.sin(fr[0] * t[:, None] + ph[0]) + 4.0 * v)
    v[rng.random(n) < 0.05] = 0.0
    f_ref[rng.random(n) < 0.05] = 0.0
    dx = v * 2e-4 * (1.0 + 0.1 * rng.standard_normal((n, 3)))
    f_held = f_ref * rng.uniform(0.8, 1.0, (n, 1))
    return f_ref, v, m, dx, f_held


@pytest.mark.parametrize("use_dx", [False, True], ids=["no-dx", "dx"])
@pytest.mark.parametrize("use_held", [False, True], ids=["held-last", "held-given"])
@pytest.mark.parametrize("observer", ["displacement", "power"])
@pytest.mark.parametrize("name", KERNEL_PCS)
def test_step_sequences_match_python(name, observer, use_held, use_dx):
    rng = np.random.default_rng(7 + 3 * KERNEL_PCS.index(name) + 2 * use_held + use_dx)
    pc = make_controller(name, observer=observer)
    pc.reset(-1e-3)  # start in demand, so the PC acts from the first tick
    pc_id, params, state = K.kernel_spec(pc, dx_from_v=not use_dx)
    out = np.full(K.OUT_SIZE, np.nan)
    n = 1000
    f_ref, v, m, dx, f_held = _sequence(rng, n)
    acted = 0
    for k in range(n):
        d = dx[k] if use_dx else None
        h = f_held[k] if use_held else None
        res = pc.step(f_ref[k], v[k], m, d, h)
        st_ = K.pc_step(
            pc_id,
            params,
            state,
            f_ref[k],
            v[k],
            m,
            dx[k],  # ignored under dx_from_v
            state[1:4] if h is None else h,  # the last command: Python's f_held=None
            out,
        )
        assert st_ == K.OK
        what = f"{name}/{observer} tick {k}"
        _assert_matches(out, res, f_ref[k], m, what)
        e = pc.energy
        assert abs(state[0] - e) <= REL * max(abs(e), abs(res.energy)) + ABS, what
        np.testing.assert_allclose(state[1:4], res.f_cmd, rtol=REL, atol=1e-12 * np.max(m))
        acted += res.dissipated > 0.0
    if name != "none":
        assert acted > 10, f"{name}/{observer}: the sequence never made the PC act"


@pytest.mark.parametrize("observer", ["displacement", "power"])
@pytest.mark.parametrize("name", KERNEL_PCS)
def test_kernel_spec_and_write_back_hand_over_mid_episode(name, observer):
    """Python ticks, then compiled ticks from kernel_spec's state, then Python again after
    write_back: the same as Python all along."""
    rng = np.random.default_rng(11 + KERNEL_PCS.index(name))
    f_ref, v, m, _, _ = _sequence(rng, 300)
    ref = make_controller(name, observer=observer)
    pc = make_controller(name, observer=observer)
    for p in (ref, pc):
        p.reset(-5e-4)
    out = np.zeros(K.OUT_SIZE)
    for k in range(300):
        r = ref.step(f_ref[k], v[k], m)
        if k < 100 or k >= 200:
            pc.step(f_ref[k], v[k], m)
            continue
        if k == 100:
            pc_id, params, state = K.kernel_spec(pc, dx_from_v=True)
        assert K.pc_step(pc_id, params, state, f_ref[k], v[k], m, v[k], state[1:4], out) == K.OK
        if k == 199:
            K.write_back(pc, state, out)
            _assert_matches(out, pc._res, f_ref[k], m, "write_back's Dissipation")
            _assert_matches(out, r, f_ref[k], m, f"{name} at hand-back")
    assert abs(pc.energy - ref.energy) <= REL * abs(ref.energy) + ABS
    np.testing.assert_allclose(pc._res.f_cmd, ref._res.f_cmd, rtol=1e-10, atol=1e-13)


def test_observer_work_kernel_matches_energy_observer():
    rng = np.random.default_rng(3)
    for form in ("power", "displacement"):
        pc = make_controller("none", observer=form, ts=5e-4)
        measured = K.kernel_spec(pc)[1]
        from_v = K.kernel_spec(pc, dx_from_v=True)[1]
        for _ in range(500):
            f, v, dx, h = rng.standard_normal((4, 3)) * 10.0 ** rng.uniform(-3, 3, (4, 1))
            pairs = [
                (K.observer_work(measured, f, v, dx, h), pc.observer.work(f, v, dx, h)),
                (K.observer_work(from_v, f, v, dx, h), pc.observer.work(f, v, None, h)),
            ]
            scale = np.max(np.abs(np.r_[f, v, dx, h])) ** 2
            for k, p in pairs:
                assert abs(k - p) <= 1e-14 * scale + ABS


def test_kernel_spec_maps_every_builtin_and_its_parameters():
    assert sorted(K.PC_IDS) == sorted(KERNEL_PCS)
    assert sorted(K.PC_IDS.values()) == list(range(len(KERNEL_PCS)))
    assert NO_KERNEL_YET == ()
    for name in KERNEL_PCS:
        pc = make_controller(name, ts=1e-3, observer="power")
        pc_id, params, state = K.kernel_spec(pc)
        assert pc_id == K.PC_IDS[name]
        assert params.shape == (K.PARAMS_SIZE,) and state.shape == (K.STATE_SIZE,)
        assert params[0] == 1e-3 and params[1] == 1.0 and params[3] == 0.0
    pbs = make_controller("prioritized-box-sampled", mass=0.3, ts=1e-3)
    assert K.kernel_spec(pbs)[1][2] == pytest.approx(2 * 0.3 / 1e-3, rel=1e-15)
    assert K.kernel_spec(make_controller("prioritized-box"))[1][2] == np.inf
    assert K.kernel_spec(make_controller("prioritized"))[1][1] == 0.0
    for name in KERNEL_PCS:  # the closed forms read no geometry: their slots stay empty
        if K.PC_IDS[name] not in K.GEOMETRY_IDS:
            assert not K.kernel_spec(make_controller(name))[1][K.P_PULL : K.P_DRAIN].any()


def test_kernel_spec_carries_the_horizons_drain_for_any_pc():
    """The horizon's drain Ts/H travels in params[P_DRAIN] (0.0 for horizon=None); the compiled
    step applies the horizon's demand (PassivityController.demand_energy) whatever the PC, so a
    drain set on another PC runs compiled and decides what its Python general path decides."""
    pas = make_controller("prioritized-active-set", ts=2e-4, horizon=1e-3)
    assert K.kernel_spec(pas)[1][K.P_DRAIN] == pytest.approx(0.2, rel=1e-15)
    plain = make_controller("prioritized-active-set", horizon=None)
    assert K.kernel_spec(plain)[1][K.P_DRAIN] == 0.0
    rng = np.random.default_rng(7)
    for name in KERNEL_PCS:
        fast, ref = make_controller(name), make_controller(name)
        fast._drain = ref._drain = 0.1
        assert K.kernel_spec(fast) is not None, name
        for _ in range(50):
            f, v = rng.normal(size=3), rng.normal(size=3)
            m = np.abs(f) + rng.uniform(0.1, 2.0, size=3)
            a = fast.step(f, v, m).copy()
            b = ref._step_general(f, v, m, None, None).copy()
            np.testing.assert_allclose(a.f_cmd, b.f_cmd, rtol=1e-12, atol=1e-15, err_msg=name)
            assert a.energy == pytest.approx(b.energy, rel=1e-12, abs=1e-15), name
            assert a.dissipated == pytest.approx(b.dissipated, rel=1e-12, abs=1e-15), name


def test_kernel_spec_carries_the_geometry_the_pc_holds():
    pas = make_controller("prioritized-active-set", mass=0.25)
    params = K.kernel_spec(pas)[1]
    assert params[K.P_PULL] == 0.0  # no pull direction: g = f_ref
    np.testing.assert_array_equal(
        params[K.P_MINV : K.P_DRAIN], [4.0, 0.0, 0.0, 4.0, 0.0, 4.0]
    )  # 1/mass
    g = np.array([1.0, -2.0, 0.5])
    inertia = np.array([[4.0, 2.0, 0.0], [2.0, 4.0, 1.0], [0.0, 1.0, 3.0]]) * 1e-3
    pas.set_geometry(g, inertia)
    params = K.kernel_spec(pas)[1]
    assert params[K.P_PULL] == 1.0
    np.testing.assert_array_equal(params[K.P_G : K.P_G + 3], g)
    w00, w01, w02, w11, w12, w22 = params[K.P_MINV : K.P_DRAIN]
    w = np.array([[w00, w01, w02], [w01, w11, w12], [w02, w12, w22]])
    np.testing.assert_allclose(w, np.linalg.inv(inertia), rtol=1e-12)
    pas.set_geometry(np.array([1.0, 2.0]))  # 2-D: its _k3 refuses it, so there is no kernel
    assert K.kernel_spec(pas) is None
    pas.set_geometry(None, np.eye(2))
    assert K.kernel_spec(pas) is None
    for geometry in (True, False):  # a pull direction set by hand is used either way
        qp = make_controller("qp", geometry=geometry)
        assert K.kernel_spec(qp)[1][K.P_PULL] == 0.0
        qp.set_geometry(np.array([0.0, 0.0, 2.0]), np.eye(3))
        params = K.kernel_spec(qp)[1]
        assert params[K.P_PULL] == 1.0 and params[K.P_G + 2] == 2.0
        assert not params[K.P_MINV : K.P_DRAIN].any()  # qp ignores the inertia


def test_kernel_spec_refuses_plug_ins_and_subclasses():
    class Stiffer(PrioritizedBox):  # a plug-in built on a built-in: may change the arithmetic
        name = "stiffer"

        def _kn(self, f, v, e, m):
            c, d, a, ao = super()._kn(f, v, e, m)
            return 0.5 * c, d, a, ao

    class Own(PassivityController):
        name = "own"

        def _kn(self, f, v, e, m):
            return f.copy(), 0.0, 0.0, 0.0

    assert K.kernel_spec(Stiffer()) is None
    assert K.kernel_spec(Own()) is None
    assert K.kernel_spec(object()) is None
    pc = make_controller("tdpa")
    pc.ts = 1e-3  # the PC's and the observer's sample times disagree: not the kernel's model
    assert K.kernel_spec(pc) is None


def test_kernel_spec_takes_a_copy_of_the_state():
    pc = make_controller("prioritized-box")
    pc.reset(-2e-3)
    pc.step(np.array([1.0, 0.5, 0.0]), np.array([0.1, 0.0, 0.0]), np.full(3, 5.0))
    _, _, state = K.kernel_spec(pc)
    assert state[0] == pc.energy
    np.testing.assert_array_equal(state[1:4], pc._res.f_cmd)
    state[0] = 123.0
    assert pc.energy != 123.0


@pytest.mark.parametrize(
    ("f", "v", "m"),
    [
        ([np.nan, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 1.0, 1.0]),
        ([0.0, 0.0, 0.0], [0.0, np.inf, 0.0], [1.0, 1.0, 1.0]),
        ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 0.0, 1.0]),
        ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, np.inf, 1.0]),
        ([1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, -1.0, 1.0]),
    ],
)
def test_bad_input_is_reported_and_leaves_the_state_alone(f, v, m):
    f, v, m = (np.array(x, dtype=float) for x in (f, v, m))
    pc = make_controller("prioritized-box")
    pc.reset(-1.0)
    with pytest.raises(ValueError):
        copy.deepcopy(pc).step(f, v, m)
    with pytest.raises(ValueError):
        pc.dissipate(f, v, -1.0, m)
    pc_id, params, state = K.kernel_spec(pc, dx_from_v=True)
    before = state.copy()
    out = np.arange(7.0)
    assert K.pc_step(pc_id, params, state, f, v, m, v, state[1:4], out) == K.BAD_INPUT
    np.testing.assert_array_equal(state, before)
    np.testing.assert_array_equal(out, np.arange(7.0))
    assert K.pc_dissipate(pc_id, params, f, v, -1.0, m, out) == K.BAD_INPUT


@needs_numba
def test_pc_step_runs_inside_a_compiled_loop():
    """The tick kernel's use: pc_step called from njit code, no Python between ticks."""
    import numba

    @numba.njit
    def run(pc_id, params, state, f_ref, v, m, dx, outs):
        for k in range(f_ref.shape[0]):
            if K.pc_step(pc_id, params, state, f_ref[k], v[k], m, dx[k], state[1:4], outs[k]):
                return k
        return -1

    rng = np.random.default_rng(5)
    f_ref, v, m, dx, _ = _sequence(rng, 1000)
    for name in ("prioritized-box", "qp"):
        pc = make_controller(name)
        pc.reset(-1e-3)
        pc_id, params, state = K.kernel_spec(pc)
        outs = np.zeros((1000, K.OUT_SIZE))
        assert run(pc_id, params, state, f_ref, v, m, dx, outs) == -1
        for k in range(1000):
            res = pc.step(f_ref[k], v[k], m, dx[k])
            _assert_matches(outs[k], res, f_ref[k], m, f"{name} {k}")
        assert abs(state[0] - pc.energy) <= REL * abs(pc.energy) + ABS


@pytest.mark.parametrize("observer", ["displacement", "power"])
@pytest.mark.parametrize("name", KERNEL_PCS)
def test_pc_run_replays_python_step(name, observer):
    rng = np.random.default_rng(17 + KERNEL_PCS.index(name))
    f_ref, v, m, _, _ = _sequence(rng, 500)
    f_max = np.tile(m, (500, 1))
    f_max[250] = -1.0  # bad input stops the replay there
    pc = make_controller(name, observer=observer)
    pc.reset(-1e-3)
    pc_id, params, state = K.kernel_spec(pc)
    outs = np.zeros((500, K.OUT_SIZE))
    assert K.pc_run(pc_id, params, state, f_ref, v, f_max, outs) == 250
    for k in range(250):
        res = pc.step(f_ref[k], v[k], m)
        _assert_matches(outs[k], res, f_ref[k], m, f"{name}/{observer} {k}")
    assert abs(state[0] - pc.energy) <= REL * abs(pc.energy) + ABS
    np.testing.assert_array_equal(outs[250:], 0.0)


@needs_numba
def test_kernels_are_compiled_with_an_on_disk_cache():
    from numba.core.caching import FunctionCache

    for fn in (K.pc_step, K.pc_dissipate, K.pc_run, K.pc_run_geometry, K.observer_work):
        assert isinstance(fn._cache, FunctionCache), f"{fn.__name__} is not cache=True"
    pc_id, params, state = K.kernel_spec(make_controller("tdpa"))
    x = np.ones(3)
    K.pc_step(pc_id, params, state, x, x, x, x, x, np.zeros(K.OUT_SIZE))
    cache_dir = Path(K.pc_step._cache.cache_path)
    assert list(cache_dir.glob("kernels.pc_step-*.nbi")), f"no pc_step index in {cache_dir}"


# ---------------------------------------------------------------- the geometry PCs
GEOMETRY_PCS = [
    pytest.param("prioritized-active-set", {}, id="prioritized-active-set"),
    pytest.param(
        "prioritized-active-set",
        {"mass": 0.5, "ts": 1e-3, "observer": "power"},
        id="prioritized-active-set-mass=0.5-ts=1e-3-power",
    ),
    pytest.param("qp", {"geometry": True}, id="qp-geometry"),
    pytest.param("qp", {"geometry": True, "ts": 1e-3}, id="qp-geometry-ts=1e-3"),
]


def _spd(rng, scale):
    b = rng.standard_normal((3, 3))
    m = scale * (b @ b.T + rng.uniform(0.01, 1.0) * np.eye(3))
    return 0.5 * (m + m.T)


def _edge_geometry(rng, f):
    """A pull direction (or None: ``g = f_ref``) and an inertia (SPD 3×3, a scalar, or None:
    the PC's fallback) for one tick, drawn to hit the walk's branches."""
    kind = rng.integers(8)
    fn = f / np.linalg.norm(f) if f @ f > 0 else np.array([0.0, 0.0, 1.0])
    w = rng.standard_normal(3)
    if kind == 0:
        g = None
    elif kind in (1, 2):  # the joint-port wall geometry: g = J⁻¹ f_wall = (JᵀJ)⁻¹ f_ref
        jac = rng.standard_normal((3, 3)) + rng.uniform(0.2, 2.0) * np.eye(3)
        g = np.linalg.solve(jac.T @ jac, f) if f @ f > 0 else jac[:, 2].copy()
    elif kind == 3:  # anything, either sign against f
        g = w * 10.0 ** rng.uniform(-3, 3)
    elif kind == 4:  # against f: the reference already pulls
        g = -rng.uniform(0.1, 10.0) * fn + 0.1 * w
    elif kind == 5:  # no direction, or almost none
        g = w * rng.choice([0.0, 1e-16, 1e-14])
    elif kind == 6:  # one axis only
        g = np.zeros(3)
        g[rng.integers(3)] = w[0]
    else:  # orthogonal to f
        g = w - (w @ fn) * fn
    kind = rng.integers(4)
    if kind == 0:
        inertia = None
    elif kind == 1:
        inertia = float(10.0 ** rng.uniform(-4, 0))
    elif kind == 2:
        inertia = np.diag(10.0 ** rng.uniform(-4, 0, 3))
    else:
        inertia = _spd(rng, 10.0 ** rng.uniform(-4, -1))
    return g, inertia


@pytest.mark.parametrize(("name", "kw"), GEOMETRY_PCS)
def test_geometry_kernels_match_python_on_edge_ticks(name, kw):
    """Random pull directions and SPD inertias, handed over through the params' geometry slots
    (kernel_spec after set_geometry): the kernel decides what Python decides."""
    pc = make_controller(name, **kw)
    ref = make_controller(name, **kw)  # the same PC with g = f_ref: does g change anything?
    rng = np.random.default_rng(_seed(name, kw, "geometry"))
    out = np.full(K.OUT_SIZE, np.nan)
    changed = 0
    for i in range(3000 if name != "qp" else 1500):
        f, v, e, m = _edge_tick(rng)
        g, inertia = _edge_geometry(rng, f)
        pc.set_geometry(g, inertia)
        ref.set_geometry(None, inertia)
        pc_id, params, _ = K.kernel_spec(pc)
        res = pc.dissipate(f, v, e, m)
        assert K.pc_dissipate(pc_id, params, f, v, e, m, out) == K.OK
        what = f"{name} {kw} tick {i}: f={f!r} v={v!r} e={e!r} m={m!r} g={g!r} M={inertia!r}"
        _assert_matches(out, res, f, m, what)
        changed += not np.allclose(ref.dissipate(f, v, e, m).f_cmd, res.f_cmd, rtol=1e-9)
    assert changed > 50, f"{name}: the pull direction changed the command on {changed} ticks only"


def test_active_set_shortcuts_decide_as_the_plain_walk_at_any_pull_scale():
    """``_k3`` skips the one-free-axis projection in keep mode as rounding only; the kernel
    computes it. Pull directions with entries from 1e-170 to 1e170 (squares that underflow,
    overflow, or leave one entry alone above FREE_PULL_EPS) and demands that saturate two
    axes: the two decide alike."""
    pc = make_controller("prioritized-active-set")
    rng = np.random.default_rng(13)
    out = np.full(K.OUT_SIZE, np.nan)
    two_saturated = 0
    for i in range(3000):
        m = rng.uniform(0.5, 2.0, 3)
        f = rng.uniform(-1.0, 1.0, 3) * m
        v = rng.standard_normal(3) * 10.0 ** rng.uniform(-1, 1)
        e = -(10.0 ** rng.uniform(-3, 2))
        g = rng.standard_normal(3) * 10.0 ** rng.uniform(-170, 170, 3)
        g[rng.random(3) < 0.2] = 0.0
        pc.set_geometry(g, float(10.0 ** rng.uniform(-2, 1)))
        pc_id, params, _ = K.kernel_spec(pc)
        res = pc.dissipate(f, v, e, m)
        assert K.pc_dissipate(pc_id, params, f, v, e, m, out) == K.OK
        _assert_matches(out, res, f, m, f"tick {i}: f={f!r} v={v!r} e={e!r} m={m!r} g={g!r}")
        two_saturated += int(np.sum(np.abs(res.f_cmd) >= m)) >= 2
    assert two_saturated > 300, f"only {two_saturated} ticks reached one free axis"


@pytest.mark.parametrize("observer", ["displacement", "power"])
@pytest.mark.parametrize(
    ("name", "kw"), [("prioritized-active-set", {}), ("qp", {"geometry": True})]
)
def test_geometry_step_sequences_match_python(name, kw, observer):
    """As a loop drives them: the inertia once per run (every 100 ticks; geometry_into), the pull
    direction every tick (written into the params' slots, None now and then), pc_step against
    set_geometry + step; write_back then leaves the PC holding the last tick's g."""
    rng = np.random.default_rng(23 + (name == "qp") + 2 * (observer == "power"))
    pc = make_controller(name, observer=observer, **kw)
    pc.reset(-1e-3)
    pc_id, params, state = K.kernel_spec(pc)
    out = np.full(K.OUT_SIZE, np.nan)
    n = 1000 if name != "qp" else 400
    f_ref, v, m, dx, _ = _sequence(rng, n)
    jac = rng.standard_normal((3, 3)) + 1.5 * np.eye(3)
    jtj = jac.T @ jac
    acted = 0
    for k in range(n):
        if k % 100 == 0:
            pc.set_geometry(None, _spd(rng, 3e-3))
            assert K.geometry_into(pc, params)
        g = None if rng.random() < 0.2 else np.linalg.solve(jtj, f_ref[k] + 0.3 * v[k])
        if g is None:
            params[K.P_PULL] = 0.0
        else:
            params[K.P_PULL] = 1.0
            params[K.P_G : K.P_G + 3] = g
        pc.set_geometry(g)
        res = pc.step(f_ref[k], v[k], m, dx[k])
        assert K.pc_step(pc_id, params, state, f_ref[k], v[k], m, dx[k], state[1:4], out) == K.OK
        _assert_matches(out, res, f_ref[k], m, f"{name}/{observer} tick {k}")
        acted += res.dissipated > 0.0
    assert acted > 10
    other = make_controller(name, observer=observer, **kw)
    K.write_back(other, state, out, params)
    assert abs(other.energy - pc.energy) <= REL * abs(pc.energy) + ABS
    if g is None:
        assert other._pull is None
    else:
        np.testing.assert_allclose(other._pull, g, rtol=1e-15)


@pytest.mark.parametrize(
    ("name", "kw"), [("prioritized-active-set", {}), ("qp", {"geometry": True})]
)
def test_pc_run_geometry_replays_set_geometry_and_step(name, kw):
    rng = np.random.default_rng(31 + (name == "qp"))
    n = 300
    f_ref, v, m, _, _ = _sequence(rng, n)
    f_max = np.tile(m, (n, 1))
    pc = make_controller(name, **kw)
    pc.reset(-1e-3)
    pc_id, params, state = K.kernel_spec(pc)
    geom = np.zeros((n, K.GEOMETRY_SIZE))
    gs, ms = [], []
    row = params.copy()
    for k in range(n):
        g = None if k % 7 == 0 else rng.standard_normal(3)
        inertia = _spd(rng, 3e-3)
        gs.append(g)
        ms.append(inertia)
        pc.set_geometry(g, inertia)
        assert K.geometry_into(pc, row)
        geom[k] = row[K.P_PULL : K.P_DRAIN]
    outs = np.zeros((n, K.OUT_SIZE))
    assert K.pc_run_geometry(pc_id, params, state, f_ref, v, f_max, geom, outs) == -1
    pc.reset(-1e-3)
    acted = 0
    for k in range(n):
        pc.set_geometry(gs[k], ms[k])
        res = pc.step(f_ref[k], v[k], m)
        _assert_matches(outs[k], res, f_ref[k], m, f"{name} {k}")
        acted += res.dissipated > 0.0
    assert acted > 10
    assert abs(state[0] - pc.energy) <= REL * abs(pc.energy) + ABS
