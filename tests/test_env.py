"""HapticWall-v0: API checks, determinism, reward/cost bookkeeping, wrappers, bad input."""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import haptic_gym  # noqa: F401  (registers HapticWall-v0)
from haptic_gym.envs.haptic_wall import (
    COST_TERMS,
    DEFAULT_CONTROLLER,
    MODE_TERMS,
    REWARD_TERMS,
    HapticWallEnv,
)
from haptic_gym.loop import TRACE_FIELDS
from haptic_gym.wrappers import PassivityWrapper, TraceRecorder

#: Warnings the checkers may emit, and why they are fine (docs/env.md lists them too).
ALLOWED_WARNINGS = (
    # gymnasium's check_env on a wrapper: it says to check the unwrapped env, which we do too
    "is different from the unwrapped version",
)


def _check_no_warnings(fn, env) -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fn(env)
    bad = [str(w.message) for w in caught if not any(a in str(w.message) for a in ALLOWED_WARNINGS)]
    assert not bad, bad


def test_gymnasium_check_env_unwrapped_and_wrapped() -> None:
    env = gym.make("HapticWall-v0", episode_seconds=0.2)
    _check_no_warnings(gym_check_env, env.unwrapped)
    wrapped = PassivityWrapper(gym.make("HapticWall-v0", episode_seconds=0.2), "tdpa")
    _check_no_warnings(gym_check_env, wrapped)


def test_sb3_check_env_unwrapped_and_wrapped() -> None:
    pytest.importorskip(
        "stable_baselines3", reason="stable-baselines3 not installed (pip install 'haptic-gym[rl]')"
    )
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    _check_no_warnings(sb3_check_env, HapticWallEnv(episode_seconds=0.2))
    wrapped = TraceRecorder(PassivityWrapper(HapticWallEnv(episode_seconds=0.2), "prioritized"))
    _check_no_warnings(sb3_check_env, wrapped)


def test_make_vec() -> None:
    envs = gym.make_vec("HapticWall-v0", num_envs=4, episode_seconds=0.1)
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (4, 13)
    for _ in range(30):  # past the 25-step episode: autoreset happens
        obs, rew, _term, _trunc, _info = envs.step(np.tile([0.0, 0.0, -0.3], (4, 1)))
    assert obs.shape == (4, 13) and rew.shape == (4,) and np.all(np.isfinite(obs))
    envs.close()


def _actions(n: int, seed: int = 7) -> np.ndarray:
    rng = np.random.default_rng(seed)
    a = rng.uniform(-0.4, 0.4, (n, 3))
    a[: n // 3, 2] = -0.6  # go down to the wall first
    return a.astype(np.float32)


def _run(env: gym.Env, actions: np.ndarray) -> list:
    out = []
    for a in actions:
        obs, r, term, trunc, _info = env.step(a)
        out.append((obs, r, term, trunc))
        if term or trunc:
            break
    return out


def test_exact_determinism_and_pickle_round_trip() -> None:
    """Same seed, same 2 s trace, bit for bit; a pickled copy continues identically."""
    kw = dict(active_wall=True, episode_seconds=2.0, record_trace=True)
    acts = _actions(500)
    traces = []
    for _ in range(2):
        env = HapticWallEnv(**kw)
        env.reset(seed=123)
        _run(env, acts)
        traces.append(env.loop.trace)
    a, b = traces
    assert a["t"].shape == (10000,)
    assert a["contact"].any()
    for name, *_ in TRACE_FIELDS:
        assert np.array_equal(a[name], b[name]), name
    other = HapticWallEnv(**kw)
    other.reset(seed=124)
    _run(other, acts)
    assert not np.array_equal(other.loop.trace["x"], a["x"])  # the seed matters

    env = HapticWallEnv(**kw)
    env.reset(seed=123)
    _run(env, acts[:250])
    clone = pickle.loads(pickle.dumps(env))
    r1 = _run(env, acts[250:])
    r2 = _run(clone, acts[250:])
    for (o1, rw1, *_), (o2, rw2, *_) in zip(r1, r2, strict=True):
        assert np.array_equal(o1, o2) and rw1 == rw2
    t1, t2 = env.loop.trace, clone.loop.trace
    for name, *_ in TRACE_FIELDS:
        assert np.array_equal(t1[name], t2[name]), name
    assert np.array_equal(t1["x"], a["x"])  # and equals the uninterrupted run


@pytest.mark.parametrize("mode", ["adversarial", "anisotropic"])
def test_reward_is_exactly_the_sum_of_its_terms(mode: str) -> None:
    env = HapticWallEnv(active_wall=True, controller="tdpa", episode_seconds=1.0, reward_mode=mode)
    env.reset(seed=0)
    totals = dict.fromkeys(REWARD_TERMS, 0.0)
    for a in _actions(250):
        _obs, r, term, trunc, info = env.step(a)
        assert r == sum(info[f"reward_{k}"] for k in REWARD_TERMS)
        assert info["cost"] == sum(info[f"cost_{k}"] for k in COST_TERMS)
        assert all(info[f"reward_{k}"] >= 0.0 for k in REWARD_TERMS if k != "hand_force")
        assert info["reward_hand_force"] <= 0.0
        for k in REWARD_TERMS:
            totals[k] += info[f"reward_{k}"]
        if term or trunc:
            break
    off = set(REWARD_TERMS) - set(MODE_TERMS[mode])
    assert all(totals[k] == 0.0 for k in off), totals  # other modes' terms stay 0
    if mode == "adversarial":
        # TDPA on the active wall violates limits and the contact force oscillates
        assert totals["violation"] > 0.0 and totals["oscillation"] > 0.0
        assert 0.0 < totals["violation_ticks"] <= 250.0
    else:
        assert totals["contact"] > 0.0 and totals["anisotropy"] > 0.0
        assert totals["diversity"] > 0.0
    zero = HapticWallEnv(active_wall=True, controller="tdpa", reward_mode="zero")
    zero.reset(seed=0)
    _obs, r, *_rest, info = zero.step(np.zeros(3, np.float32))
    assert r == 0.0 and all(info[f"reward_{k}"] == 0.0 for k in REWARD_TERMS)


def test_energy_term_pays_the_passivity_deficit_only() -> None:
    """The energy term sums to -1000·min(0, min E_true at the step ends): releasing energy a
    passive wall had stored earlier pays nothing."""
    env = HapticWallEnv(active_wall=True, controller="none", episode_seconds=1.0)
    env.reset(seed=2)
    total, floor, gross, prev = 0.0, 0.0, 0.0, 0.0
    for a in _actions(250, seed=4):
        *_x, term, trunc, info = env.step(a)
        total += info["reward_energy"]
        floor = min(floor, info["energy_true"])
        gross += max(0.0, prev - info["energy_true"])
        prev = info["energy_true"]
        if term or trunc:
            break
    assert floor < 0.0  # the active wall without a PC generates energy
    assert total == pytest.approx(-1000.0 * floor, rel=1e-9)
    assert gross > -floor  # the old per-step decrease would have paid for stored energy too


def test_hand_force_penalty_and_reward_weights() -> None:
    """Pushing far past the hand-force limit costs reward; a weight scales its term."""
    rewards = {}
    for wgt in (1.0, 2.0):
        env = HapticWallEnv(
            hand_force_limit=5.0, episode_seconds=1.0, reward_weights={"hand_force": wgt}
        )
        env.reset(seed=0)
        pen = 0.0
        for _ in range(150):
            *_x, info = env.step(np.array([0.0, 0.0, -1.0], np.float32))
            pen += info["reward_hand_force"]
            if info["cost_hand_force"] > 0.0:
                expect = -wgt * (info["cost_hand_force"] / env.dt) / 5.0
                assert info["reward_hand_force"] == pytest.approx(expect, rel=1e-12)
        rewards[wgt] = pen
    assert rewards[1.0] < 0.0
    assert rewards[2.0] == pytest.approx(2.0 * rewards[1.0], rel=1e-12)
    with pytest.raises(ValueError, match="unknown reward term"):
        HapticWallEnv(reward_weights={"nope": 1.0})


def test_hand_force_cost_and_workspace_cost() -> None:
    env = HapticWallEnv(hand_force_limit=5.0, episode_seconds=1.0)
    env.reset(seed=0)
    costs = {k: 0.0 for k in COST_TERMS}
    for _ in range(200):  # push the target deep below the wall: >5 N, then the box floor
        obs, *_x, info = env.step(np.array([0.0, 0.0, -1.0], np.float32))
        for k in COST_TERMS:
            costs[k] += info[f"cost_{k}"]
    assert costs["hand_force"] > 0.0
    assert costs["workspace"] > 0.0
    assert costs["divergence"] == 0.0
    assert info["hand_force"][2] < -5.0  # the hand pushes down (N)
    assert obs[12] == 1.0 and obs[8] > 5.0  # in contact, the wall pushes up


def test_observation_layout() -> None:
    env = HapticWallEnv()
    obs, _ = env.reset(seed=1, options={"reset_noise": 0.0})
    assert obs.shape == (13,) and obs.dtype == np.float64
    assert obs[0:3] == pytest.approx([0.0, 0.0, -0.15], abs=1e-9)
    assert obs[9:12] == pytest.approx(obs[0:3], abs=1e-12)
    assert obs[12] == 0.0
    obs, *_ = env.step(np.array([1.0, 0.0, 0.0], np.float32))  # target moves 4 mm in +x
    assert obs[9] == pytest.approx(0.004, abs=1e-9)
    assert obs[3] > 0.0  # the handle starts to follow


def test_passivity_wrapper_swaps_the_controller_and_reports() -> None:
    env = PassivityWrapper(HapticWallEnv(active_wall=True), "tdpa")
    assert env.unwrapped.controller.name == "tdpa"
    _obs, info = env.reset(seed=0)
    assert info["pc_name"] == "tdpa" and info["pc_energy"] == 0.0
    for a in _actions(60):
        *_x, info = env.step(a)
    for key in ("pc_energy", "pc_dissipated", "pc_residual", "pc_alpha", "pc_alpha_o"):
        assert np.isfinite(info[key]), key
    assert info["pc_energy"] == env.unwrapped.loop.pc.energy
    from haptic_gym.passivity import make_controller

    pc = make_controller("prioritized-box")
    env2 = PassivityWrapper(HapticWallEnv(), pc)
    assert env2.unwrapped.controller is pc


def test_trace_recorder_and_trace_off_by_default() -> None:
    env = HapticWallEnv(episode_seconds=0.2)
    env.reset(seed=0)
    assert not env.loop.tracing
    rec = TraceRecorder(HapticWallEnv(episode_seconds=0.2))
    rec.reset(seed=0)
    for _ in range(10):
        rec.step(np.zeros(3, np.float32))
    tr = rec.trace
    assert tr["t"].shape == (200,) and tr["tau_cmd"].shape == (200, 3)
    assert tr["ts"] == 2e-4 and tr["port"] == "joint" and tr["controller"] == DEFAULT_CONTROLLER
    rec.reset(seed=1)
    assert rec.last_trace["t"].shape == (200,) and rec.trace["t"].shape == (0,)


def test_divergence_ends_the_episode_without_crashing(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)  # MuJoCo writes MUJOCO_LOG.TXT into the working directory
    # A bilateral 1e9 N/m active wall with 1e6 N·m motors: the sampled loop is violently
    # unstable and the physics blows up numerically within a few steps.
    env = HapticWallEnv(
        active_wall=True,
        controller="none",
        wall_stiffness=1e9,
        wall_damping=1e6,
        wall_unilateral=False,
        tau_max=1e6,
        substeps=1,
    )
    env.reset(seed=0)
    info = {}
    for _ in range(200):
        obs, r, term, _trunc, info = env.step(np.array([0.0, 0.0, -1.0], np.float32))
        assert np.all(np.isfinite(obs)) and np.isfinite(r)
        if term:
            break
    assert term and info["diverged"] and info["diverged_reason"]
    assert info["cost_divergence"] == 1.0
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(3, np.float32))
    env.reset(seed=0)  # and the env is usable again
    *_x, info = env.step(np.zeros(3, np.float32))
    assert not info["diverged"]


def test_render_rgb_array() -> None:
    env = HapticWallEnv(render_mode="rgb_array", width=96, height=80)
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (80, 96, 3) and img.dtype == np.uint8
    assert img.std() > 5.0  # a scene, not a blank frame
    env.close()
    env.close()


def test_bad_input_raises_clear_errors() -> None:
    env = HapticWallEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan, 0.0, 0.0]))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.inf, 0.0, 0.0]))
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        env.step(np.zeros(2))
    with pytest.raises(ValueError, match="shape"):
        env.step([[0.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match="prioritized-box"):  # lists the known names
        HapticWallEnv(controller="no-such-pc")
    with pytest.raises(ValueError, match="divide the 5000 Hz"):
        HapticWallEnv(operator_rate=300.0)
    with pytest.raises(ValueError, match="divide the 5000 Hz"):
        gym.make("HapticWall-v0", operator_rate=7000.0)
    with pytest.raises(ValueError, match="whole number"):
        HapticWallEnv(episode_seconds=0.0033)
    with pytest.raises(ValueError, match="port"):
        HapticWallEnv(port="polar")
    with pytest.raises(ValueError, match="reward_mode"):
        HapticWallEnv(reward_mode="fun")
    with pytest.raises(ValueError, match="render_mode"):
        HapticWallEnv(render_mode="ascii")


@pytest.mark.parametrize(("rate", "physics_steps"), [(1000, 5), (2500, 2), (5000, 1), (10000, 1)])
def test_loop_rate_keeps_the_physics_step_and_times_the_episode(rate, physics_steps):
    """Another loop rate: the tick, the PC's period and the operator step follow it; the
    physics step stays 0.2 ms (0.1 ms at 10 kHz); an episode still lasts its seconds."""
    env = gym.make("HapticWall-v0", loop_rate=rate, episode_seconds=0.1, record_trace=True)
    base = env.unwrapped
    assert base.loop.ts == pytest.approx(1.0 / rate, rel=1e-12)
    assert base.controller.ts == pytest.approx(1.0 / rate, rel=1e-12)
    assert base.loop.substeps == physics_steps
    assert base.loop.device.model.opt.timestep == pytest.approx(min(2e-4, 1.0 / rate))
    assert base.dt == pytest.approx(base.ticks_per_step / rate)
    env.reset(seed=0)
    info = {}
    for _ in range(base.max_steps):
        _obs, _r, term, trunc, info = env.step(np.zeros(3, np.float32))
        if term or trunc:
            break
    assert trunc and info["t"] == pytest.approx(0.1)
    assert len(base.loop.trace["t"]) == round(0.1 * rate)
    env.close()


@pytest.mark.parametrize("rate", [3000, 0, 20000, "fast"])
def test_a_loop_rate_the_loop_cannot_run_is_refused(rate):
    with pytest.raises(ValueError, match=r"loop rate must be one of 1000, 1250, 2500, 5000"):
        gym.make("HapticWall-v0", loop_rate=rate)
