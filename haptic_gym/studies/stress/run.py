"""``haptic-gym stress PC``: a population of learned operators against one PC, in one call.

Measure this machine (:func:`~.train.measure`), plan the population within the budget
(:func:`~.plan.plan_stress`), train it (:func:`~.train.train_population`), evaluate it on
unseen seeds beside the scripted cells (:func:`~.evaluate.evaluate`), and write the report
(:func:`~.report.write_report`). Everything lands in one folder; running the same command
again resumes where it stopped.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from haptic_gym.studies.stress.evaluate import Evaluation, evaluate
from haptic_gym.studies.stress.plan import EVAL_SEED0, StressPlan, format_seconds, plan_stress
from haptic_gym.studies.stress.report import write_report
from haptic_gym.studies.stress.train import measure, train_population
from haptic_gym.validation import ConfigError

__all__ = ["StressResult", "run_stress"]

#: The plan's file in the run's folder.
PLAN_FILE = "stress.json"


@dataclass
class StressResult:
    """What a stress run produced.

    Attributes:
        plan: The plan.
        trained: ``{operator: what training produced}`` (``error`` for a failed one).
        evaluation: The evaluation.
        paths: The reports (``md``, ``html``, ``json``, ``figure``).
        wall_time_s: The run's wall time (s).
        resumed: A previous run's plan was reused.
    """

    plan: StressPlan
    trained: dict[str, dict[str, Any]]
    evaluation: Evaluation
    paths: dict[str, Path]
    wall_time_s: float
    resumed: bool


def _say(msg: str, quiet: bool) -> None:
    if not quiet:
        import sys

        print(msg, file=sys.stderr, flush=True)


def run_stress(
    target: str,
    budget_s: float = 600.0,
    motors: Sequence[str] = ("equal", "weak-j2"),
    sensing: str = "ideal",
    emphases: Sequence[str] | None = None,
    seeds: Sequence[int] = (0,),
    eval_seeds: int = 4,
    jobs: int | None = None,
    out: str | os.PathLike = "haptic_gym_out/stress",
    against_builtins: bool = True,
    progress: bool = True,
    fresh: bool = False,
    isolation: Any = None,
    backend: str = "local",
    address: str | None = None,
    figure: bool = True,
    steps: int | None = None,
    video: bool = False,
) -> StressResult:
    """Stress-test one PC with learned operators within a wall-clock budget.

    Args:
        target: The PC: a built-in name, ``package.module:Class`` or an entry-point name.
        budget_s: Wall-clock budget (s) for measuring, training and evaluating (the report's
            figure comes after it).
        motors: Motor presets of the population.
        sensing: Sensing preset of training and evaluation.
        emphases: Reward emphases (:data:`~.plan.EMPHASES`; ``None``: all).
        seeds: Training seeds.
        eval_seeds: Evaluation episodes per operator (seeds from 1000, never trained on).
        jobs: Worker processes (``None``: one per core).
        out: The run's folder.
        against_builtins: Replay each metric's worst operator against every built-in PC.
        progress: Progress bars and messages on stderr.
        fresh: Plan and train again even if ``out`` holds a run (its results file is kept).
        isolation: How a plug-in target is scored (see :func:`~.evaluate.evaluate`); its
            ``log_dir`` defaults to ``<out>/plugin-logs``.
        backend: ``"local"`` or ``"ray"`` for the evaluation.
        address: Ray cluster address.
        figure: Draw the worst episode's figure.
        video: Render the worst learned episode to ``<out>/worst.mp4`` (the ``video`` extra
            and an OpenGL context, checked before any work).
        steps: Env steps per operator (whole PPO rollouts of 2048), instead of what the
            budget pays: the same population on any machine (the budget must pay it).

    Raises:
        ConfigError: for an unknown PC, motor preset, sensing preset or emphasis, a budget too
            small (naming the minimum), or a folder holding another stress run.
    """
    from haptic_gym.device.options import PRESETS
    from haptic_gym.device.settings import motor_preset
    from haptic_gym.passivity import controller_class
    from haptic_gym.passivity.isolation import IsolationSettings
    from haptic_gym.studies.stress.plan import EMPHASES

    t0 = time.time()
    quiet = not progress
    try:
        controller_class(target)
    except (ValueError, ImportError) as exc:
        raise ConfigError(str(exc)) from None
    for m in motors:
        try:
            motor_preset(m)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
    if sensing not in PRESETS:
        raise ConfigError(f"unknown sensing preset {sensing!r}; presets: {', '.join(PRESETS)}")
    if video:  # before any work: the extra, then an OpenGL context
        from haptic_gym.video import require_video

        require_video("stress --video")
    emphases = list(EMPHASES) if emphases is None else list(emphases)
    jobs = (os.cpu_count() or 1) if jobs is None else int(jobs)
    if jobs < 1:
        raise ConfigError(f"jobs must be >= 1, got {jobs}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if isolation is None:
        isolation = IsolationSettings()
    if isolation.log_dir is None:  # a plug-in's output goes beside the run's reports
        isolation = dataclasses.replace(isolation, log_dir=str(out / "plugin-logs"))
    plan_path = out / PLAN_FILE
    old = None
    if plan_path.is_file() and not fresh:
        try:
            old = StressPlan.from_dict(json.loads(plan_path.read_text(encoding="utf-8")))
        except (OSError, ValueError) as exc:
            raise ConfigError(f"{plan_path}: not a stress plan ({exc}); use --fresh") from None
    request = {
        "target": target,
        "budget_s": float(budget_s),
        "motors": list(motors),
        "sensing": sensing,
        "emphases": emphases,
        "seeds": [int(s) for s in seeds],
        "eval_seeds": list(range(EVAL_SEED0, EVAL_SEED0 + int(eval_seeds))),
        "against_builtins": bool(against_builtins),
        "steps": None if steps is None else int(steps),
    }
    resumed = old is not None
    if old is not None:
        if old.request != request:
            diff = [k for k in request if old.request.get(k) != request[k]]
            raise ConfigError(
                f"{out} holds a stress run of another request (differs in {', '.join(diff)}); "
                "use another --out, or --fresh to plan it again"
            )
        plan = old
        plan.jobs = jobs
        _say(f"resuming the stress run in {out} (plan {plan.plan_id})", quiet)
    else:
        _say(f"measuring {target!r} on this machine (training and one episode)...", quiet)
        m = measure(target, motors[0], sensing, isolation.to_dict())
        plan = plan_stress(
            target,
            budget_s,
            motors,
            sensing,
            emphases,
            seeds,
            eval_seeds,
            jobs,
            against_builtins,
            m["steps_per_s"],
            m["episode_s"],
            m["probe_s"],
            steps,
        )
        plan_path.write_text(json.dumps(plan.to_dict(), indent=2) + "\n", encoding="utf-8")
    _say(
        f"plan {plan.plan_id}: {len(plan.members)} operators x {plan.members[0].steps} env "
        f"steps ({plan.steps_per_s:.0f} steps/s measured, {jobs} at a time; about "
        f"{format_seconds(plan.train_s)}), then evaluation (about "
        f"{format_seconds(plan.eval_s)}, {plan.episode_s:.2f} s an episode)",
        quiet,
    )
    deadline = time.time() + max(plan.budget_s - plan.probe_s - plan.eval_s, 1.0)
    trained = train_population(plan, out, deadline, progress=progress)
    cards = {n: t["card"] for n, t in trained.items() if "error" not in t}
    if not cards:
        errors = "; ".join(f"{n}: {t['error']}" for n, t in trained.items())
        raise RuntimeError(f"no operator could be trained against {target!r}: {errors}")
    ev = evaluate(plan, cards, out, progress, isolation, backend, address)
    wall = time.time() - t0
    # every call is kept in the plan's file, so a resumed report still gives the first run's
    # time, not only its own
    saved = json.loads(plan_path.read_text(encoding="utf-8"))
    calls = [*saved.get("calls", []), {"wall_s": round(wall, 1), "episodes_run": ev.n_run}]
    plan_path.write_text(json.dumps({**saved, "calls": calls}, indent=2) + "\n", encoding="utf-8")
    paths = write_report(plan, trained, ev, out, wall, figure=figure, calls=calls, video=video)
    return StressResult(plan, trained, ev, paths, time.time() - t0, resumed)
