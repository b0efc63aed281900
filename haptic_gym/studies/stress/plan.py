"""The plan of a stress run: who is trained, for how long, on what, and what the budget pays.

A stress run (``haptic-gym stress PC``) trains a population of operators against one PC, each
with a reward *emphasis* (:data:`EMPHASES`), a motor preset and a seed, then evaluates them on
seeds they never trained on. The plan splits the wall-clock budget between the two from what
this machine measured a moment before (:func:`measure`): env steps per second of PPO training
against the PC, and the seconds one scored episode costs. It is written to
``<out>/stress.json`` first, so an interrupted run resumes with the same steps per operator.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

from haptic_gym.validation import ConfigError

__all__ = [
    "EMPHASES",
    "METRICS",
    "MIN_STEPS",
    "Emphasis",
    "Member",
    "StressPlan",
    "format_seconds",
    "parse_budget",
    "plan_stress",
]

#: PPO's rollout over the four training envs (:data:`haptic_gym.operators.training.
#: PPO_DEFAULTS`): steps per operator are whole rollouts.
ROLLOUT = 2048
#: The fewest env steps an operator is trained for (two PPO updates); a budget that cannot pay
#: this for every operator, and the evaluation, is refused with the minimum.
MIN_STEPS = 2 * ROLLOUT
#: Seeds of the evaluation episodes start here: the training envs are reset with the
#: operator's seed + 0..3 once and then draw from their own generators, and the training's
#: own periodic evaluation uses 10 000 and up.
EVAL_SEED0 = 1000
#: Headroom on the measured costs when the budget is split (a loaded host varies).
SLACK = 1.25


@dataclass(frozen=True)
class Emphasis:
    """A reward emphasis: the env's reward mode and the weights that change.

    Attributes:
        mode: ``HapticWall-v0`` reward mode (``"adversarial"`` or ``"anisotropic"``).
        weights: Reward-term weights over the mode's defaults.
        metric: The metric it hunts (a key of :data:`METRICS`).
        what: One line on what it rewards.
    """

    mode: str
    weights: Mapping[str, float]
    metric: str
    what: str


#: The reward emphases, by name. Force error has no reward term of its own; the explorer's
#: contact diversity (slides that load one joint) is what found the largest force errors.
EMPHASES: dict[str, Emphasis] = {
    "violations": Emphasis(
        "adversarial",
        {"violation": 4.0, "violation_ticks": 4.0},
        "violation_share",
        "torque commanded over a motor's limit (excess and ticks, x4)",
    ),
    "energy": Emphasis(
        "adversarial", {"energy": 4.0}, "energy_true_min", "a new true-energy minimum (x4)"
    ),
    "pulling": Emphasis(
        "adversarial", {"inversion": 4.0}, "inversion_share", "a command pulling into the wall (x4)"
    ),
    "chatter": Emphasis(
        "adversarial",
        {"oscillation": 4.0},
        "chatter_share",
        "the normal force changing from step to step in contact (x4)",
    ),
    "force": Emphasis(
        "adversarial",
        {"force_error": 4.0},
        "force_rms_error",
        "the rendered force off the wall's reference in contact (weight 0 -> 4)",
    ),
    "explore": Emphasis(
        "anisotropic",
        {},
        "force_rms_error",
        "contact, one dominant joint and new contact points (the anisotropic explorer)",
    ),
}

#: The metrics a stress report compares: ``name -> (worse, label, unit, scale)``: ``worse`` is
#: the direction of a worse value, ``scale`` turns the metric into the unit shown.
METRICS: dict[str, tuple[str, str, str, float]] = {
    "violation_share": ("higher", "limit violations", "% ticks", 100.0),
    "inversion_share": ("higher", "pulling", "% contact", 100.0),
    "energy_true_min": ("lower", "true energy minimum", "mJ", 1000.0),
    "chatter_share": ("higher", "chatter", "% contact", 100.0),
    "force_rms_error": ("higher", "force RMS error", "N", 1.0),
}


@dataclass(frozen=True)
class Member:
    """One operator of the population.

    Attributes:
        name: Agent name (its card is ``<out>/agents/<name>/<name>.json``).
        emphasis: A key of :data:`EMPHASES`.
        motors: Motor preset it trains and is evaluated on.
        seed: Training seed.
        steps: Env steps to train (whole PPO rollouts).
    """

    name: str
    emphasis: str
    motors: str
    seed: int
    steps: int


@dataclass
class StressPlan:
    """What a stress run does (``<out>/stress.json``).

    Attributes:
        target: The PC (built-in name, ``package.module:Class`` or an entry-point name).
        budget_s: The wall-clock budget (s).
        motors: Motor presets of the population.
        sensing: Sensing preset of training and evaluation.
        emphases: Reward emphases of the population.
        seeds: Training seeds.
        eval_seeds: Seeds of the evaluation episodes (never trained on).
        jobs: Worker processes.
        against_builtins: Evaluate the worst operators against every built-in PC too.
        steps_per_s: Measured training env steps per second against the target, one process.
        episode_s: Measured wall time of one scored 2 s episode against the target (s).
        probe_s: What the measurement cost (s).
        eval_s: Planned evaluation time (s).
        train_s: Planned training time (s).
        members: The population.
        minimum_s: The smallest budget that pays :data:`MIN_STEPS` (or ``steps``) per
            operator and the evaluation at the measured costs (s).
        steps: The steps per operator asked for (``None``: what the budget pays).
    """

    target: str
    budget_s: float
    motors: list[str]
    sensing: str
    emphases: list[str]
    seeds: list[int]
    eval_seeds: list[int]
    jobs: int
    against_builtins: bool
    steps_per_s: float
    episode_s: float
    probe_s: float
    eval_s: float
    train_s: float
    members: list[Member] = field(default_factory=list)
    minimum_s: float = 0.0
    steps: int | None = None

    @property
    def request(self) -> dict[str, Any]:
        """What the user asked for (a resumed run must ask for the same)."""
        return {
            "target": self.target,
            "budget_s": self.budget_s,
            "motors": list(self.motors),
            "sensing": self.sensing,
            "emphases": list(self.emphases),
            "seeds": list(self.seeds),
            "eval_seeds": list(self.eval_seeds),
            "against_builtins": self.against_builtins,
            "steps": self.steps,
        }

    @property
    def plan_id(self) -> str:
        """SHA-256 (12 hex digits) of the request and the population: an operator's card
        names the plan it was trained for."""
        blob = json.dumps(
            {"request": self.request, "members": [asdict(m) for m in self.members]},
            sort_keys=True,
        )
        return hashlib.sha256(blob.encode()).hexdigest()[:12]

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (``stress.json``)."""
        d = asdict(self)
        d["plan_id"] = self.plan_id
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> StressPlan:
        """Read :meth:`to_dict`'s form back.

        Raises:
            ValueError: for a dict that is not a stress plan.
        """
        try:
            skip = ("members", "minimum_s", "steps")
            kw = {k: d[k] for k in cls.__dataclass_fields__ if k not in skip}
            members = [Member(**m) for m in d["members"]]
        except (KeyError, TypeError) as exc:
            raise ValueError(f"not a stress plan: {exc}") from None
        return cls(
            **kw,
            members=members,
            minimum_s=float(d.get("minimum_s", 0.0)),
            steps=d.get("steps"),
        )


_UNITS = {"s": 1.0, "m": 60.0, "h": 3600.0}


def parse_budget(text: str | float) -> float:
    """A budget in seconds from ``"10m"``, ``"90s"``, ``"1h30m"``, ``"2h"`` or a number of
    seconds.

    Raises:
        ConfigError: naming the bad value and what was expected.
    """
    expected = "a duration such as 10m, 90s, 1h30m or a number of seconds, > 0"
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        sec = float(text)
    else:
        t = str(text).strip().lower().replace(" ", "")
        if re.fullmatch(r"\d+(\.\d+)?", t):
            sec = float(t)
        else:
            parts = re.findall(r"(\d+(?:\.\d+)?)([hms])", t)
            if not parts or "".join(a + b for a, b in parts) != t:
                raise ConfigError(f"--budget must be {expected}, got {text!r}")
            sec = sum(float(a) * _UNITS[b] for a, b in parts)
    if not math.isfinite(sec) or sec <= 0 or sec > 7 * 24 * 3600:
        raise ConfigError(f"--budget must be {expected} and at most 7 days, got {text!r}")
    return sec


def format_seconds(sec: float) -> str:
    """``"9m 05s"`` / ``"42s"`` / ``"1h 02m"``."""
    sec = max(0.0, float(sec))
    if sec < 60:
        return f"{sec:.0f}s"
    m, s = divmod(round(sec), 60)
    if m < 60:
        return f"{m}m {s:02d}s"
    h, m = divmod(m, 60)
    return f"{h}h {m:02d}m"


def member_name(target: str, emphasis: str, motors: str, seed: int) -> str:
    """``stress-<pc>-<emphasis>-<motors>-s<seed>``, the PC spec made a valid name."""
    pc = re.sub(r"[^A-Za-z0-9_-]+", "-", target).strip("-") or "pc"
    return f"stress-{pc}-{emphasis}-{motors}-s{int(seed)}"


def scripted_cells(motors: Sequence[str]) -> list[dict[str, Any]]:
    """The reference suite's scripted entries (its ``agent:`` cells left out) on these motor
    presets: what a learned operator is measured against."""
    from haptic_gym.leaderboard.suite import DEFAULT_SUITE, suite_path

    data = json.loads(suite_path(DEFAULT_SUITE).read_text(encoding="utf-8"))
    return [
        dict(e)
        for e in data["entries"]
        if not str(e["scenario"]).startswith("agent:") and e["device"] in motors
    ]


def eval_episodes(plan: StressPlan, n_members: int | None = None) -> dict[str, int]:
    """Episodes the evaluation runs (before anything is reused): ``scripted``, ``agents`` and
    ``builtins`` (the worst operators against the other built-ins)."""
    from haptic_gym.passivity import BUILTIN

    n = len(plan.members) if n_members is None else n_members
    pcs = 1 if plan.target == "none" else 2  # the target and none, the gate's reference
    scripted = sum(len(e["seeds"]) for e in scripted_cells(plan.motors)) * pcs
    agents = n * len(plan.eval_seeds) * pcs
    others = len([b for b in BUILTIN if b not in (plan.target, "none")])
    worst = min(n, len(METRICS))
    builtins = worst * len(plan.eval_seeds) * others if plan.against_builtins else 0
    return {"scripted": scripted, "agents": agents, "builtins": builtins}


def plan_stress(
    target: str,
    budget_s: float,
    motors: Sequence[str],
    sensing: str,
    emphases: Sequence[str],
    seeds: Sequence[int],
    n_eval_seeds: int,
    jobs: int,
    against_builtins: bool,
    steps_per_s: float,
    episode_s: float,
    probe_s: float,
    steps: int | None = None,
) -> StressPlan:
    """Split the budget: the evaluation first (every planned episode at the measured cost,
    over ``jobs`` workers, with :data:`SLACK`), the rest to training in whole PPO rollouts,
    the same for every operator.

    Args:
        steps: Train every operator this many env steps (rounded up to whole rollouts)
            instead of what the budget pays: the same operators on any machine; the budget
            must still pay them.

    Raises:
        ConfigError: for an unknown emphasis (listing them), no operator, or a budget too small
            for :data:`MIN_STEPS` per operator and the evaluation (naming the minimum).
    """
    bad = [e for e in emphases if e not in EMPHASES]
    if bad:
        raise ConfigError(f"unknown emphasis {bad[0]!r}; emphases: {', '.join(EMPHASES)}")
    if not emphases or not motors or not seeds:
        raise ConfigError("a stress run needs at least one emphasis, motor preset and seed")
    plan = StressPlan(
        target=target,
        budget_s=float(budget_s),
        motors=list(motors),
        sensing=sensing,
        emphases=list(emphases),
        seeds=[int(s) for s in seeds],
        eval_seeds=list(range(EVAL_SEED0, EVAL_SEED0 + int(n_eval_seeds))),
        jobs=int(jobs),
        against_builtins=bool(against_builtins),
        steps_per_s=float(steps_per_s),
        episode_s=float(episode_s),
        probe_s=float(probe_s),
        eval_s=0.0,
        train_s=0.0,
        steps=None if steps is None else int(steps),
    )
    combos = [(e, m, s) for s in plan.seeds for m in plan.motors for e in plan.emphases]
    n = len(combos)
    eps = eval_episodes(plan, n)
    # an agent's episode costs more than a scripted one (the policy's forward pass)
    from haptic_gym.leaderboard.plan import AGENT_COST

    cost = (eps["scripted"] + AGENT_COST * (eps["agents"] + eps["builtins"])) * episode_s
    plan.eval_s = SLACK * cost / max(plan.jobs, 1)
    train_s = plan.budget_s - plan.probe_s - plan.eval_s
    waves = math.ceil(n / max(plan.jobs, 1))  # operators train `jobs` at a time
    per_op = train_s / waves
    paid = int(per_op * steps_per_s / SLACK) // ROLLOUT * ROLLOUT
    asked = None if steps is None else max(MIN_STEPS, -(-int(steps) // ROLLOUT) * ROLLOUT)
    floor = MIN_STEPS if asked is None else asked
    need = plan.probe_s + plan.eval_s + waves * SLACK * floor / steps_per_s
    steps = paid if asked is None else (asked if paid >= asked else 0)
    if steps < MIN_STEPS:
        raise ConfigError(
            f"--budget {format_seconds(budget_s)} is too small for {n} operators against "
            f"{target!r}: it needs at least {format_seconds(math.ceil(need))} (measured here: "
            f"{steps_per_s:.0f} training env steps/s, {episode_s:.2f} s an episode; "
            f"{floor} steps per operator, {sum(eps.values())} evaluation episodes on "
            f"{plan.jobs} workers). Raise --budget, or train fewer operators (--emphases, "
            "--motors, --seeds)."
        )
    plan.train_s = waves * SLACK * steps / steps_per_s
    plan.minimum_s = need
    plan.members = [Member(member_name(target, e, m, s), e, m, s, steps) for e, m, s in combos]
    return plan
