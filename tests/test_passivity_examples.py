"""One hand-computed tick per controller (Ts = 0.2 ms); the arithmetic is in each docstring."""

import numpy as np
import pytest

from haptic_gym.passivity import make_controller

TS = 2e-4
F = np.array([0.0, 0.0, 10.0])  # wall pushing the operator out along +z, N
V = np.array([0.05, 0.0, 0.1])  # leaving the wall and sliding along x, m/s
E = -3e-4  # J: the demand is 1.5 W over one tick
M = np.full(3, 20.0)


def run(name, f=F, v=V, e=E, m=M, **kw):
    return make_controller(name, ts=TS, **kw).dissipate(f, v, e, m)


def test_none():
    """f_cmd = f_ref = (0, 0, 10); nothing dissipated, the demand stays."""
    r = run("none")
    np.testing.assert_array_equal(r.f_cmd, F)
    assert r.dissipated == 0.0 and r.residual == pytest.approx(3e-4)


def test_tdpa():
    """vᵀv = 0.0125; α = 3e-4 / (2e-4 · 0.0125) = 120; f_cmd = (0,0,10) - 120 (0.05,0,0.1)
    = (-6, 0, -2): all of the demand paid, the force now pulls (f_z < 0)."""
    r = run("tdpa")
    assert r.alpha == pytest.approx(120.0)
    np.testing.assert_allclose(r.f_cmd, [-6.0, 0.0, -2.0], atol=1e-12)
    assert r.dissipated == pytest.approx(3e-4)


def test_tdpa_sample_time():
    """mass 2e-3: α_max = 2 · 2e-3 / 2e-4 = 20 < 120; f_cmd = (0,0,10) - 20 (0.05,0,0.1)
    = (-1, 0, 8); dissipated Ts · 20 · 0.0125 = 5e-5 J, 2.5e-4 J left."""
    r = run("tdpa-sample-time", mass=2e-3)
    assert r.alpha == pytest.approx(20.0)
    np.testing.assert_allclose(r.f_cmd, [-1.0, 0.0, 8.0], atol=1e-12)
    assert r.dissipated == pytest.approx(5e-5) and r.residual == pytest.approx(2.5e-4)


def test_norm_limited():
    """f_max = (4, 4, 7), ‖f_max‖ = 9; v = (0.6, 0, 0.8), ‖v‖ = 1; f_ref = (0, 0, 5);
    E = -1e-2: α_req = 1e-2 / 2e-4 = 50 > α_MAX = 9/1 = 9. f_cmd = (0,0,5) - 9 v
    = (-5.4, 0, -2.2): ‖9 v‖ = 9 = ‖f_max‖ holds, |f_x| = 5.4 > 4 does not."""
    m = np.array([4.0, 4.0, 7.0])
    r = run("norm-limited", f=np.array([0.0, 0, 5]), v=np.array([0.6, 0, 0.8]), e=-1e-2, m=m)
    assert r.alpha == pytest.approx(9.0)
    np.testing.assert_allclose(r.f_cmd, [-5.4, 0.0, -2.2], atol=1e-12)
    assert r.dissipated == pytest.approx(2e-4 * 9.0)


def test_reference_direction():
    """fᵀf = 100, f·v = 1, vᵀFv = 1/100; α = 3e-4 / (2e-4 · 0.01) = 150;
    f_cmd = (1 - 150 · 0.01) f = -0.5 f = (0, 0, -5): the wall pulls the operator in."""
    r = run("reference-direction")
    assert r.alpha == pytest.approx(150.0)
    np.testing.assert_allclose(r.f_cmd, [0.0, 0.0, -5.0], atol=1e-12)
    assert r.dissipated == pytest.approx(3e-4)


@pytest.mark.parametrize("name", ["prioritized", "prioritized-box"])
def test_prioritized_moving_along_the_force(name):
    """Stage 1: α_MAX = fᵀf/|f·v| = 100 < 150, so f_cmd_h = 0 and Ts · 100 · 0.01 = 2e-4 J go;
    E_res = -1e-4 J. Stage 2: v_o = v - 0.01 f = (0.05, 0, 0), v_oᵀv_o = 0.0025,
    α_o = 1e-4 / (2e-4 · 0.0025) = 200 <= 20/0.05 = 400: f_cmd = -200 v_o = (-10, 0, 0)."""
    r = run(name)
    assert (r.alpha, r.alpha_o) == (pytest.approx(100.0), pytest.approx(200.0))
    np.testing.assert_allclose(r.f_cmd, [-10.0, 0.0, 0.0], atol=1e-12)
    assert r.dissipated == pytest.approx(3e-4)


def test_prioritized_box_sampled():
    """mass 2e-3: cap 2·2e-3/2e-4 = 20 on both stages. Stage 1: α = 20 (< 150, < 1/p = 100):
    f_cmd_h = (1 - 20·0.01) f = (0, 0, 8), Ts·20·0.01 = 4e-5 J. Stage 2: α_o = 20 (< 400):
    -20 v_o = (-1, 0, 0), Ts·20·0.0025 = 1e-5 J. f_cmd = (-1, 0, 8); 2.5e-4 J carried."""
    r = run("prioritized-box-sampled", mass=2e-3)
    assert (r.alpha, r.alpha_o) == (pytest.approx(20.0), pytest.approx(20.0))
    np.testing.assert_allclose(r.f_cmd, [-1.0, 0.0, 8.0], atol=1e-12)
    assert r.dissipated == pytest.approx(5e-5) and r.residual == pytest.approx(2.5e-4)


def test_prioritized_against_the_force_published_vs_box():
    """Pushing into the wall with carried demand: f = (0,0,10), v = (0,0,-0.1), E = -2e-4,
    f_max = (20, 20, 15). p = f·v/fᵀf = -0.01, vᵀFv = 0.01, α_req = 2e-4/(2e-4·0.01) = 100.
    Published: α_MAX = 100, f_cmd = (1 + 100·0.01) f = (0, 0, 20) > 15, out of the box.
    Box: α <= (15/10 - 1)/0.01 = 50, f_cmd = (0, 0, 15), 1e-4 J dissipated, 1e-4 J carried."""
    f, v, m = np.array([0.0, 0, 10]), np.array([0.0, 0, -0.1]), np.array([20.0, 20, 15])
    pub = run("prioritized", f=f, v=v, e=-2e-4, m=m)
    np.testing.assert_allclose(pub.f_cmd, [0, 0, 20.0], atol=1e-12)
    box = run("prioritized-box", f=f, v=v, e=-2e-4, m=m)
    assert box.alpha == pytest.approx(50.0)
    np.testing.assert_allclose(box.f_cmd, [0, 0, 15.0], atol=1e-12)
    assert box.dissipated == pytest.approx(1e-4) and box.residual == pytest.approx(1e-4)


def test_qp():
    """min ‖d‖² s.t. d·v <= -1.5 and f_z + d_z >= 0 (no pull). The unconstrained minimum
    d = -1.5 v/vᵀv = (-6, 0, -12) pulls; so d_z = -10 and 0.05 d_x - 1 = -1.5 gives d_x = -10:
    f_cmd = (-10, 0, 0), the same command as the prioritized PCs."""
    r = run("qp")
    np.testing.assert_allclose(r.f_cmd, [-10.0, 0.0, 0.0], atol=1e-6)
    assert r.dissipated == pytest.approx(3e-4, rel=1e-9)
