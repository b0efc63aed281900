"""``haptic-gym train-operator`` and ``haptic-gym eval-operator``.

Added to the main parser by :func:`add_train_parser` (see :mod:`haptic_gym.cli`).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from haptic_gym.validation import (
    MAX_RECORDED_SECONDS,
    ConfigError,
    arg_choice_list,
    arg_float,
    arg_int,
    arg_name,
    arg_out_dir,
    arg_seeds,
    check_float,
    require_extra,
)

#: Largest ``--timesteps``, ``--n-envs``, ``--threads`` and ``--eval-episodes``.
MAX_TIMESTEPS = 10**9
MAX_ENVS = 64
MAX_THREADS = 1024
MAX_EVAL_EPISODES = 1000


def _check_controllers(names: list[str]) -> None:
    """Every controller name resolves (before any episode runs)."""
    from haptic_gym.passivity import controller_class

    for n in names:
        controller_class(n)


def _check_device(device: str | None) -> None:
    from haptic_gym.device.settings import device_setting

    if device is not None:
        try:
            device_setting(device)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None


def _scenario_scores(
    scenario: str,
    controller: str,
    seeds: list[int],
    device: str | None = None,
    duration: float | None = 2.0,
) -> dict[str, float]:
    """Mean scores (:func:`~haptic_gym.operators.training.mean_scores`) of
    :func:`haptic_gym.scenarios.run_episode` over ``seeds``; ``None``: the scenario's own
    device setting or length (s)."""
    from haptic_gym.operators.training import mean_scores
    from haptic_gym.scenarios import run_episode

    return mean_scores([run_episode(controller, scenario, int(s), device, duration) for s in seeds])


def _weights(items: list[str]) -> dict[str, float]:
    from haptic_gym.envs.haptic_wall import REWARD_TERMS

    weights = {}
    for item in items:
        term, sep, val = item.partition("=")
        term = term.strip()
        if not sep:
            raise ConfigError(f"--weight takes TERM=VALUE, got {item!r}")
        if term not in REWARD_TERMS:
            raise ConfigError(f"--weight: unknown reward term {term!r}; terms are {REWARD_TERMS}")
        try:
            num: object = float(val)
        except ValueError:
            num = val
        weights[term] = check_float(f"--weight {term}", num)
    return weights


def _train(args: argparse.Namespace) -> int:
    require_extra("rl", "train-operator")
    from haptic_gym.operators.training import (
        benchmark_training,
        default_agent_name,
        format_benchmark,
        train_operator,
    )
    from haptic_gym.validation import check_name

    _check_controllers([args.against])
    _check_device(args.device)
    if args.benchmark:
        rows = benchmark_training(timesteps=args.timesteps, against=args.against)
        print(format_benchmark(rows))
        return 0
    if args.out is None:
        raise ConfigError("--out is required (the folder the agent is written to)")
    weights = _weights(args.weight)
    check_name(
        "agent name (--name; default <mode>-<against>-<algo>-s<seed>)",
        args.name or default_agent_name(args.mode, args.against, args.algo, args.seed),
    )
    res = train_operator(
        args.against,
        algo=args.algo,
        mode=args.mode,
        timesteps=args.timesteps,
        seed=args.seed,
        out=args.out,
        name=args.name,
        tensorboard=args.tensorboard,
        device=args.device,
        episode_seconds=args.episode_seconds,
        reward_weights=weights or None,
        n_envs=args.n_envs,
        vec=args.vec,
        threads=None if args.threads == 0 else args.threads,
        eval_every=args.eval_every,
        eval_episodes=args.eval_episodes,
        progress=not args.no_progress,
    )
    print(
        f"trained {res.card.get('name')}: {res.steps_per_s:.0f} env steps/s, "
        f"{res.wall_time_s:.0f} s; card {res.card_path}"
    )
    if res.evaluations:
        print("last evaluation: " + json.dumps(res.evaluations[-1]))
    for pc, scores in res.card.get("scores", {}).items():
        print(f"scores against {pc}: " + json.dumps(scores))
    return 0


def _eval(args: argparse.Namespace) -> int:
    from haptic_gym.operators.trained import agent_card, load_operator
    from haptic_gym.operators.training import evaluate_operator
    from haptic_gym.scenarios import AGENT_PREFIX, scenario_names

    seeds = args.seeds
    pcs = args.controllers
    _check_controllers(pcs)
    _check_device(args.device)
    name = args.operator
    known = scenario_names()
    if name not in known and AGENT_PREFIX + name in known:
        name = AGENT_PREFIX + name
    if name not in known and not Path(name).exists():
        raise ConfigError(
            f"unknown operator {name!r}: not a scenario, a shipped agent or an existing card "
            f"or zip; scenarios: {', '.join(known)}"
        )
    if args.write_card and not name.startswith(AGENT_PREFIX):
        raise ConfigError(
            f"--write-card needs a shipped agent, got {args.operator!r} (a scenario or a file)"
        )
    if name not in known and Path(name).suffix == ".json":
        agent_card(name)  # a bad card field is named in one line, with or without the extra
    if name not in known or name.startswith(AGENT_PREFIX):
        require_extra("rl", "eval-operator of a trained agent or checkpoint")
    out = {}
    if name in known:  # a scripted scenario or a shipped agent: run_episode
        for pc in pcs:
            out[pc] = _scenario_scores(name, pc, seeds, args.device, args.duration)
    else:  # a file: a card .json (safe) or an SB3 .zip (needs --trust-checkpoint)
        op = load_operator(name, trust=args.trust_checkpoint)
        for pc in pcs:
            out[pc] = evaluate_operator(op, pc, args.device or "equal", seeds, args.duration)
    if args.write_card:
        path = write_card_scores(
            name[len(AGENT_PREFIX) :], out, pcs, seeds, args.duration, device=args.device
        )
        print(f"scores written to {path}")
    if args.json:
        print(json.dumps({"operator": name, "seeds": seeds, "scores": out}, indent=2))
        return 0
    keys = list(next(iter(out.values())))
    print(f"{name}, seeds {seeds}")
    print("| controller | " + " | ".join(keys) + " |")
    print("|---|" + "---:|" * len(keys))
    for pc, m in out.items():
        print(f"| {pc} | " + " | ".join(f"{m[k]:.4g}" for k in keys) + " |")
    return 0


def scores_protocol(
    name: str, controllers: list[str], seeds: list[int], duration: float, device: str = "equal"
) -> str:
    """The sentence a card's ``scores_protocol`` holds: how its ``scores`` were made (on the
    agent scenario's motor preset, ``device``)."""
    return (
        f"haptic_gym.scenarios.run_episode(pc, 'agent:{name}', seed, duration={duration:g}) on "
        f"the active wall, device {device!r}, mean over seeds {', '.join(map(str, seeds))} "
        f"(haptic-gym eval-operator {name} --controllers {','.join(controllers)} --write-card)"
    )


def write_card_scores(
    name: str,
    scores: dict[str, dict[str, float]],
    controllers: list[str],
    seeds: list[int],
    duration: float,
    device: str | None = None,
) -> Path:
    """Replace a shipped agent's card ``scores`` with ``scores`` (the whole matrix row).

    The card also gets ``scores_protocol`` (:func:`scores_protocol`) and
    ``scores_environment`` (:func:`haptic_gym.provenance.environment` with the physics of an
    ``agent:<name>`` scenario's env), so a card says which physics its numbers hold for. The
    weights and their SHA-256 are not touched.

    Args:
        name: Shipped agent name (``haptic_gym.agent_zoo``).
        scores: ``{controller: mean scores}`` from :func:`_scenario_scores`.
        controllers: The controllers, in the order of the scores.
        seeds: Seeds of the episodes.
        duration: Episode length (s).
        device: The motor preset the scores were made on (``None``: the agent scenario's,
            its card's ``env.device``).

    Returns:
        The card's path.
    """
    import gymnasium as gym

    from haptic_gym.envs import ENV_ID
    from haptic_gym.operators.trained import shipped_card, shipped_card_path
    from haptic_gym.provenance import environment, loop_physics

    card = shipped_card(name)
    env = gym.make(ENV_ID, active_wall=True)
    try:
        physics = loop_physics(env.unwrapped.loop)
    finally:
        env.close()
    card["scores"] = {pc: scores[pc] for pc in controllers}
    device = device or str(card.get("env", {}).get("device", "equal"))
    card["scores_protocol"] = scores_protocol(name, controllers, seeds, duration, device)
    card["scores_environment"] = environment(physics=physics)
    path = shipped_card_path(name)
    path.write_text(json.dumps(card, indent=2) + "\n", encoding="utf-8")
    return path


def add_train_parser(sub: argparse._SubParsersAction) -> None:
    """Add ``train-operator`` and ``eval-operator`` to the ``haptic-gym`` subparsers."""
    t = sub.add_parser(
        "train-operator",
        help="train an RL operator (adversary / anisotropic explorer) against a PC",
        description="Train a PPO or SAC operator on HapticWall-v0 (active wall) against one "
        "passivity controller and write it in the safe format (card .json + .pth), plus "
        "SB3's model.zip and evaluations.json.",
    )
    t.add_argument("--against", required=True, help="passivity controller to train against")
    t.add_argument("--algo", default="ppo", choices=["ppo", "sac"])
    t.add_argument("--mode", default="adversarial", choices=["adversarial", "anisotropic"])
    t.add_argument(
        "--timesteps",
        type=arg_int(1, MAX_TIMESTEPS),
        default=100_000,
        help="env steps (4 ms each)",
    )
    t.add_argument("--seed", type=arg_int(0, 2**32 - 1), default=0)
    t.add_argument("--out", type=arg_out_dir, default=None, help="output directory")
    t.add_argument(
        "--name",
        type=arg_name,
        default=None,
        help="agent name: letters, digits, - and _ (default <mode>-<pc>-<algo>-s<seed>)",
    )
    t.add_argument("--tensorboard", default=None, help="TensorBoard log directory")
    t.add_argument("--device", default="equal", help="motor preset of the training env")
    t.add_argument(
        "--episode-seconds",
        type=arg_float(0.0, MAX_RECORDED_SECONDS, lo_open=True, unit="s"),
        default=2.0,
        help="episode length (s)",
    )
    t.add_argument(
        "--n-envs", type=arg_int(1, MAX_ENVS), default=4, help="training envs (default 4)"
    )
    t.add_argument(
        "--weight",
        action="append",
        default=[],
        metavar="TERM=W",
        help="reward-term weight, e.g. --weight violation=2 (repeatable)",
    )
    t.add_argument("--vec", default="dummy", choices=["dummy", "subproc"])
    t.add_argument(
        "--threads",
        type=arg_int(0, MAX_THREADS),
        default=1,
        help="torch threads (0 = torch default)",
    )
    t.add_argument(
        "--eval-every",
        type=arg_int(1, MAX_TIMESTEPS),
        default=None,
        help="env steps between evaluations",
    )
    t.add_argument("--eval-episodes", type=arg_int(1, MAX_EVAL_EPISODES), default=2)
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.add_argument(
        "--benchmark",
        action="store_true",
        help="measure training env-steps/s of the vec-env/thread setups instead of training",
    )
    t.set_defaults(func=_train)

    e = sub.add_parser(
        "eval-operator",
        help="score an operator (agent, scenario or checkpoint) against PCs",
        description="Run episodes of an operator against passivity controllers and print the "
        "mean metrics over the seeds: a shipped agent name, a scenario name (scripted or "
        "agent:<name>, via run_episode), a card .json (safe) or an SB3 .zip (unpickles; "
        "refused without --trust-checkpoint).",
    )
    e.add_argument("operator", help="agent or scenario name, card .json, or SB3 .zip")
    e.add_argument(
        "--controllers",
        type=arg_choice_list(),
        default="prioritized-box",
        help="comma-separated PCs",
    )
    e.add_argument(
        "--device", default=None, help="motor preset (default: the scenario's, or equal)"
    )
    e.add_argument(
        "--duration",
        type=arg_float(0.0, MAX_RECORDED_SECONDS, lo_open=True, unit="s"),
        default=2.0,
        help=f"episode length (s), at most {MAX_RECORDED_SECONDS:g}",
    )
    e.add_argument(
        "--seeds", type=arg_seeds, default="0,1,2", help="comma-separated seeds (integers >= 0)"
    )
    e.add_argument("--json", action="store_true")
    e.add_argument(
        "--write-card",
        action="store_true",
        help="a shipped agent: replace its card's scores with these (plus the protocol and "
        "the physics they were made on)",
    )
    e.add_argument(
        "--trust-checkpoint",
        action="store_true",
        help="allow loading an SB3 .zip (unpickles: can run code; only for trusted files)",
    )
    e.set_defaults(func=_eval)
