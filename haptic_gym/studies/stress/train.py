"""Train a stress run's population: measure this machine first, then every operator on its own
core, resuming the ones a previous run finished.

Each operator trains in a worker process (spawned, one torch thread, four envs in one
``DummyVecEnv``: :func:`haptic_gym.operators.training.train_operator`'s measured default) and
writes its card and weights to ``<out>/agents/<name>/``. The card's ``stress`` field names the
plan it belongs to; a rerun of the same command skips the operators whose card names this
plan. A plug-in PC is trained against in the worker's own process (``stress`` is for your own
PC); its scoring later runs behind the process boundary like any leaderboard entry.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import queue as queue_mod
import sys
import time
from collections.abc import Mapping
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import asdict
from pathlib import Path
from typing import Any

from haptic_gym.studies.stress.plan import (
    EMPHASES,
    ROLLOUT,
    SLACK,
    Member,
    StressPlan,
    format_seconds,
)

__all__ = ["card_path", "measure", "train_population", "trained_card"]

_QUEUE: Any = None  # the worker's progress queue (set by _init)
#: What a training worker may spend before its first env step (s), beyond its planned time.
STARTUP_S = 60.0


def card_path(out: Path, name: str) -> Path:
    """Where an operator's card is written: ``<out>/agents/<name>/<name>.json``."""
    return Path(out) / "agents" / name / f"{name}.json"


def trained_card(out: Path, member: Member, plan_id: str) -> dict[str, Any] | None:
    """The card of an operator a run of this plan finished, or ``None``."""
    p = card_path(out, member.name)
    if not p.is_file() or not p.with_suffix(".pth").is_file():
        return None
    try:
        card = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return card if (card.get("stress") or {}).get("plan_id") == plan_id else None


def measure(target: str, motors: str, sensing: str, isolation: Mapping[str, Any]) -> dict:
    """What a stress plan is sized from, measured now in this process: the wall time of one
    scored 2 s episode the way the evaluation runs it (twice: the first loads the compiled
    tick), and PPO training env steps per second against ``target`` (one rollout of 2048
    steps, the unit of training).

    Returns:
        ``{"steps_per_s", "episode_s", "probe_s"}`` (``probe_s``: what measuring cost, s).

    Raises:
        ConfigError: the PC cannot run an episode (the episode's error).
    """
    from haptic_gym.harness.episode import Episode, run_one
    from haptic_gym.operators.training import train_operator

    t0 = time.perf_counter()
    ep = Episode("stress", target, "approach-hold", motors, 0, 2.0, sensing).to_dict()
    for _ in range(2):
        rec = run_one({**ep, "isolation": dict(isolation)})
        if rec.get("error"):
            from haptic_gym.validation import ConfigError

            raise ConfigError(f"{target!r} cannot run an episode: {rec['error']}")
    _warm_training_env(target, motors, sensing)
    res = train_operator(
        target,
        timesteps=ROLLOUT,
        n_envs=4,
        eval_every=10 * ROLLOUT,
        eval_episodes=1,
        out=None,
        progress=False,
        score_seeds=(),
        device=motors,
        sensing=sensing,
    )
    return {
        "steps_per_s": float(res.steps_per_s),
        "episode_s": float(rec["wall_time_s"]),
        "probe_s": time.perf_counter() - t0,
    }


def _warm_training_env(target: str, motors: str, sensing: str) -> None:
    """One step of a training env against ``target`` in this process, before the timed rollout:
    the scored episodes above ran a plug-in behind the process boundary, so its in-process
    compiled tick (a ``compiled_kernel``'s, compiled once per process, about 8 s) would
    otherwise be compiled inside the timing and the plan sized on a fraction of the real rate."""
    import numpy as np

    from haptic_gym.operators.training import env_config, make_vec

    venv = make_vec(env_config(target, "adversarial", device=motors, sensing=sensing), 1)
    try:
        venv.reset()
        venv.step(np.zeros((1, *venv.action_space.shape), dtype=np.float32))
    finally:
        venv.close()


def _init(q: Any) -> None:
    global _QUEUE
    _QUEUE = q


def _tell(name: str, n: int) -> None:
    if _QUEUE is not None:
        _QUEUE.put((name, int(n)))


def _train_one(
    member: dict[str, Any], plan: dict[str, Any], out: str, deadline: float, after: int
) -> dict:
    """Worker: train one operator (:func:`train_operator`) and write its card.

    Its deadline is its fair share of the time left: ``after`` operators start after it, so
    with ``jobs`` training at once the time to ``deadline`` is shared by ``1 + after // jobs``
    waves (an operator that runs slower than measured is cut, not the last ones alone); and at
    most twice its planned time plus :data:`STARTUP_S` (a new process imports torch, loads the
    compiled tick and builds its envs before the first step).
    """
    import functools

    from haptic_gym.operators.training import train_operator

    m = Member(**member)
    emph = EMPHASES[m.emphasis]
    now = time.time()
    waves = 1 + after // max(int(plan["jobs"]), 1)
    own = min(
        now + (deadline - now) / waves,
        now + STARTUP_S + 2.0 * SLACK * m.steps / max(plan["steps_per_s"], 1.0),
    )
    t0 = time.perf_counter()
    res = train_operator(
        plan["target"],
        algo="ppo",
        mode=emph.mode,
        timesteps=m.steps,
        seed=m.seed,
        out=str(card_path(Path(out), m.name).parent),
        name=m.name,
        device=m.motors,
        sensing=plan["sensing"],
        reward_weights=dict(emph.weights) or None,
        n_envs=4,
        threads=1,
        eval_episodes=1,
        progress=False,
        score_seeds=(),
        deadline=min(deadline, own),
        on_steps=functools.partial(_tell, m.name),
        card_extra={
            "stress": {
                "plan_id": plan["plan_id"],
                "target": plan["target"],
                "emphasis": m.emphasis,
                "emphasis_means": emph.what,
                "motors": m.motors,
                "sensing": plan["sensing"],
                "planned_steps": m.steps,
            }
        },
    )
    return {
        "name": m.name,
        "card": str(res.card_path),
        "steps": int(res.card["training"]["timesteps"]),
        "wall_s": time.perf_counter() - t0,
        "stopped_at_deadline": bool(res.card["training"].get("stopped_at_deadline")),
    }


def train_population(
    plan: StressPlan, out: Path, deadline: float, progress: bool = True
) -> dict[str, dict[str, Any]]:
    """Train every operator of ``plan`` not yet trained, ``plan.jobs`` at a time.

    Args:
        plan: The plan (its ``members``).
        out: The run's folder.
        deadline: Wall-clock time (``time.time()``, s) by which training must stop, to leave
            the evaluation its share of the budget.
        progress: A tqdm bar over the env steps, with the budget left, on stderr.

    Returns:
        ``{name: {"card", "steps", "wall_s", "stopped_at_deadline", "reused"}}`` for the
        operators that have a card, and ``{"error": message}`` for those whose training failed
        (a worker that died, a PC that raised).
    """
    pid = plan.plan_id
    done: dict[str, dict[str, Any]] = {}
    todo = []
    for m in plan.members:
        card = trained_card(out, m, pid)
        if card is None:
            todo.append(m)
        else:
            done[m.name] = {
                "card": str(card_path(out, m.name)),
                "steps": int(card["training"]["timesteps"]),
                "wall_s": float(card["training"]["wall_time_s"]),
                "stopped_at_deadline": bool(card["training"].get("stopped_at_deadline")),
                "reused": True,
            }
    if not todo:
        return done
    bar = None
    if progress:
        from tqdm import tqdm

        total = sum(m.steps for m in plan.members)
        bar = tqdm(
            total=total,
            initial=sum(m.steps for m in plan.members if m.name in done),
            unit="step",
            desc=f"stress {plan.target}: training {len(todo)} operators",
            dynamic_ncols=True,
            file=sys.stderr,
        )
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    plan_d = {**plan.to_dict(), "plan_id": pid}
    futures: dict[Future, Member] = {}
    try:
        with ProcessPoolExecutor(
            max_workers=max(1, plan.jobs), mp_context=ctx, initializer=_init, initargs=(q,)
        ) as pool:
            for i, m in enumerate(todo):
                after = len(todo) - 1 - i
                futures[pool.submit(_train_one, asdict(m), plan_d, str(out), deadline, after)] = m
            pending = set(futures)
            while pending:
                finished, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
                _drain(q, bar, deadline)
                for f in finished:
                    m = futures[f]
                    try:
                        r = f.result()
                    except Exception as exc:  # the operator failed; the others go on
                        done[m.name] = {"error": f"{type(exc).__name__}: {exc}"}
                    else:
                        r.pop("name")
                        done[m.name] = {**r, "reused": False}
            _drain(q, bar, deadline)
    finally:
        if bar is not None:
            bar.close()
    return done


def _drain(q: Any, bar: Any, deadline: float) -> None:
    """Move the workers' step counts onto the bar."""
    n = 0
    while True:
        try:
            _, k = q.get_nowait()
        except queue_mod.Empty:
            break
        n += k
    if bar is not None:
        if n:
            bar.update(n)
        bar.set_postfix_str(f"training budget left {format_seconds(deadline - time.time())}")
