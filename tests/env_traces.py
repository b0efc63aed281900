"""Record (or compare) episode traces of both env ids over a grid of keyword arguments.

Used to show that a refactor of ``haptic_gym.envs`` leaves every episode bit-identical: run it
on the code before the change (``record``), then after (``compare``), on the same machine. The
comparison is exact (floats by their bit patterns, arrays by bytes), and it also compares the
errors a set of bad keyword arguments raises (type and message).

Usage (from the checkout whose ``haptic_gym`` is to be measured)::

    PYTHONPATH=. python tests/env_traces.py record /tmp/env_traces_before.pkl
    PYTHONPATH=. python tests/env_traces.py compare /tmp/env_traces_before.pkl

(``PYTHONPATH=.``: a script's own folder, not the working directory, heads ``sys.path``, so
without it an installed ``haptic_gym`` would be measured.)
"""

from __future__ import annotations

import pickle
import sys
import warnings
from typing import Any

import gymnasium as gym
import numpy as np

import haptic_gym  # registers the envs; its path is printed

W, S = "HapticWall-v0", "HapticSlider-v0"

#: (name, env id, keyword arguments, wrapper controller or None, seeds, steps per episode)
CASES: list[tuple[str, str, dict[str, Any], str | None, tuple[int, ...], int]] = [
    ("wall-default", W, {"episode_seconds": 0.4, "record_trace": True}, None, (0, 1), 100),
    (
        "wall-cartesian-power-tdpa",
        W,
        {
            "controller": "tdpa",
            "port": "cartesian",
            "observer": "power",
            "wall_stiffness": 30000.0,
            "reward_mode": "anisotropic",
            "episode_seconds": 0.4,
            "record_trace": True,
        },
        None,
        (3,),
        100,
    ),
    (
        "wall-realistic-2k5",
        W,
        {
            "sensing": "realistic",
            "torque_scale": (1.0, 1.0 / 3.0, 1.0),
            "loop_rate": 2500.0,
            "operator_rate": 125.0,
            "episode_seconds": 0.4,
            "record_trace": True,
        },
        None,
        (5,),
        50,
    ),
    (
        "wall-10k-none-zero",
        W,
        {
            "controller": "none",
            "loop_rate": 10000.0,
            "reward_mode": "zero",
            "reset_noise": 0.01,
            "start_position": (0.01, -0.01, -0.155),
            "episode_seconds": 0.2,
            "record_trace": True,
        },
        None,
        (7,),
        50,
    ),
    (
        "wall-passive-euler",
        W,
        {
            "controller": "prioritized-box",
            "active_wall": False,
            "gravity_balanced": False,
            "substeps": 2,
            "integrator": "Euler",
            "wall_unilateral": False,
            "wall_height": -0.16,
            "tau_max": (2.0, 2.5, 2.24),
            "episode_seconds": 0.2,
        },
        None,
        (2,),
        50,
    ),
    (
        "wall-hand-weights",
        W,
        {
            "hand": {"mass": 0.4, "stiffness": 500.0},
            "hand_force_limit": 10.0,
            "max_target_speed": 0.5,
            "reward_weights": {"energy": 2.0, "hand_force": 0.5},
            "sensing": {"preset": "realistic", "delay_ticks": 2},
            "operator_rate": 500.0,
            "episode_seconds": 0.2,
        },
        None,
        (11,),
        100,
    ),
    ("wall-wrapped-tdpa", W, {"episode_seconds": 0.2}, "tdpa", (4,), 50),
    ("slider-default", S, {"episode_seconds": 0.4, "record_trace": True}, None, (0, 1), 100),
    (
        "slider-custom",
        S,
        {
            "force_max": 20.0,
            "device_mass": 0.5,
            "device_damping": 2.0,
            "sensing": {"delay_ticks": 2},
            "wall_stiffness": 5000.0,
            "wall_damping": 2.0,
            "controller": "none",
            "torque_scale": 0.8,
            "episode_seconds": 0.4,
            "record_trace": True,
        },
        None,
        (9,),
        100,
    ),
    (
        "slider-realistic-cartesian",
        S,
        {"sensing": "realistic", "port": "cartesian", "observer": "power", "episode_seconds": 0.2},
        None,
        (6,),
        50,
    ),
    ("slider-wrapped-box", S, {"episode_seconds": 0.2}, "prioritized-box", (8,), 50),
]

#: Keyword arguments that must be refused (the type and message are compared).
BAD: list[tuple[str, dict[str, Any]]] = [
    (W, {"controller": "no-such-pc"}),
    (W, {"operator_rate": 300.0}),
    (W, {"episode_seconds": 0.0033}),
    (W, {"port": "polar"}),
    (W, {"reward_mode": "fun"}),
    (W, {"render_mode": "ascii"}),
    (W, {"wall_stiffness": -1.0}),
    (W, {"wall_damping": float("nan")}),
    (W, {"tau_max": (1.0, 2.0)}),
    (W, {"tau_max": (1.0, -2.0, 1.0)}),
    (W, {"torque_scale": 0.0}),
    (W, {"hand": {"weight": 1.0}}),
    (W, {"hand": 3}),
    (W, {"reward_weights": {"nope": 1.0}}),
    (W, {"reward_weights": [1]}),
    (W, {"sensing": "perfect"}),
    (W, {"sensing": {"bogus": 1}}),
    (W, {"substeps": 0}),
    (W, {"integrator": "leapfrog"}),
    (W, {"loop_rate": 3000.0}),
    (W, {"width": 0}),
    (W, {"height": 5000}),
    (W, {"reset_noise": 0.2}),
    (W, {"start_position": (0.0, 0.0, 0.5)}),
    (W, {"start_position": (0.0, 0.0)}),
    (W, {"active_wall": "yes"}),
    (W, {"record_trace": True, "episode_seconds": 200.0}),
    (W, {"observer": "energy"}),
    (W, {"max_target_speed": 0.0}),
    (W, {"hand_force_limit": -1.0}),
    (S, {"force_max": 0.0}),
    (S, {"device_mass": -1.0}),
    (S, {"device_damping": float("nan")}),
    (S, {"start_position": (0.0, 0.0, 0.5)}),
    (S, {"wall_damping": -3.0}),
    (S, {"operator_rate": 300.0}),
    # refused before with Python's own TypeError (expected to change: a ConfigError naming
    # the key and listing the known ones; the slider's loop_rate now works)
    (W, {"wall_stifness": 1.0}),
    (W, {"force_max": 10.0}),
    (S, {"tau_max": 1.0}),
    (S, {"loop_rate": 2500.0}),
]
#: How many of the last entries of :data:`BAD` change on purpose (reported, not counted).
CHANGED_ON_PURPOSE = 4


def _canon(x: Any) -> Any:
    """A form of ``x`` whose ``==`` is bit equality (floats by hex, arrays by bytes)."""
    if isinstance(x, np.ndarray):
        return ("nd", x.dtype.str, x.shape, x.tobytes())
    if isinstance(x, (float, np.floating)):
        return ("f", float(x).hex())
    if isinstance(x, (bool, np.bool_)):
        return ("b", bool(x))
    if isinstance(x, (int, np.integer)):
        return ("i", int(x))
    if isinstance(x, dict):
        return ("d", tuple((k, _canon(v)) for k, v in x.items()))
    if isinstance(x, (list, tuple)):
        return ("l", tuple(_canon(v) for v in x))
    return ("o", repr(x))


def _actions(seed: int, n: int) -> np.ndarray:
    rng = np.random.default_rng(1000 + seed)
    a = rng.uniform(-0.6, 0.6, (n, 3))
    a[: n // 2, 2] -= 0.35  # press into the wall first
    return np.clip(a, -1.0, 1.0).astype(np.float32)


def run_case(env_id: str, kw: dict[str, Any], wrap: str | None, seeds, n: int) -> list[Any]:
    env = gym.make(env_id, **kw)
    if wrap is not None:
        from haptic_gym.wrappers import PassivityWrapper

        env = PassivityWrapper(env, wrap)
    out = []
    for seed in seeds:  # several episodes on one env: what a reset carries over shows
        obs, info = env.reset(seed=seed)
        steps = [(_canon(obs), _canon(info))]
        for a in _actions(seed, n):
            obs, r, term, trunc, info = env.step(a)
            steps.append(_canon((obs, r, term, trunc, info)))
            if term or trunc:
                break
        loop = env.unwrapped.loop
        trace = _canon(loop.trace) if loop.trace is not None and len(loop.trace["t"]) else None
        out.append((steps, trace))
    env.close()
    return out


def bad_errors() -> list[Any]:
    out = []
    for env_id, kw in BAD:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                gym.make(env_id, **kw)
        except Exception as exc:  # the error is what is recorded
            out.append((env_id, kw, type(exc).__name__, str(exc)))
        else:
            out.append((env_id, kw, None, ""))
    return out


def record() -> dict[str, Any]:
    runs = {}
    for name, env_id, kw, wrap, seeds, n in CASES:
        runs[name] = run_case(env_id, kw, wrap, seeds, n)
        print(f"{name}: {sum(len(s) for s, _ in runs[name])} steps", flush=True)
    return {"runs": runs, "bad": bad_errors()}


def main() -> int:
    mode, path = sys.argv[1], sys.argv[2]
    print(f"haptic_gym from {haptic_gym.__file__}")
    got = record()
    if mode == "record":
        with open(path, "wb") as f:
            pickle.dump(got, f)
        print(f"recorded {len(got['runs'])} cases, {len(got['bad'])} errors to {path}")
        return 0
    with open(path, "rb") as f:
        ref = pickle.load(f)
    bad = 0
    for name in ref["runs"]:
        same = got["runs"].get(name) == ref["runs"][name]
        bad += not same
        print(f"{name}: {'identical' if same else 'DIFFERS'}")
    first_changed = len(ref["bad"]) - CHANGED_ON_PURPOSE
    for i, (old, new) in enumerate(zip(ref["bad"], got["bad"], strict=True)):
        if old[2:] != new[2:]:  # (type, message); the kwargs may hold nan
            on_purpose = i >= first_changed
            bad += not on_purpose
            what = "changed on purpose" if on_purpose else "DIFFERS"
            print(f"{old[0]} {old[1]}: {what}\n  before: {old[2:]}\n  after:  {new[2:]}")
    n_err = len(ref["bad"])
    print(f"{len(ref['runs'])} cases, {n_err} refused inputs; {bad} unexpected differences")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
