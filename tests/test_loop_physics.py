"""Physics of the haptic loop: sampled-data energy, the wall, the active wall with and w/o PC."""

from __future__ import annotations

import numpy as np
import pytest

from haptic_gym.envs.bench import drop_test
from haptic_gym.loop import DEFAULT_INTEGRATOR, DEFAULT_SUBSTEPS, TRACE_FIELDS, HapticLoop
from haptic_gym.passivity import make_controller
from haptic_gym.world.hand import HandImpedance
from haptic_gym.world.wall import Wall

#: Expected values come from simulated episodes: .ci/run repeats these on the other libm path.
pytestmark = pytest.mark.libm

WALL = -0.17
#: The hand target 60 mm below the wall: the hand (300 N/m) pushes with 18 N.
TARGET = (0.0, 0.0, WALL - 0.06)


def held_contact(controller: str, active: bool, seconds: float, **kw) -> dict:
    loop = HapticLoop(make_controller(controller, **kw), wall=Wall(height=WALL, active=active))
    loop.reset(position=(0.0, 0.0, WALL + 0.002), target=TARGET)
    n = int(seconds * 5000)
    loop.enable_trace(n)
    assert loop.run(n).ticks == n
    assert not loop.diverged, loop.diverged_reason
    return loop.trace


def window(tr: dict, t0: float, t1: float) -> np.ndarray:
    return (tr["t"] >= t0) & (tr["t"] < t1)


def test_default_physics_drop_rebound_is_converged() -> None:
    """Undamped wall, free device dropped on it: the torque held over each tick generates
    energy (rebound above the drop), and the default physics (RK4×1) rebounds as high as RK4
    refined 4×, while the first wave's Euler×2 stays well below (the integrator's own damping
    hid part of the zero-order-hold leak)."""
    assert (DEFAULT_INTEGRATOR, DEFAULT_SUBSTEPS) == ("RK4", 1)
    for drop in (0.005, 0.010, 0.020):
        default = drop_test(DEFAULT_SUBSTEPS, drop)
        refined = drop_test(4, drop, integrator="RK4")
        assert default > drop * 1.05
        assert default == pytest.approx(refined, rel=2e-3)
    euler = drop_test(2, 0.010, integrator="Euler")
    assert abs(euler - drop_test(4, 0.010, integrator="RK4")) > 0.02 * 0.010


def test_trace_has_every_field_and_observer_equals_true_energy() -> None:
    """Joint port, exact encoders: the displacement observer books exactly the true energy."""
    tr = held_contact("none", active=True, seconds=0.3)
    for name, width, _u, _d in TRACE_FIELDS:
        assert tr[name].shape == ((1500,) if width == 1 else (1500, width)), name
    assert np.allclose(tr["energy_obs"], tr["energy_true"], rtol=0, atol=1e-12)
    assert tr["energy_true"].min() < -1e-3  # the active wall did generate energy
    # applied = saturated commanded; rendered force = J^-T applied (x of FK matches the trace)
    assert np.allclose(tr["tau_applied"], np.clip(tr["tau_cmd"], -tr["tau_max"], tr["tau_max"]))
    assert np.all(np.abs(tr["tau_applied"]) <= tr["tau_max"] + 1e-12)
    # the time axis is 5 kHz
    assert np.allclose(np.diff(tr["t"]), 2e-4)


def test_power_observer_misses_the_sampled_data_energy() -> None:
    """The power form charges Ts f(k) v(k) and reads differently from the true energy."""
    tr = held_contact("none", active=False, seconds=0.5, observer="power")
    gap = np.max(np.abs(tr["energy_obs"] - tr["energy_true"]))
    assert gap > 1e-4, f"power-form observer matched the true energy to {gap:.3g} J"


def test_static_wall_force_balances_the_hand(record_property) -> None:
    """Passive wall, no PC: at rest, K·pen = rendered force = the hand's push (18 N)."""
    tr = held_contact("none", active=False, seconds=1.0)
    end = window(tr, 0.8, 1.0)
    pen = tr["penetration"][end].mean()
    k_pen = 20000.0 * pen
    f_rendered = tr["f_applied"][end, 2].mean()
    hand = 300.0 * (tr["x"][end, 2].mean() - TARGET[2])
    assert k_pen == pytest.approx(f_rendered, rel=1e-3)
    assert k_pen == pytest.approx(hand, rel=2e-3)
    assert 15.0 < k_pen < 19.0  # 18 N minus the hand spring's sag
    record_property("static_penetration_mm", pen * 1e3)


def test_passive_wall_without_controller_settles(record_property) -> None:
    tr = held_contact("none", active=False, seconds=1.0)
    pen = tr["penetration"]
    early = np.ptp(pen[window(tr, 0.0, 0.1)])
    late = np.ptp(pen[window(tr, 0.5, 1.0)])
    assert early > 1e-3  # the approach transient was real
    assert late < 1e-6, f"contact still oscillates by {late:.3g} m"
    assert tr["contact"][window(tr, 0.2, 1.0)].all()
    # A sampled wall need not be passive in general; here the wall damping keeps the
    # observer's energy positive all along (docs/env.md reports the value).
    e = tr["energy_obs"]
    record_property("passive_none_energy_obs_final_J", float(e[-1]))
    record_property("passive_none_energy_obs_min_J", float(e.min()))
    assert e.min() > -1e-6


def test_active_wall_without_controller_oscillation_grows() -> None:
    tr = held_contact("none", active=True, seconds=0.6)
    pen = tr["penetration"]
    first = np.ptp(pen[window(tr, 0.0, 0.02)])
    later = np.ptp(pen[window(tr, 0.3, 0.6)])
    assert later > 3.0 * first
    assert later > 0.01  # bounces of about a centimetre
    losses = np.sum(np.diff(tr["contact"].astype(int)) == -1)
    assert losses >= 3  # it keeps bouncing off the wall
    assert tr["energy_true"][-1] < -0.5  # about a joule generated by the active wall


def test_active_wall_with_tdpa_stays_bounded() -> None:
    tr = held_contact("tdpa", active=True, seconds=1.0)
    pen = tr["penetration"]
    late = window(tr, 0.5, 1.0)
    assert np.ptp(pen[late]) < 3e-3
    assert tr["contact"][late].all()  # no bouncing off
    none = held_contact("none", active=True, seconds=1.0)
    assert np.ptp(pen[late]) < 0.2 * np.ptp(none["penetration"][late])
    assert tr["energy_true"].min() > -0.1  # vs joules without the PC


def test_hand_model_pulls_towards_the_target() -> None:
    """Free space, hand target 10 mm to the side: the handle follows (hand stiffness only)."""
    loop = HapticLoop(make_controller("none"), hand=HandImpedance(0.5, 300.0, 6.5))
    loop.reset(position=(0.0, 0.0, -0.15), target=(0.01, 0.0, -0.15))
    loop.run(10000)
    x, _xd, f = loop.device_state()
    assert x == pytest.approx([0.01, 0.0, -0.15], abs=2e-4)
    assert np.allclose(f, 0.0)  # out of contact the loop renders nothing


def test_cartesian_port_runs_and_limits_are_positive() -> None:
    loop = HapticLoop(make_controller("prioritized-box"), wall=Wall(active=True), port="cartesian")
    loop.reset(position=(0.0, 0.0, WALL + 0.002), target=TARGET)
    loop.enable_trace(2500)
    loop.run(2500)
    tr = loop.trace
    assert not loop.diverged
    assert np.all(tr["f_max"] > 0.0)
    assert tr["contact"].mean() > 0.5
    # Cartesian port: f_ref is the (scaled) wall force itself
    assert np.allclose(tr["f_ref"][:, 2], tr["f_wall"][:, 2] * tr["ref_scale"])


def test_loop_rejects_bad_configuration() -> None:
    pc = make_controller("none")
    with pytest.raises(ValueError, match="port"):
        HapticLoop(pc, port="polar")
    with pytest.raises(ValueError, match="substeps"):
        HapticLoop(pc, substeps=0)
    with pytest.raises(ValueError, match="integrator"):
        HapticLoop(pc, integrator="leapfrog")
    with pytest.raises(ValueError, match="sensing preset 'noisy'"):
        HapticLoop(pc, sensing="noisy")
    with pytest.raises(ValueError, match="encoder_cpr"):
        HapticLoop(pc, sensing={"encoder_cpr": -4096})


@pytest.mark.parametrize("port", ["joint", "cartesian"])
def test_geometry_pc_never_pulls_in_the_walls_frame(port: str) -> None:
    """The loop hands a PC with ``uses_geometry`` the pull direction ``g = J⁻¹ f_wall`` (joint
    port) and the device's inertia: prioritized-active-set then keeps every joint inside its
    limit and never pulls into the wall, where prioritized-box (g = f_ref in joint space)
    pulls on a share of the contact ticks."""
    out = {}
    for name in ("prioritized-active-set", "prioritized-box"):
        loop = HapticLoop(make_controller(name), wall=Wall(height=WALL, active=True), port=port)
        loop.reset(position=(0.0, 0.0, WALL + 0.002), target=(0.01, 0.0, WALL - 0.06))
        loop.enable_trace(5000)
        for k in range(250):
            if k == 100:
                loop.set_target_velocity((0.05, 0.02, 0.0))
            loop.run(20)
        assert not loop.diverged
        out[name] = (loop.trace, loop.tick_kind)
    tr, kind = out["prioritized-active-set"]
    # a PC that reads the geometry has a kernel: the compiled tick hands it g and M too
    assert kind == "compiled"
    c = tr["contact"]
    assert c.mean() > 0.5
    pull = (tr["f_cmd_cart"][:, 2] < -1e-9) & c
    assert pull.sum() == 0
    if port == "joint":  # the joint port's box is the motors' (the Cartesian one is not)
        assert np.all(np.abs(tr["tau_cmd"]) <= tr["tau_max"] * (1 + 1e-9))
    box, _ = out["prioritized-box"]
    if port == "joint":
        assert ((box["f_cmd_cart"][:, 2] < -1e-9) & box["contact"]).sum() > 0


class _Broken:
    """A plug-in PC whose step returns ``out`` (a Dissipation-like object or garbage)."""

    energy = 0.0

    def __init__(self, name, out):
        self.name = name
        self.out = out

    def reset(self):
        pass

    def step(self, f_ref, v, f_max, dx=None, f_held=None):
        return self.out


def _res(cmd):
    r = type("R", (), {})()
    r.f_cmd = np.asarray(cmd, dtype=float)
    r.dissipated = r.alpha = r.alpha_o = r.energy = 0.0
    return r


@pytest.mark.parametrize(
    ("label", "out"),
    [
        ("nan", _res([np.nan, 0.0, 0.0])),
        ("inf", _res([0.0, np.inf, 0.0])),
        ("-inf", _res([0.0, 0.0, -np.inf])),
        ("shape", _res([1.0, 2.0])),
        ("tuple", (1.0, 2.0, 3.0)),
    ],
)
def test_a_pc_returning_garbage_ends_the_episode_blamed_on_it(label, out) -> None:
    """Never clipped into a clean-looking result: the episode diverges, the reason names the
    PC and the value, and the env reports it in info (the leaderboard counts a failure)."""
    from haptic_gym.envs.haptic_wall import HapticWallEnv

    env = HapticWallEnv(controller=_Broken(f"broken-{label}", out), episode_seconds=0.2)
    env.reset(seed=0)
    _obs, _r, terminated, _truncated, info = env.step(np.zeros(3, np.float32))
    assert terminated and info["diverged"]
    assert f"broken-{label}" in info["diverged_reason"]
    assert "unusable command" in info["diverged_reason"]
    assert np.all(np.isfinite(_obs))


class _Raises(_Broken):
    def step(self, f_ref, v, f_max, dx=None, f_held=None):
        raise ZeroDivisionError("deliberate bug in step")


def test_a_pc_whose_step_raises_ends_the_episode_blamed_on_it() -> None:
    """A plug-in's exception is the PC's failure, named, not an env crash blaming the loop."""
    from haptic_gym.envs.haptic_wall import HapticWallEnv

    env = HapticWallEnv(controller=_Raises("broken-raises", None), episode_seconds=0.2)
    env.reset(seed=0)
    obs, _r, terminated, _truncated, info = env.step(np.zeros(3, np.float32))
    assert terminated and info["diverged"]
    assert info["diverged_reason"] == (
        "the PC 'broken-raises' raised ZeroDivisionError: deliberate bug in step"
    )
    assert np.all(np.isfinite(obs))
