"""The 1-DoF slider device and ``HapticSlider-v0``: the Delta's interface, on one axis."""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from hypothesis import given
from hypothesis import strategies as st

import haptic_gym  # noqa: F401  (registers the envs)
from haptic_gym.device.slider import INERT_LIMIT_SHARE, SLIDER_FORCE_MAX, SliderDevice
from haptic_gym.envs import SLIDER_ENV_ID
from haptic_gym.envs.haptic_slider import HapticSliderEnv, signed_wall
from haptic_gym.loop import TRACE_FIELDS, HapticLoop
from haptic_gym.passivity import list_controllers, make_controller
from haptic_gym.scenarios import run_scenario
from haptic_gym.world.wall import Wall

#: Expected values come from simulated episodes: .ci/run repeats these on the other libm path.
pytestmark = pytest.mark.libm

#: Trace fields whose axes 0 and 1 must stay 0 on the slider (the inert padded axes).
INERT = ("q", "qdot", "xdot", "f_wall", "f_ref", "v", "tau_ref", "tau_cmd", "tau_applied")


def test_gymnasium_check_env() -> None:
    env = gym.make(SLIDER_ENV_ID, episode_seconds=0.2)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(env.unwrapped)
    assert not [str(w.message) for w in caught]


@pytest.mark.parametrize("controller", list_controllers())
def test_every_pc_runs_on_the_slider_with_inert_padding(controller: str) -> None:
    """Every built-in PC runs a tap on the active wall through its own step; the padded axes
    never move or carry a force, and the true energy is booked on the slide alone."""
    trace, info = run_scenario(controller, "tap", seed=0, duration=0.4, env_id=SLIDER_ENV_ID)
    assert not info["diverged"], info["diverged_reason"]
    assert trace["contact"].any()
    for name in INERT:
        assert not np.any(trace[name][:, :2]), name
    f = trace["tau_applied"][:, 2]
    dq = np.diff(trace["q"][:, 2])
    # the loop's true energy is -Σ f_applied(k)·Δq_true(k); the trace's encoder is exact here
    booked = trace["energy_true"][-1] - trace["energy_true"][0]
    assert booked == pytest.approx(-float(np.sum(f[:-1] * dq)), rel=1e-9, abs=1e-12)


def test_a_pc_keeps_the_active_wall_passive_where_none_does_not() -> None:
    """The behaviour the benchmark measures shows on the slider: with no PC the active wall
    (B = -130 N·s/m) generates energy on a press; prioritized-box dissipates it."""
    none, _ = run_scenario("none", "approach-hold", seed=0, duration=1.0, env_id=SLIDER_ENV_ID)
    box, _ = run_scenario(
        "prioritized-box", "approach-hold", seed=0, duration=1.0, env_id=SLIDER_ENV_ID
    )
    assert none["energy_true"].min() < -0.1  # J: the active wall pumps energy in
    assert box["energy_true"].min() > 0.1 * none["energy_true"].min()


def test_determinism_and_pickle_round_trip() -> None:
    rng = np.random.default_rng(3)
    acts = rng.uniform(-0.3, 0.3, (100, 3)).astype(np.float32)
    kw = dict(episode_seconds=0.4, record_trace=True, controller="prioritized-box")

    def run(env, actions):
        return [env.step(a)[0] for a in actions]

    traces = []
    for _ in range(2):
        env = HapticSliderEnv(**kw)
        env.reset(seed=7)
        run(env, acts)
        traces.append(env.loop.trace)
    for name, *_ in TRACE_FIELDS:
        assert np.array_equal(traces[0][name], traces[1][name]), name
    env = HapticSliderEnv(**kw)
    env.reset(seed=7)
    run(env, acts[:50])
    clone = pickle.loads(pickle.dumps(env))
    o1, o2 = run(env, acts[50:]), run(clone, acts[50:])
    assert all(np.array_equal(a, b) for a, b in zip(o1, o2, strict=True))


def test_lateral_actions_are_ignored_and_cost_nothing() -> None:
    def final(action):
        env = HapticSliderEnv(episode_seconds=0.2, reset_noise=0.0)
        env.reset(seed=0)
        for _ in range(20):
            obs, _, _, _, info = env.step(np.array(action, dtype=np.float32))
        return obs, info

    o_lat, info = final([1.0, -1.0, -0.2])
    o_z, _ = final([0.0, 0.0, -0.2])
    assert np.array_equal(o_lat, o_z)
    assert info["cost_workspace"] == 0.0
    assert o_lat[0] == 0.0 and o_lat[1] == 0.0 and o_lat[2] < -0.15


def test_the_loop_defaults_to_the_slider_motor_and_runs_the_compiled_tick() -> None:
    """The slider is a device kind of the one tick: a built-in PC runs it compiled, a plug-in
    drives the same stages from Python."""
    lp = HapticLoop(make_controller("none", ts=2e-4), device=SliderDevice())
    assert lp.actuators.limits == (SLIDER_FORCE_MAX,) * 3
    assert lp.tick_kind == "compiled"
    assert HapticLoop(make_controller("none"), device=SliderDevice(), tick="python").tick_kind == (
        "python"
    )


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"force_max": 0.0}, "force_max"),
        ({"device_mass": -1.0}, "device_mass"),
        ({"device_damping": float("nan")}, "device_damping"),
        ({"start_position": (0.0, 0.0, 0.5)}, "start_position"),
        ({"wall_damping": -3.0}, "wall_damping"),
    ],
)
def test_bad_input_names_the_value(kwargs: dict, name: str) -> None:
    with pytest.raises(ValueError, match=name):
        HapticSliderEnv(**kwargs)


@given(k=st.floats(0.0, 1e6), b=st.floats(-1e3, 1e3))
def test_signed_wall_maps_to_the_wall_the_loop_applies(k: float, b: float) -> None:
    kw = signed_wall(k, b)
    wall = Wall(
        stiffness=kw["wall_stiffness"], damping=kw["wall_damping"], active=kw["active_wall"]
    )
    assert wall.signed_damping == b or (b == 0.0 and wall.signed_damping == 0.0)
    assert wall.stiffness == k


def test_slider_env_accepts_the_signed_wall_and_sensing_options() -> None:
    env = HapticSliderEnv(**signed_wall(5000.0, -2.0), sensing={"delay_ticks": 2})
    assert env.loop.wall.signed_damping == -2.0
    assert env.loop.options.delay_ticks == 2
    with pytest.raises(ValueError, match="wall_damping"):
        signed_wall(1000.0, float("inf"))


def test_the_leaderboard_episode_function_for_the_slider() -> None:
    """``--episode-fn haptic_gym.scenarios:run_slider_episode`` runs the leaderboard's episode
    on the slider: the leaderboard accepts it, and it is the slider's episode, not the Delta's."""
    from haptic_gym.harness.episode import resolve_episode_fn
    from haptic_gym.scenarios import run_episode, run_slider_episode

    fn = resolve_episode_fn("haptic_gym.scenarios:run_slider_episode")
    assert fn is run_slider_episode
    kw = dict(controller="none", scenario="tap", seed=1, device="equal", duration=1.0)
    slider = fn(**kw)
    direct = run_episode(**kw, env_id=SLIDER_ENV_ID)
    delta = run_episode(**kw)
    for k in ("energy_true_min", "penetration_peak", "ticks"):
        assert slider[k] == direct[k], k
    assert slider["energy_true_min"] != delta["energy_true_min"]


def test_cli_run_on_the_slider(capsys) -> None:
    import json

    from haptic_gym.cli import main

    rc = main(["run", "--env", SLIDER_ENV_ID, "--controller", "none", "--scenario", "tap",
               "--duration", "1.0", "--json"])  # fmt: skip
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["env"] == SLIDER_ENV_ID
    assert out["environment"]["physics"]["device"] == "slider"
    # the slider's numbers (the Delta's run of the same cell differs)
    trace, _ = run_scenario("none", "tap", seed=0, duration=1.0, env_id=SLIDER_ENV_ID)
    got = out["metrics"]["energy_true_min"]
    assert got == pytest.approx(float(trace["energy_true"].min()), rel=1e-12)
    assert got < 0.0


@pytest.mark.parametrize("controller", list_controllers())
@given(
    f=st.floats(-1.0, 1.0),
    v=st.floats(-20.0, 20.0),
    dx=st.floats(-1e-3, 1e-3),
    held=st.floats(-1.0, 1.0),
    limit=st.floats(0.5, 100.0),
)
def test_padding_is_exact_for_every_pc(
    controller: str, f: float, v: float, dx: float, held: float, limit: float
) -> None:
    """The slider's padded 3-vectors (axis 2 the slide, axes 0 and 1 inert with the tiny
    limit) give every built-in PC's step exactly its 1-DoF answer (its ``_kn`` path)."""
    one, three = make_controller(controller, ts=2e-4), make_controller(controller, ts=2e-4)
    if getattr(one, "uses_geometry", False):
        one.set_geometry(np.array([1.0]), 0.3)
        three.set_geometry(np.array([0.0, 0.0, 1.0]), 0.3 * np.eye(3))
    pad = limit * INERT_LIMIT_SHARE
    for k in range(3):  # a few ticks, so the observer's carried energy is exercised
        s = 1.0 - 0.4 * k
        r1 = one.step(
            np.array([f * limit * s]), np.array([v * s]), np.array([limit]),
            np.array([dx * s]), np.array([held * limit]),
        )  # fmt: skip
        r3 = three.step(
            np.array([0.0, 0.0, f * limit * s]), np.array([0.0, 0.0, v * s]),
            np.array([pad, pad, limit]), np.array([0.0, 0.0, dx * s]),
            np.array([0.0, 0.0, held * limit]),
        )  # fmt: skip
        assert r3.f_cmd[0] == 0.0 and r3.f_cmd[1] == 0.0
        assert r3.f_cmd[2] == pytest.approx(r1.f_cmd[0], rel=1e-12, abs=1e-12)
        assert r3.energy == pytest.approx(r1.energy, rel=1e-12, abs=1e-15)
