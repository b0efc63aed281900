"""Scenarios build their env the way users do (``gym.make``), read agents lazily, and check
names in one place; the observation layout is the env's."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from haptic_gym.device.settings import DEVICE_SETTINGS, MOTOR_PRESETS, device_setting, motor_preset
from haptic_gym.envs import ENV_ID
from haptic_gym.envs import observation as layout
from haptic_gym.envs.haptic_wall import HapticWallEnv
from haptic_gym.operators.rollout import rollout
from haptic_gym.operators.scripted import make_operator
from haptic_gym.scenarios import check_names, get_scenario, make_scenario_env, run_scenario


def _python(code: str) -> str:
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    return out.stdout.strip()


def test_importing_scenarios_reads_no_agent_card():
    got = _python(
        "import haptic_gym.scenarios as s;"
        "print(s.agent_scenarios.cache_info().currsize, 'SCENARIOS' in vars(s));"
        "names = list(s.SCENARIOS);"
        "print(names == s.scenario_names(), any(n.startswith('agent:') for n in names))"
    )
    assert got.splitlines() == ["0 False", "True True"]


def test_gym_make_with_the_module_prefix_needs_no_prior_import():
    got = _python(
        "import sys, gymnasium as gym;"
        "assert 'haptic_gym' not in sys.modules;"
        "env = gym.make('haptic_gym:HapticWall-v0');"
        "print(env.spec.id, type(env.unwrapped).__name__)"
    )
    assert got == "HapticWall-v0 HapticWallEnv"


def test_scenario_env_is_what_gym_make_returns():
    env, _op = make_scenario_env("tdpa", "tap", duration=0.1)
    assert env.spec.id == ENV_ID
    assert isinstance(env.unwrapped, HapticWallEnv) and env is not env.unwrapped
    chain, e = [], env
    while e is not e.unwrapped:
        chain.append(type(e).__name__)
        e = e.env
    assert "PassiveEnvChecker" in chain
    env.close()


@pytest.mark.parametrize(("pc", "scenario"), [("tdpa", "slide-anisotropic"), ("qp", "tap")])
def test_gym_make_path_gives_the_bare_env_numbers(pc, scenario):
    """The env checker and order enforcer change no action and no number."""
    duration = 0.24
    trace, info = run_scenario(pc, scenario, seed=5, duration=duration)
    sc = get_scenario(scenario)
    kw = {"active_wall": True, "torque_scale": MOTOR_PRESETS[sc.device], **sc.env_kwargs}
    env = HapticWallEnv(controller=pc, record_trace=True, episode_seconds=duration, **kw)
    op = make_operator(
        sc.operator, dt=env.dt, hand_stiffness=env.loop.hand.stiffness, **sc.operator_kwargs
    )
    bare, bare_info = rollout(env, op, seed=5)
    assert set(trace) == set(bare) and len(trace["t"]) == len(bare["t"]) > 0
    for k in trace:
        a, b = np.asarray(trace[k]), np.asarray(bare[k])
        if a.dtype.kind in "fiub":
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12, err_msg=k)
        else:  # labels (controller name, ...)
            np.testing.assert_array_equal(a, b, err_msg=k)
    assert info["energy_true"] == pytest.approx(bare_info["energy_true"], abs=1e-12)


def test_names_are_checked_in_one_place():
    from haptic_gym.leaderboard.plan import check_entries
    from haptic_gym.leaderboard.suite import load_suite
    from haptic_gym.leaderboard.testing import fake_episode

    with pytest.raises(ValueError, match="unknown scenario 'nope'; known scenarios: approach"):
        check_names("nope")
    msgs = []
    for call in (
        lambda: check_names("tap", "weak"),
        lambda: fake_episode("tdpa", "tap", device="weak"),
        lambda: make_scenario_env("tdpa", "tap", device="weak"),
    ):
        with pytest.raises(ValueError) as exc:
            call()
        msgs.append(str(exc.value))
    assert msgs == ["unknown motor preset 'weak'; known: " + ", ".join(MOTOR_PRESETS)] * 3
    assert DEVICE_SETTINGS is MOTOR_PRESETS and device_setting is motor_preset  # former names
    suite = load_suite("suite-v0")
    bad = dataclasses.replace(suite.entries[0], device="weak")
    kept, errors = check_entries(dataclasses.replace(suite, entries=(bad,)))
    assert kept.entries == () and list(errors.values()) == msgs[:1]


def test_the_operators_read_the_env_layout():
    env = HapticWallEnv()
    assert env.observation_space.shape == (layout.OBS_SIZE,)
    np.testing.assert_array_equal(env.observation_space.low, layout.OBS_LOW)
    np.testing.assert_array_equal(env.observation_space.high, layout.OBS_HIGH)
    obs, _ = env.reset(seed=2, options={"reset_noise": 0.0})
    # the layout's names against the documented indices (0-2, 9-11, 12) and the loop's state
    np.testing.assert_allclose(obs[layout.OBS_TARGET], env.loop.target, atol=1e-12)
    assert obs[layout.OBS_CONTACT] == 0.0 and layout.OBS_FORCE_NORMAL == 8
    op = make_operator("approach-hold", dt=env.dt)
    op.reset(np.random.default_rng(0))
    op.predict(obs)
    np.testing.assert_allclose(op.home, obs[0:3], atol=0)
