"""Scenarios: an operator, a device setting and a duration on the active wall; one episode each.

``run_episode`` is what the leaderboard, ``haptic-gym run`` and the notebook call.

Besides the scripted scenarios, every shipped trained operator (``haptic_gym.agent_zoo``, see
:mod:`haptic_gym.operators.trained`) is a scenario named ``agent:<name>``, with the device
setting and episode length it was trained with. Listing them reads only the JSON model cards;
running one needs the ``rl`` extra (torch, stable-baselines3).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from haptic_gym.operators.scripted import make_operator

#: Per-joint torque scales of the device settings (joint limits = scale × 2.24 N·m).
DEVICE_SETTINGS: dict[str, tuple[float, float, float]] = {
    "equal": (1.0, 1.0, 1.0),
    # the paper's Experiment 2: joint 2 limited to a third
    "weak-j2": (1.0, 1.0 / 3.0, 1.0),
    # unequal motors, weakest on the joint the x-slide drives hardest
    "weak-j1-strong-j3": (0.5, 1.0, 1.5),
}


@dataclass(frozen=True)
class Scenario:
    """One scripted experiment.

    Attributes:
        name: Scenario name.
        operator: Scripted operator name (:data:`haptic_gym.operators.SCRIPTED`), or
            ``agent:<name>`` for a shipped trained operator.
        duration: Default episode length (s).
        device: Default device setting (:data:`DEVICE_SETTINGS`).
        operator_kwargs: Operator parameters.
        env_kwargs: ``HapticWall-v0`` parameters (the wall is active unless set here).
        description: One line on what it shows.
    """

    name: str
    operator: str
    duration: float
    device: str = "equal"
    operator_kwargs: dict[str, Any] = field(default_factory=dict)
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    description: str = ""


SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario(
            "approach-hold",
            "approach-hold",
            2.0,
            description="reach the wall along z and hold a steady 10 N press",
        ),
        Scenario(
            "slide-anisotropic",
            "slide-anisotropic",
            3.0,
            description="Experiment 1: press, then slide along x (drives joint 1 twice as "
            "hard as joints 2 and 3)",
        ),
        Scenario(
            "weak-joint",
            "approach-hold",
            2.0,
            device="weak-j2",
            operator_kwargs={"force": 6.0},
            description="Experiment 2: approach-hold with joint 2 at a third of its torque "
            "(6 N press: the weak joint can render 11.8 N at the wall)",
        ),
        Scenario(
            "contact-compare",
            "contact-compare",
            3.0,
            description="Experiment 3: a firm 25 N press held (paper: ~17 N norm-limited, "
            "~25 N prioritized)",
        ),
        Scenario("tap", "tap", 2.0, description="repeated entering and leaving of the wall"),
        Scenario(
            "smooth-random",
            "smooth-random",
            3.0,
            description="band-limited random hand motion in and out of contact",
        ),
    )
}


#: Prefix of the scenarios (and operators) that are shipped trained agents.
AGENT_PREFIX = "agent:"
#: The scripted scenarios alone (those of suite-v0).
SCRIPTED_SCENARIOS: dict[str, Scenario] = dict(SCENARIOS)


def _agent_scenarios() -> dict[str, Scenario]:
    """``agent:<name>`` scenarios of the shipped agents (from their model cards)."""
    try:
        from haptic_gym.operators.trained import list_agents, shipped_card
    except ImportError:  # pragma: no cover - the zoo ships with the package
        return {}
    out = {}
    for name in list_agents():
        card = shipped_card(name)
        env = card.get("env", {})
        full = AGENT_PREFIX + name
        out[full] = Scenario(
            full,
            full,
            float(env.get("episode_seconds", 2.0)),
            device=str(env.get("device", "equal")),
            env_kwargs={"operator_rate": float(env.get("operator_rate", 250.0))},
            description=str(card.get("description", "")),
        )
    return out


SCENARIOS.update(_agent_scenarios())


def get_scenario(name: str) -> Scenario:
    """A scenario by name.

    Raises:
        ValueError: for an unknown name, listing the known ones.
    """
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ValueError(
            f"unknown scenario {name!r}; known scenarios: {', '.join(SCENARIOS)}"
        ) from None


def make_scenario_env(
    controller: Any,
    scenario: str,
    device: str | None = None,
    duration: float | None = None,
    observer: str = "displacement",
    **env_overrides: Any,
):
    """The env and operator of a scenario, before reset.

    Returns:
        ``(env, operator)``; the env records its trace.
    """
    from haptic_gym.envs.haptic_wall import HapticWallEnv

    sc = get_scenario(scenario)
    if sc.operator.startswith(AGENT_PREFIX):  # before the env is built: torch must import
        from haptic_gym.validation import require_extra

        require_extra("rl", f"scenario {scenario!r} (a trained agent)")
    dev = sc.device if device is None else device
    if dev not in DEVICE_SETTINGS:
        raise ValueError(f"unknown device setting {dev!r}; known: {', '.join(DEVICE_SETTINGS)}")
    kw: dict[str, Any] = {"active_wall": True, "torque_scale": DEVICE_SETTINGS[dev]}
    kw.update(sc.env_kwargs)
    kw.update(env_overrides)
    kw["episode_seconds"] = sc.duration if duration is None else float(duration)
    env = HapticWallEnv(controller=controller, observer=observer, record_trace=True, **kw)
    if sc.operator.startswith(AGENT_PREFIX):
        from haptic_gym.operators.trained import load_agent

        op = load_agent(sc.operator[len(AGENT_PREFIX) :], **sc.operator_kwargs)
    else:
        op = make_operator(
            sc.operator, dt=env.dt, hand_stiffness=env.loop.hand.stiffness, **sc.operator_kwargs
        )
    return env, op


def run_scenario(
    controller: Any,
    scenario: str,
    seed: int = 0,
    device: str | None = None,
    duration: float | None = None,
    observer: str = "displacement",
    progress: bool = False,
    **env_overrides: Any,
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Run one episode and return its per-tick trace and the last ``info``.

    Seeding: ``seed`` is split (``numpy.random.SeedSequence``) into the env's reset seed and
    the operator's generator, so the two never share a stream.
    """
    env, op = make_scenario_env(controller, scenario, device, duration, observer, **env_overrides)
    return rollout(env, op, seed, progress=progress, label=scenario)


def rollout(
    env: Any, operator: Any, seed: int = 0, progress: bool = False, label: str = ""
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """One episode of ``operator`` in ``env`` (a ``HapticWallEnv`` recording its trace).

    ``seed`` is split (``numpy.random.SeedSequence``) into the env's reset seed and the
    operator's generator, so the two never share a stream. The env is closed afterwards.

    Returns:
        The per-tick trace and the last ``info``.
    """
    env_seed, op_seed = np.random.SeedSequence(int(seed)).generate_state(2)
    obs, info = env.reset(seed=int(env_seed))
    operator.reset(np.random.default_rng(int(op_seed)))
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=env.max_steps, unit="step", desc=label, leave=False)
    state = None
    for k in range(env.max_steps):
        action, state = operator.predict(obs, state, k == 0, True)
        obs, _r, terminated, truncated, info = env.step(action)
        if bar is not None:
            bar.update()
        if terminated or truncated:
            break
    if bar is not None:
        bar.close()
    trace = env.loop.trace
    env.close()
    return trace, info


def run_episode(
    controller: Any = "prioritized-box",
    scenario: str = "approach-hold",
    seed: int = 0,
    device: str | None = None,
    duration: float | None = None,
    observer: str = "displacement",
    **env_overrides: Any,
) -> dict[str, float]:
    """One scored episode: :func:`haptic_gym.metrics.summarize` of its trace, plus
    ``diverged`` (0/1), ``ticks`` and ``wall_time_s``.

    Raises:
        ValueError: for an unknown controller, scenario or device setting.
    """
    from haptic_gym.metrics import summarize

    t0 = time.perf_counter()
    trace, info = run_scenario(
        controller, scenario, seed, device, duration, observer, **env_overrides
    )
    out = summarize(trace)
    out["diverged"] = float(bool(info.get("diverged", False)))
    out["ticks"] = float(len(trace["t"]))
    out["wall_time_s"] = time.perf_counter() - t0
    return out
