"""The env's configuration object, the device as a setting, and the PC's period against the loop's.

``tests/env_traces.py`` is the bit-for-bit comparison of whole episodes against the code before
the split; these tests hold the config's own behaviour.
"""

from __future__ import annotations

import pickle
import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import haptic_gym  # noqa: F401  (registers the envs)
from haptic_gym.envs import ENV_ID, SLIDER_ENV_ID
from haptic_gym.envs.config import (
    DEFAULT_CONTROLLER,
    DeltaConfig,
    HapticWallConfig,
    SliderConfig,
    UnknownSettingError,
    default_config,
)
from haptic_gym.envs.haptic_wall import HapticWallEnv
from haptic_gym.passivity import make_controller
from haptic_gym.validation import ConfigError
from haptic_gym.wrappers import PassivityWrapper

#: Expected values come from simulated episodes: .ci/run repeats these on the other libm path.
pytestmark = pytest.mark.libm


def _episode(env: gym.Env, n: int = 30) -> list[np.ndarray]:
    obs, _ = env.reset(seed=3)
    out = [obs]
    for k in range(n):
        obs, *_ = env.step(np.array([0.1 * np.sin(k), 0.0, -0.5], np.float32))
        out.append(obs)
    return out


def test_default_config_is_the_env_ids_defaults() -> None:
    cfg = default_config()
    assert cfg == HapticWallConfig() and cfg.device == DeltaConfig()
    assert cfg.controller == DEFAULT_CONTROLLER and cfg.wall_stiffness == 20000.0
    assert cfg.loop_rate == 5000.0 and cfg.operator_rate == 250.0
    assert default_config("slider").device == SliderConfig(30.0, 0.3, 1.0)
    assert gym.make(ENV_ID).unwrapped.config.device == DeltaConfig()
    slider = gym.make(SLIDER_ENV_ID).unwrapped
    assert type(slider) is HapticWallEnv and slider.device_kind == "slider"
    assert slider.config.device == SliderConfig()
    with pytest.raises(ConfigError, match="device must be one of delta, slider"):
        default_config("falcon")


def test_overrides_go_to_the_env_or_the_device_and_leave_the_base_alone() -> None:
    base = default_config("slider")
    cfg = base.replace(wall_stiffness=5000.0, force_max=20.0)
    assert cfg.wall_stiffness == 5000.0 and cfg.device.force_max == 20.0
    assert base.wall_stiffness == 20000.0 and base.device.force_max == 30.0
    # a kind's name keeps the same kind's settings (gym.make adds device= for its id)
    assert cfg.replace(device="slider").device.force_max == 20.0
    assert cfg.replace(device="delta").device == DeltaConfig()
    assert HapticWallConfig().replace(**cfg.to_kwargs()) == cfg
    env = gym.make(SLIDER_ENV_ID, config=cfg, device_mass=0.5).unwrapped
    assert env.config.device == SliderConfig(20.0, 0.5, 1.0)
    assert env.loop.actuators.limits[2] == 20.0 and env.loop.device.mass == 0.5


def test_config_and_keywords_make_the_same_episode() -> None:
    kw = {"wall_stiffness": 30000.0, "controller": "tdpa", "episode_seconds": 0.2}
    by_kw = _episode(gym.make(ENV_ID, **kw))
    by_cfg = _episode(HapticWallEnv(config=default_config().replace(**kw)))
    mixed = _episode(HapticWallEnv(default_config().replace(controller="tdpa"), **kw))
    for a, b, c in zip(by_kw, by_cfg, mixed, strict=True):
        assert np.array_equal(a, b) and np.array_equal(a, c)


@pytest.mark.parametrize(
    ("env_id", "key", "hint"),
    [
        (ENV_ID, "wall_stifness", ""),
        (ENV_ID, "force_max", "(force_max is a setting of device='slider')"),
        (SLIDER_ENV_ID, "tau_max", "(tau_max is a setting of device='delta')"),
    ],
)
def test_an_unknown_setting_is_named_with_the_known_ones(env_id: str, key: str, hint: str) -> None:
    with pytest.raises(UnknownSettingError) as err:
        gym.make(env_id, **{key: 1.0})
    msg = str(err.value)
    assert f"unknown setting {key!r}" in msg and hint in msg
    assert "known: device, controller, observer" in msg and "wall_stiffness" in msg
    assert isinstance(err.value, TypeError) and isinstance(err.value, ValueError)
    base = default_config("delta" if env_id == ENV_ID else "slider")
    with pytest.raises(UnknownSettingError, match=key):
        base.replace(**{key: 1.0})


def test_the_slider_takes_the_loop_rate() -> None:
    env = gym.make(SLIDER_ENV_ID, loop_rate=2500.0, operator_rate=125.0, episode_seconds=0.2)
    u = env.unwrapped
    assert u.loop.ts == 1.0 / 2500.0 and u.loop.pc.ts == u.loop.ts and u.ticks_per_step == 20
    obs = _episode(env, 10)
    assert np.all(np.isfinite(obs)) and obs[-1][0] == 0.0 and obs[-1][1] == 0.0


def test_checkers_pass_on_both_env_ids_at_another_loop_rate() -> None:
    for env_id in (ENV_ID, SLIDER_ENV_ID):
        env = gym.make(env_id, loop_rate=2500.0, operator_rate=125.0, episode_seconds=0.2)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            gym_check_env(env.unwrapped)
        assert not [str(w.message) for w in caught], env_id


def test_sb3_check_env_on_the_slider() -> None:
    pytest.importorskip("stable_baselines3", reason="stable-baselines3 not installed")
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(gym.make(SLIDER_ENV_ID, episode_seconds=0.2).unwrapped)
    assert not [str(w.message) for w in caught]


def test_a_config_env_pickles_and_keeps_its_config() -> None:
    env = HapticWallEnv(default_config("slider"), episode_seconds=0.2)
    env.reset(seed=0)
    clone = pickle.loads(pickle.dumps(env))
    assert clone.config == env.config and clone.device_kind == "slider"
    a = np.array([0.0, 0.0, -0.4], np.float32)
    assert np.array_equal(env.step(a)[0], clone.step(a)[0])


# ---------------------------------------------------------------------- the PC's Ts
@pytest.mark.parametrize("env_id", [ENV_ID, SLIDER_ENV_ID])
def test_the_wrapper_builds_a_named_pc_at_the_loop_period(env_id: str) -> None:
    env = PassivityWrapper(gym.make(env_id, loop_rate=2500.0, episode_seconds=0.2), "tdpa")
    loop = env.unwrapped.loop
    assert loop.ts == 4e-4 and env.pc.ts == loop.ts and loop.pc is env.pc
    env.reset(seed=0)
    _obs, _r, _te, _tr, info = env.step(np.array([0.0, 0.0, -0.5], np.float32))
    assert info["pc_name"] == "tdpa"


def test_the_wrapper_refuses_a_pc_at_another_period_naming_both() -> None:
    env = gym.make(ENV_ID, loop_rate=2500.0, episode_seconds=0.2)
    pc = make_controller("tdpa", ts=2e-4)
    with pytest.raises(ConfigError) as err:
        PassivityWrapper(env, pc)
    msg = str(err.value)
    assert "Ts = 0.0002 s" in msg and "every 0.0004 s (2500 Hz)" in msg and "'tdpa'" in msg
    assert env.unwrapped.loop.pc is not pc  # refused before it was put in the loop
    ok = PassivityWrapper(env, make_controller("tdpa", ts=4e-4))
    assert ok.unwrapped.loop.pc is ok.pc
    # the default rate: a PC at the default Ts passes, one at 2.5 kHz's does not
    PassivityWrapper(gym.make(ENV_ID, episode_seconds=0.2), make_controller("none", ts=2e-4))
    with pytest.raises(ConfigError, match=re.escape("Ts = 0.0004 s")):
        PassivityWrapper(gym.make(ENV_ID, episode_seconds=0.2), make_controller("none", ts=4e-4))


def test_the_env_refuses_a_pc_at_another_period() -> None:
    with pytest.raises(ConfigError, match=re.escape("loop ticks every 0.0001 s")):
        gym.make(ENV_ID, loop_rate=10000.0, controller=make_controller("none", ts=2e-4))
    env = HapticWallEnv(loop_rate=1000.0, episode_seconds=0.2)
    with pytest.raises(ConfigError, match=re.escape("Ts = 0.0002 s")):
        env.set_controller(make_controller("tdpa"))
    env.set_controller(make_controller("tdpa", ts=1e-3))
    assert env.controller.ts == 1e-3


def test_a_plug_in_without_a_numeric_ts_is_not_checked() -> None:
    class Plain:
        name = "plain"
        energy = 0.0

        def reset(self) -> None:
            pass

        def step(self, *args):  # pragma: no cover - never ticked here
            raise AssertionError

    env = gym.make(ENV_ID, loop_rate=2500.0, episode_seconds=0.2)
    assert PassivityWrapper(env, Plain()).pc.name == "plain"
