"""Train operators (red-team adversaries, anisotropic explorers) with stable-baselines3.

:func:`train_operator` is what ``haptic-gym train-operator`` runs: a PPO or SAC agent moves the
hand target of ``HapticWall-v0`` on the active wall against one passivity controller, with the
reward mode of the env (``"adversarial"`` or ``"anisotropic"``, see
:class:`haptic_gym.envs.haptic_wall.HapticWallEnv`). The operator stays human-like: the action
box bounds the hand-target speed (1 m/s), the hand is the env's passive impedance, and the
hand-force penalty is part of the reward.

Speed on this 2-core machine (``docs/agents.md`` has the table, :func:`benchmark_training`
re-measures): one process, ``torch.set_num_threads(1)`` and four envs in a ``DummyVecEnv`` is
the default (batched policy inference; PPO's 2048-step rollout is split over the envs).
``SubprocVecEnv`` only pays when the env step costs more than the inter-process traffic, and
the haptic env at 250 Hz (20 ticks of 0.2 ms per step) is cheap.

Reproducibility: the same arguments (seed, threads, vec env) give the same parameters and
actions, bit for bit, on one machine: SB3 seeds python, numpy and torch from ``seed``, env
``i`` is reset with ``seed + i`` and every later reset draws from its own generator.
"""

from __future__ import annotations

import json
import math
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from haptic_gym.operators.trained import (
    OBS_CENTER,
    OBS_SCALE,
    TrainedOperator,
    export_agent,
    scale_observation,
    versions,
)

__all__ = [
    "ALGOS",
    "MODES",
    "ScaledObservation",
    "TrainResult",
    "benchmark_targets",
    "benchmark_training",
    "default_agent_name",
    "evaluate_operator",
    "make_training_env",
    "train_operator",
]

ALGOS = ("ppo", "sac")
MODES = ("adversarial", "anisotropic")
VEC_ENVS = ("dummy", "subproc")

#: PPO settings used for the shipped agents (SB3's defaults except where noted).
PPO_DEFAULTS: dict[str, Any] = {
    "n_steps": 2048,  # in total over the envs (split evenly): ~4 episodes of 2 s per update
    "batch_size": 256,
    "n_epochs": 10,
    "learning_rate": 3e-4,
    "gamma": 0.99,
    "gae_lambda": 0.95,
    "ent_coef": 0.0,
}
#: SAC settings (SB3's defaults except buffer size and warm-up).
SAC_DEFAULTS: dict[str, Any] = {
    "buffer_size": 200_000,
    "learning_starts": 2_000,
    "batch_size": 256,
    "learning_rate": 3e-4,
    "gamma": 0.99,
}


class ScaledObservation(gym.ObservationWrapper):
    """The policy's view of ``HapticWall-v0``: :func:`scale_observation` (dimensionless,
    float32), the same scaling :class:`TrainedOperator` applies at run time."""

    def __init__(
        self,
        env: gym.Env,
        center: Sequence[float] = OBS_CENTER,
        scale: Sequence[float] = OBS_SCALE,
    ) -> None:
        super().__init__(env)
        self.center = np.asarray(center, dtype=np.float64)
        self.scale = np.asarray(scale, dtype=np.float64)
        box = env.observation_space
        lo = scale_observation(box.low, self.center, self.scale)
        hi = scale_observation(box.high, self.center, self.scale)
        self.observation_space = spaces.Box(lo, hi, dtype=np.float32)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        """Scale one observation."""
        return np.clip(
            scale_observation(observation, self.center, self.scale),
            self.observation_space.low,
            self.observation_space.high,
        )


def env_config(
    against: str,
    mode: str,
    device: str = "equal",
    episode_seconds: float = 2.0,
    operator_rate: float = 250.0,
    reward_weights: dict[str, float] | None = None,
    sensing: str = "ideal",
) -> dict[str, Any]:
    """The ``HapticWall-v0`` settings an operator trains in (stored in its model card).

    Args:
        against: Passivity controller name.
        mode: Reward mode (``"adversarial"`` or ``"anisotropic"``).
        device: Device setting (:data:`haptic_gym.device.settings.DEVICE_SETTINGS`).
        episode_seconds: Episode length (s).
        operator_rate: Operator rate (Hz).
        reward_weights: Reward-term weights (``None`` = the env's defaults).
        sensing: The device's sensing preset (``"ideal"``, the default, is not written, so
            the cards made before the option read as they did).
    """
    from haptic_gym.device.settings import device_setting

    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    scales = device_setting(device)
    config = {
        "controller": against,
        "reward_mode": mode,
        "device": device,
        "torque_scale": list(scales),
        "active_wall": True,
        "episode_seconds": float(episode_seconds),
        "operator_rate": float(operator_rate),
        "reward_weights": dict(reward_weights or {}),
    }
    if sensing != "ideal":
        config["sensing"] = sensing
    return config


def make_training_env(config: dict[str, Any]) -> gym.Env:
    """One training env from :func:`env_config`: the env, scaled observations, SB3 Monitor."""
    from stable_baselines3.common.monitor import Monitor

    from haptic_gym.envs.haptic_wall import HapticWallEnv

    kw = {k: v for k, v in config.items() if k != "device"}
    return Monitor(ScaledObservation(HapticWallEnv(**kw)))


class _EnvFactory:
    """Picklable env constructor (``SubprocVecEnv`` sends it to the workers)."""

    def __init__(self, config: dict[str, Any]) -> None:
        self.config = dict(config)

    def __call__(self) -> gym.Env:
        return make_training_env(self.config)


def make_vec(config: dict[str, Any], n_envs: int = 2, vec: str = "dummy"):
    """``n_envs`` training envs in a ``DummyVecEnv`` (one process) or ``SubprocVecEnv``."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    if vec not in VEC_ENVS:
        raise ValueError(f"vec must be one of {VEC_ENVS}, got {vec!r}")
    if n_envs < 1:
        raise ValueError(f"n_envs must be >= 1, got {n_envs}")
    fns = [_EnvFactory(config) for _ in range(n_envs)]
    if vec == "subproc":
        return SubprocVecEnv(fns, start_method="fork")
    return DummyVecEnv(fns)


def default_agent_name(mode: str, against: str, algo: str, seed: int) -> str:
    """``<mode>-<pc>-<algo>-s<seed>``, the PC spec made a valid name: every run of
    characters outside letters, digits, ``-`` and ``_`` becomes one ``-`` (a plug-in
    ``mypkg.pcs:MyPC`` gives ``adversarial-mypkg-pcs-MyPC-ppo-s0``).

    Example:
        >>> default_agent_name("adversarial", "mypkg.pcs:MyPC", "ppo", 0)
        'adversarial-mypkg-pcs-MyPC-ppo-s0'
    """
    pc = re.sub(r"[^A-Za-z0-9_-]+", "-", str(against)).strip("-") or "pc"
    return f"{mode}-{pc}-{algo}-s{int(seed)}"


# ---------------------------------------------------------------------- callbacks
def _callbacks():
    """The callback classes (defined lazily so this module imports without SB3)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class TqdmProgress(BaseCallback):
        """A tqdm bar over the env steps, with the last evaluation in its postfix."""

        def __init__(self, total: int, desc: str = "train") -> None:
            super().__init__()
            self.total, self.desc = int(total), desc
            self.bar = None

        def _on_training_start(self) -> None:
            from tqdm import tqdm

            self.bar = tqdm(total=self.total, unit="step", desc=self.desc, smoothing=0.05)

        def _on_step(self) -> bool:
            if self.bar is not None:
                self.bar.update(self.training_env.num_envs)
            return True

        def set_postfix(self, **kw: Any) -> None:
            if self.bar is not None:
                self.bar.set_postfix(**kw)

        def _on_training_end(self) -> None:
            if self.bar is not None:
                self.bar.close()
                self.bar = None

    class PeriodicEvaluation(BaseCallback):
        """Every ``every`` env steps (and at the end), run ``episodes`` deterministic episodes
        on a separate env with fixed seeds and record return and violation/contact shares.

        Deterministic evaluation draws no random numbers from the training's generators, so
        it does not change what training does.
        """

        def __init__(
            self,
            config: dict[str, Any],
            every: int,
            episodes: int = 2,
            seed: int = 10_000,
            progress: Any = None,
        ) -> None:
            super().__init__()
            self.config = config
            self.every = max(int(every), 1)
            self.episodes = int(episodes)
            self.seed = int(seed)
            self.progress = progress
            self.history: list[dict[str, float]] = []
            self._next = self.every
            self._env: gym.Env | None = None

        def _evaluate(self) -> None:
            if self._env is None:
                self._env = make_training_env(self.config)
            rets, viol, contact, ticks = [], 0, 0, 0
            for i in range(self.episodes):
                obs, _ = self._env.reset(seed=self.seed + i)
                ret, done = 0.0, False
                while not done:
                    act, _ = self.model.predict(obs, deterministic=True)
                    obs, r, term, trunc, info = self._env.step(act)
                    ret += float(r)
                    viol += int(info["violation_ticks"])
                    contact += int(info["contact_ticks"])
                    ticks += self._env.unwrapped.ticks_per_step
                    done = term or trunc
                rets.append(ret)
            rec = {
                "timesteps": int(self.num_timesteps),
                "return_mean": float(np.mean(rets)),
                "violation_share": viol / max(ticks, 1),
                "contact_share": contact / max(ticks, 1),
            }
            self.history.append(rec)
            self.logger.record("eval/return_mean", rec["return_mean"])
            self.logger.record("eval/violation_share", rec["violation_share"])
            self.logger.record("eval/contact_share", rec["contact_share"])
            if self.progress is not None:
                self.progress.set_postfix(
                    ret=f"{rec['return_mean']:.1f}", viol=f"{rec['violation_share']:.3f}"
                )

        def _on_step(self) -> bool:
            if self.num_timesteps >= self._next:
                self._next += self.every
                self._evaluate()
            return True

        def _on_training_end(self) -> None:
            if not self.history or self.history[-1]["timesteps"] != self.num_timesteps:
                self._evaluate()
            if self._env is not None:
                self._env.close()
                self._env = None

    class Budget(BaseCallback):
        """Stops training at a wall-clock ``deadline`` (``time.time()``, s) and tells
        ``on_steps`` how many env steps were taken, every ``every`` steps and at the end."""

        def __init__(
            self,
            deadline: float | None,
            on_steps: Callable[[int], None] | None,
            every: int = 2048,
        ) -> None:
            super().__init__()
            self.deadline, self.on_steps, self.every = deadline, on_steps, int(every)
            self.stopped = False
            self._told = 0

        def _tell(self) -> None:
            if self.on_steps is not None and self.num_timesteps > self._told:
                self.on_steps(self.num_timesteps - self._told)
                self._told = self.num_timesteps

        def _on_step(self) -> bool:
            if self.num_timesteps - self._told >= self.every:
                self._tell()
            if self.deadline is not None and time.time() > self.deadline:
                self.stopped = True
                return False
            return True

        def _on_training_end(self) -> None:
            self._tell()

    return TqdmProgress, PeriodicEvaluation, Budget


# ---------------------------------------------------------------------- training
@dataclass
class TrainResult:
    """What :func:`train_operator` produced.

    Attributes:
        model: The trained SB3 model.
        card_path: The safe-format card (``<name>.json``; weights next to it), or ``None``.
        zip_path: SB3's own ``model.zip`` (for resuming; unpickles on load), or ``None``.
        steps_per_s: Training throughput (env steps per wall-clock second of ``learn``).
        wall_time_s: Wall-clock time of ``learn`` (s).
        evaluations: The periodic evaluations.
        card: The card's content.
    """

    model: Any
    card_path: Path | None
    zip_path: Path | None
    steps_per_s: float
    wall_time_s: float
    evaluations: list[dict[str, float]] = field(default_factory=list)
    card: dict[str, Any] = field(default_factory=dict)


def make_model(
    algo: str,
    env: Any,
    seed: int,
    net_arch: Sequence[int] = (64, 64),
    tensorboard: str | None = None,
    **overrides: Any,
):
    """A PPO (tanh MLP) or SAC (ReLU MLP) model on ``env`` with this project's defaults."""
    import torch.nn as nn

    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {ALGOS}, got {algo!r}")
    if tensorboard is not None:
        try:
            from torch.utils.tensorboard import SummaryWriter  # noqa: F401
        except ImportError:
            raise ImportError(
                "--tensorboard needs the tensorboard package (pip install tensorboard)"
            ) from None
    arch = [int(v) for v in net_arch]
    if algo == "ppo":
        from stable_baselines3 import PPO

        kw = {**PPO_DEFAULTS, **overrides}
        kw["n_steps"] = max(int(kw["n_steps"]) // env.num_envs, 8)
        return PPO(
            "MlpPolicy",
            env,
            seed=seed,
            device="cpu",
            verbose=0,
            tensorboard_log=tensorboard,
            policy_kwargs={
                "net_arch": {"pi": arch, "vf": arch},
                "activation_fn": nn.Tanh,
                "log_std_init": -0.5,
            },
            **kw,
        )
    from stable_baselines3 import SAC

    kw = {**SAC_DEFAULTS, **overrides}
    return SAC(
        "MlpPolicy",
        env,
        seed=seed,
        device="cpu",
        verbose=0,
        tensorboard_log=tensorboard,
        policy_kwargs={"net_arch": arch, "activation_fn": nn.ReLU},
        **kw,
    )


def train_operator(
    against: str,
    algo: str = "ppo",
    mode: str = "adversarial",
    timesteps: int = 100_000,
    seed: int = 0,
    out: str | Path | None = None,
    name: str | None = None,
    tensorboard: str | None = None,
    device: str = "equal",
    episode_seconds: float = 2.0,
    reward_weights: dict[str, float] | None = None,
    n_envs: int = 4,
    vec: str = "dummy",
    threads: int | None = 1,
    eval_every: int | None = None,
    eval_episodes: int = 2,
    progress: bool = True,
    net_arch: Sequence[int] = (64, 64),
    score_seeds: Sequence[int] = (0, 1, 2),
    deadline: float | None = None,
    on_steps: Callable[[int], None] | None = None,
    sensing: str = "ideal",
    card_extra: dict[str, Any] | None = None,
    **algo_kwargs: Any,
) -> TrainResult:
    """Train an operator against one passivity controller and export it.

    Args:
        against: Passivity controller to train against (registry name).
        algo: ``"ppo"`` or ``"sac"``.
        mode: Reward mode, ``"adversarial"`` or ``"anisotropic"``.
        timesteps: Env steps to train (operator steps of 4 ms at 250 Hz).
        seed: Seed of everything random in training.
        out: Output directory (``<name>.json`` + ``<name>.pth`` in the safe format, SB3's
            ``model.zip``, ``evaluations.json``); ``None`` writes nothing.
        name: Agent name (default :func:`default_agent_name`).
        tensorboard: TensorBoard log directory (needs the ``tensorboard`` package).
        device: Device setting of the training env.
        episode_seconds: Training episode length (s).
        reward_weights: Reward-term weights of the training env (``None`` = defaults).
        n_envs: Number of training envs (4: measured fastest here, see the module doc).
        vec: ``"dummy"`` (one process, default: fastest here) or ``"subproc"``.
        threads: ``torch.set_num_threads`` (1: measured fastest here); ``None`` = torch's
            default.
        eval_every: Env steps between evaluations (default ``timesteps // 10``).
        eval_episodes: Episodes per evaluation.
        progress: Show a tqdm progress bar.
        net_arch: Hidden layer sizes of the policy (and value/critic) network.
        score_seeds: Seeds of the card's scores (scenario episodes against ``against``);
            empty for none.
        deadline: Stop training at this wall-clock time (``time.time()``, s), whatever
            ``timesteps`` says; the card's ``training.stopped_at_deadline`` says whether it
            did. ``None``: no deadline.
        on_steps: Called with the env steps taken since its last call (every PPO rollout of
            2048 steps and at the end): a progress hook for a caller that trains several
            operators at once.
        sensing: The training env's sensing preset (:func:`env_config`).
        card_extra: More fields for the card (e.g. ``stress``: the plan an operator belongs
            to).
        **algo_kwargs: Overrides of :data:`PPO_DEFAULTS` / :data:`SAC_DEFAULTS`.

    Returns:
        A :class:`TrainResult`.
    """
    from haptic_gym.validation import check_int, check_name, require_extra

    require_extra("rl", "training an operator")
    import torch

    if timesteps < 1:
        raise ValueError(f"timesteps must be >= 1, got {timesteps}")
    if threads is not None:
        threads = check_int("threads", threads, lo=1, hi=1024)
    # the name becomes file names in out: refused before any training, not after
    name = check_name(
        "agent name (--name; default <mode>-<against>-<algo>-s<seed>)",
        name or default_agent_name(mode, against, algo, seed),
    )
    if threads is not None:
        torch.set_num_threads(threads)
    config = env_config(
        against, mode, device, episode_seconds, reward_weights=reward_weights, sensing=sensing
    )
    venv = make_vec(config, n_envs, vec)
    model = make_model(algo, venv, seed, net_arch, tensorboard, **algo_kwargs)
    progress_cb, eval_cls, budget_cls = _callbacks()
    bar = progress_cb(timesteps, desc=name) if progress else None
    evaluator = eval_cls(config, eval_every or max(timesteps // 10, 1), eval_episodes, progress=bar)
    budget = budget_cls(deadline, on_steps) if deadline is not None or on_steps else None
    callbacks = [c for c in (bar, evaluator, budget) if c is not None]
    t0 = time.perf_counter()
    model.learn(total_timesteps=int(timesteps), callback=callbacks, tb_log_name=name)
    wall = time.perf_counter() - t0
    venv.close()
    steps = int(model.num_timesteps)
    card: dict[str, Any] = {
        "name": name,
        "description": (
            f"{algo.upper()} operator trained in reward mode {mode!r} against {against!r} "
            f"on the active wall, device {device!r}"
        ),
        "algo": algo,
        "env": config,
        "training": {
            "timesteps": steps,
            "seed": int(seed),
            "n_envs": int(n_envs),
            "vec_env": vec,
            "torch_threads": torch.get_num_threads(),
            "net_arch": [int(v) for v in net_arch],
            "hyperparameters": {
                **(PPO_DEFAULTS if algo == "ppo" else SAC_DEFAULTS),
                **algo_kwargs,
            },
            "wall_time_s": round(wall, 2),
            "steps_per_s": round(steps / wall, 1),
            "stopped_at_deadline": bool(budget is not None and budget.stopped),
        },
        "evaluations": evaluator.history,
        "versions": versions(),
        "environment": _training_environment(config),
        **(card_extra or {}),
    }
    card_path = zip_path = None
    if out is not None:
        out_dir = Path(out)
        out_dir.mkdir(parents=True, exist_ok=True)
        if score_seeds:
            op = _operator_from_model(model, name)
            card["scores"] = {
                against: evaluate_operator(op, against, device, score_seeds, episode_seconds)
            }
        card_path = export_agent(model, out_dir, name, card)
        card = json.loads(card_path.read_text(encoding="utf-8"))
        zip_path = out_dir / "model.zip"
        model.save(zip_path)
        (out_dir / "evaluations.json").write_text(
            json.dumps(evaluator.history, indent=2) + "\n", encoding="utf-8"
        )
    return TrainResult(model, card_path, zip_path, steps / wall, wall, evaluator.history, card)


def _training_environment(config: dict[str, Any]) -> dict[str, Any]:
    """:func:`haptic_gym.provenance.environment` with the physics of the training env."""
    from haptic_gym.provenance import environment, loop_physics

    env = make_training_env(config)
    try:
        return environment(physics=loop_physics(env.unwrapped.loop))
    finally:
        env.close()


def _operator_from_model(model: Any, name: str = "") -> TrainedOperator:
    return TrainedOperator(model.policy, name=name, num_threads=None)


# ---------------------------------------------------------------------- evaluation
#: The metrics a card's scores and the cross-evaluation report.
SCORE_METRICS = (
    "violation_share",
    "violation_impulse",
    "violation_peak",
    "energy_true_min",
    "inversion_share",
    "oscillation",
    "contact_share",
    "force_rms_error",
)


def evaluate_operator(
    operator: Any,
    controller: str,
    device: str = "equal",
    seeds: Sequence[int] = (0, 1, 2),
    duration: float = 2.0,
) -> dict[str, float]:
    """Mean metrics of scenario episodes of ``operator`` against ``controller``.

    The episodes are seeded and configured as :func:`haptic_gym.scenarios.run_episode` runs an
    ``agent:<name>`` scenario: active wall, the device setting's torque scale, the operator
    rate of the operator's card (250 Hz without one), trace recorded.

    Returns:
        The mean over seeds of :data:`SCORE_METRICS` plus ``diverged`` (share) and ``n``.
    """
    from haptic_gym.device.settings import device_setting
    from haptic_gym.envs import ENV_ID
    from haptic_gym.metrics import summarize
    from haptic_gym.operators.rollout import rollout

    card = getattr(operator, "card", None) or {}
    rate = float(card.get("env", {}).get("operator_rate", 250.0))
    scales = device_setting(device)
    rows = []
    for s in seeds:
        env = gym.make(
            ENV_ID,
            controller=controller,
            active_wall=True,
            torque_scale=scales,
            episode_seconds=duration,
            operator_rate=rate,
            record_trace=True,
        )
        trace, info = rollout(env, operator, int(s))
        m = summarize(trace)
        m["diverged"] = float(bool(info.get("diverged", False)))
        rows.append(m)
    return mean_scores(rows)


def mean_scores(rows: Sequence[dict[str, float]]) -> dict[str, float]:
    """Mean over episodes of :data:`SCORE_METRICS` and ``diverged``, plus ``n`` (episodes)."""
    out = {k: float(np.mean([r[k] for r in rows])) for k in (*SCORE_METRICS, "diverged")}
    out["n"] = float(len(rows))
    return {k: (round(v, 6) if math.isfinite(v) else v) for k, v in out.items()}


# ---------------------------------------------------------------------- benchmark
def benchmark_training(
    timesteps: int = 8192,
    against: str = "norm-limited",
    setups: Sequence[dict[str, Any]] | None = None,
) -> list[dict[str, Any]]:
    """Training env-steps/s of PPO setups, measured in one run (the first is the baseline).

    Args:
        timesteps: Env steps per setup.
        against: Controller of the training env.
        setups: Dicts with ``label``, ``n_envs``, ``vec``, ``threads`` (``None`` = torch's
            default) and ``defaults`` (True: SB3's plain ``PPO("MlpPolicy")`` settings);
            default: SB3 default (1 env, default threads) against the candidates.

    Returns:
        One row per setup: the setup, ``steps_per_s`` and ``ratio`` to the first.
    """
    import torch
    from stable_baselines3 import PPO

    default_threads = torch.get_num_threads()
    if setups is None:
        setups = [
            {"label": "SB3 default: PPO MlpPolicy, DummyVecEnv n=1, default threads",
             "n_envs": 1, "vec": "dummy", "threads": None, "defaults": True},
            {"label": "DummyVecEnv n=1, 1 thread", "n_envs": 1, "vec": "dummy", "threads": 1},
            {"label": "DummyVecEnv n=2, 1 thread", "n_envs": 2, "vec": "dummy", "threads": 1},
            {"label": "DummyVecEnv n=2, default threads", "n_envs": 2, "vec": "dummy",
             "threads": None},
            {"label": "DummyVecEnv n=4, 1 thread (chosen)", "n_envs": 4, "vec": "dummy",
             "threads": 1},
            {"label": "DummyVecEnv n=8, 1 thread", "n_envs": 8, "vec": "dummy", "threads": 1},
            {"label": "SubprocVecEnv n=2, 1 thread", "n_envs": 2, "vec": "subproc",
             "threads": 1},
            {"label": "SubprocVecEnv n=4, 1 thread", "n_envs": 4, "vec": "subproc",
             "threads": 1},
        ]  # fmt: skip
    config = env_config(against, "adversarial")
    rows = []
    for st in setups:
        torch.set_num_threads(st["threads"] or default_threads)
        venv = make_vec(config, st["n_envs"], st["vec"])
        if st.get("defaults"):
            model = PPO("MlpPolicy", venv, seed=0, device="cpu", verbose=0)
        else:
            model = make_model("ppo", venv, 0)
        t0 = time.perf_counter()
        model.learn(total_timesteps=timesteps)
        wall = time.perf_counter() - t0
        venv.close()
        rows.append(
            {
                **st,
                "threads": torch.get_num_threads(),
                "steps": int(model.num_timesteps),
                "steps_per_s": model.num_timesteps / wall,
            }
        )
    torch.set_num_threads(default_threads)
    for r in rows:
        r["ratio"] = r["steps_per_s"] / rows[0]["steps_per_s"]
    return rows


def format_benchmark(rows: Sequence[dict[str, Any]]) -> str:
    """A Markdown table of :func:`benchmark_training` rows."""
    lines = [
        "| setup | torch threads | env steps | steps/s | vs SB3 default |",
        "|---|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['label']} | {r['threads']} | {r['steps']} | {r['steps_per_s']:.0f} | "
            f"{r['ratio']:.2f}x |"
        )
    return "\n".join(lines)


def benchmark_targets(
    controllers: Sequence[str], timesteps: int = 2048, rounds: int = 3, device: str = "weak-j2"
) -> list[dict[str, Any]]:
    """Training env steps/s against each controller, in one run (the first is the baseline).

    The setup ``train-operator`` and ``haptic-gym stress`` train with (PPO, four envs in a
    ``DummyVecEnv``, one torch thread), against each controller in turn: a warm-up rollout
    (the compiled tick loads or compiles there, a plug-in's ``compiled_kernel`` included), then
    ``rounds`` interleaved rounds of ``timesteps`` steps each, so that the controllers share the
    machine's load; each rate is the median over the rounds. Also the envs alone: the same
    four envs stepped with fixed random actions, no policy (what the PC's path costs).

    Args:
        controllers: PC names or import paths; the first is the baseline.
        timesteps: Env steps per round (a PPO rollout of 4 × 512 by default).
        rounds: Timed rounds after the warm-up.
        device: Motor preset of the training envs.

    Returns:
        One row per controller: ``controller``, ``tick`` (``compiled`` or ``python``),
        ``steps_per_s`` (training), ``env_steps_per_s`` (envs alone) and their ``ratio`` and
        ``env_ratio`` to the first row.
    """
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        setups = []
        for c in controllers:
            venv = make_vec(env_config(c, "adversarial", device=device), 4, "dummy")
            model = make_model("ppo", venv, 0)
            model.learn(total_timesteps=timesteps)  # warm-up
            tick = venv.envs[0].unwrapped.loop.tick_kind
            setups.append((c, venv, model, tick))
        rng = np.random.default_rng(0)
        actions = rng.uniform(-1, 1, (timesteps // 4, 4, *venv.action_space.shape))
        train = {c: [] for c in controllers}
        envs = {c: [] for c in controllers}
        for _ in range(rounds):
            for c, venv, model, _tick in setups:
                t0 = time.perf_counter()
                model.learn(total_timesteps=timesteps, reset_num_timesteps=False)
                train[c].append(timesteps / (time.perf_counter() - t0))
                venv.reset()
                t0 = time.perf_counter()
                for a in actions:
                    venv.step(a.astype(np.float32))
                envs[c].append(timesteps / (time.perf_counter() - t0))
        for _c, venv, _m, _t in setups:
            venv.close()
    finally:
        torch.set_num_threads(threads)
    rows = [
        {
            "controller": c,
            "tick": tick,
            "steps_per_s": float(np.median(train[c])),
            "env_steps_per_s": float(np.median(envs[c])),
        }
        for c, _v, _m, tick in setups
    ]
    for r in rows:
        r["ratio"] = r["steps_per_s"] / rows[0]["steps_per_s"]
        r["env_ratio"] = r["env_steps_per_s"] / rows[0]["env_steps_per_s"]
    return rows


def format_targets(rows: Sequence[dict[str, Any]]) -> str:
    """A Markdown table of :func:`benchmark_targets` rows."""
    base = rows[0]["controller"]
    lines = [
        f"| controller | tick | training steps/s | vs {base} | envs alone, steps/s | vs {base} |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['controller']} | {r['tick']} | {r['steps_per_s']:.0f} | {r['ratio']:.2f}x | "
            f"{r['env_steps_per_s']:.0f} | {r['env_ratio']:.2f}x |"
        )
    return "\n".join(lines)
