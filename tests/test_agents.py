"""Trained operators: tiny training end to end, safe save/load, reproducibility, shipped agents."""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3", reason="SB3 not installed (pip install 'haptic-gym[rl]')")
pytest.importorskip("torch", reason="torch not installed (pip install 'haptic-gym[rl]')")
import torch

from haptic_gym.operators import Operator
from haptic_gym.operators.trained import (
    CARD_FORMAT,
    UnsafeCheckpointError,
    UnsafeCheckpointWarning,
    list_agents,
    load_agent,
    load_operator,
    scale_observation,
)
from haptic_gym.operators.training import train_operator

#: The shipped agents (the issue asks for adversaries against norm-limited and prioritized and an
#: anisotropic explorer; the stressors are full-reward adversaries against prioritized, our
#: prioritized-box-sampled and prioritized-active-set, issue 13).
REQUIRED_AGENTS = (
    "adversary-norm-limited",
    "adversary-prioritized",
    "stressor-prioritized",
    "stressor-prioritized-box-sampled",
    "stressor-prioritized-active-set",
    "anisotropic-explorer",
)
#: The agents suite-v1 runs (the suite is versioned and belongs to the leaderboard: the
#: stressor against prioritized-active-set came after it and enters a later suite, if any).
SUITE_V1_AGENTS = tuple(n for n in REQUIRED_AGENTS if n != "stressor-prioritized-active-set")

#: A tiny PPO run: 2 envs x 256 steps per update, 0.4 s episodes (100 steps).
TINY = dict(
    timesteps=1024,
    n_envs=2,
    episode_seconds=0.4,
    eval_every=512,
    eval_episodes=1,
    progress=False,
    n_steps=512,
    batch_size=128,
    n_epochs=2,
)


def _observations(n: int = 64, seed: int = 3) -> np.ndarray:
    """Plausible HapticWall-v0 observations (m, m/s, N, m, contact flag)."""
    rng = np.random.default_rng(seed)
    obs = np.zeros((n, 13))
    obs[:, 0:3] = np.array([0.0, 0.0, -0.16]) + rng.uniform(-0.02, 0.02, (n, 3))
    obs[:, 3:6] = rng.uniform(-0.3, 0.3, (n, 3))
    obs[:, 6:9] = rng.uniform(-20.0, 20.0, (n, 3))
    obs[:, 9:12] = obs[:, 0:3] + rng.uniform(-0.01, 0.01, (n, 3))
    obs[:, 12] = rng.integers(0, 2, n)
    return obs


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory):
    out = tmp_path_factory.mktemp("tiny")
    res = train_operator("norm-limited", seed=5, out=out, name="tiny", score_seeds=(0,), **TINY)
    return res, out


def test_tiny_training_end_to_end(tiny) -> None:
    res, out = tiny
    assert res.model.num_timesteps == TINY["timesteps"]
    assert {p.name for p in Path(out).iterdir()} >= {
        "tiny.json",
        "tiny.pth",
        "model.zip",
        "evaluations.json",
    }
    card = json.loads((out / "tiny.json").read_text())
    assert card["format"] == CARD_FORMAT and card["algo"] == "ppo"
    assert card["env"]["controller"] == "norm-limited"
    assert card["env"]["reward_mode"] == "adversarial"
    assert card["training"]["timesteps"] == 1024 and card["training"]["seed"] == 5
    assert {"torch", "stable_baselines3", "gymnasium", "mujoco"} <= set(card["versions"])
    env = card["environment"]
    assert env["packages"]["torch"] == card["versions"]["torch"]
    assert env["physics"]["integrator"] == "RK4" and env["physics"]["sensing"] == "ideal"
    assert env["physics"]["substeps"] >= 1
    evals = [e["timesteps"] for e in card["evaluations"]]
    assert evals == [512, 1024]  # periodic evaluation, plus none duplicated at the end
    s = card["scores"]["norm-limited"]
    assert 0.0 <= s["violation_share"] <= 1.0 and s["n"] == 1.0
    assert card["weights_bytes"] < 3_000_000  # a few MB at most


def test_save_load_gives_identical_deterministic_actions(tiny) -> None:
    res, out = tiny
    obs = _observations()
    ref, _ = res.model.predict(scale_observation(obs), deterministic=True)
    op = load_operator(out / "tiny.json")
    assert isinstance(op, Operator)
    got, _ = op.predict(obs, deterministic=True)
    assert got.dtype == np.float32 and np.array_equal(got, ref)
    one, _ = op.predict(obs[0])  # one observation (BLAS rounds a batch differently)
    ref1, _ = res.model.predict(scale_observation(obs[0]), deterministic=True)
    assert one.shape == (3,) and np.array_equal(one, ref1)
    # the directory loads the same card, and the trusted SB3 zip gives the same actions
    assert np.array_equal(load_operator(out).predict(obs)[0], ref)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        z = load_operator(out / "model.zip", trust=True)
    assert np.array_equal(z.predict(obs)[0], ref)


def test_external_zip_warns_and_is_refused_without_opt_in(tiny) -> None:
    _res, out = tiny
    with pytest.warns(UnsafeCheckpointWarning, match="arbitrary code"):
        with pytest.raises(UnsafeCheckpointError, match="trust=True"):
            load_operator(out / "model.zip")
    from haptic_gym.cli import main

    with pytest.warns(UnsafeCheckpointWarning):
        assert main(["eval-operator", str(out / "model.zip")]) == 2


def test_tampered_weights_are_refused(tiny, tmp_path: Path) -> None:
    _res, out = tiny
    for name in ("tiny.json", "tiny.pth"):
        (tmp_path / name).write_bytes((out / name).read_bytes())
    state = torch.load(tmp_path / "tiny.pth", weights_only=True)
    next(iter(state.values())).add_(1.0)
    torch.save(state, tmp_path / "tiny.pth")
    with pytest.raises(ValueError, match="SHA-256"):
        load_operator(tmp_path / "tiny.json")


def test_seeded_training_is_reproducible() -> None:
    kw = {**TINY, "timesteps": 512, "eval_every": 512, "n_steps": 256, "score_seeds": ()}
    a = train_operator("tdpa", seed=11, **kw).model
    b = train_operator("tdpa", seed=11, **kw).model
    c = train_operator("tdpa", seed=12, **kw).model
    sa, sb, sc = (m.policy.state_dict() for m in (a, b, c))
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    assert not all(torch.equal(sa[k], sc[k]) for k in sa)
    obs = scale_observation(_observations())
    assert np.array_equal(
        a.predict(obs, deterministic=True)[0], b.predict(obs, deterministic=True)[0]
    )


def test_sac_exports_and_reloads(tmp_path: Path) -> None:
    res = train_operator(
        "prioritized",
        algo="sac",
        mode="anisotropic",
        seed=1,
        out=tmp_path,
        name="sac-tiny",
        score_seeds=(),
        timesteps=300,
        n_envs=1,
        episode_seconds=0.4,
        eval_every=300,
        eval_episodes=1,
        progress=False,
        learning_starts=100,
        net_arch=(32, 32),
    )
    obs = _observations(16)
    ref, _ = res.model.predict(scale_observation(obs), deterministic=True)
    got, _ = load_operator(tmp_path / "sac-tiny.json").predict(obs)
    assert np.array_equal(got, ref)


def test_shipped_agents_load_safely_and_run_an_episode(monkeypatch) -> None:
    from haptic_gym.scenarios import SCENARIOS, run_episode

    names = list_agents()
    assert set(REQUIRED_AGENTS) <= set(names), names
    real_load = torch.load
    calls = []

    def checked_load(*args, **kwargs):
        calls.append(kwargs.get("weights_only"))
        return real_load(*args, **kwargs)

    monkeypatch.setattr(torch, "load", checked_load)
    for name in names:
        op = load_agent(name)
        card = op.card
        assert card["name"] == name and card["weights_bytes"] < 5_000_000
        assert {"controller", "reward_mode"} <= set(card["env"])
        assert {"timesteps", "seed"} <= set(card["training"]) and card["versions"]
        assert card["scores"]
        assert f"agent:{name}" in SCENARIOS
    assert calls and all(c is True for c in calls)  # the safe path only
    m = run_episode("prioritized-box", "agent:adversary-norm-limited", seed=0, duration=0.2)
    assert m["ticks"] == 1000 and np.isfinite(m["violation_share"])


def test_suite_v1_is_suite_v0_plus_the_agents() -> None:
    from haptic_gym.leaderboard.suite import load_suite

    v0, v1 = load_suite("suite-v0"), load_suite("suite-v1")
    assert v1.version == 1 and v1.entries[: len(v0.entries)] == v0.entries
    extra = {e.scenario for e in v1.entries[len(v0.entries) :]}
    assert {f"agent:{n}" for n in SUITE_V1_AGENTS} <= extra
    assert dict(v1.scoring) == dict(v0.scoring)


def test_train_operator_cli_parses() -> None:
    from haptic_gym.cli import build_parser

    args = build_parser().parse_args(
        "train-operator --against prioritized --algo sac --mode anisotropic --timesteps 10 "
        "--seed 3 --out x --tensorboard tb --weight violation=2".split()
    )
    assert (args.against, args.algo, args.mode, args.timesteps, args.seed) == (
        "prioritized",
        "sac",
        "anisotropic",
        10,
        3,
    )
    assert args.out == "x" and args.tensorboard == "tb" and args.weight == ["violation=2"]


def test_evaluate_operator_matches_run_episode_of_the_agent_scenario():
    """The cross-evaluation numbers are the scenario's numbers, tick for tick."""
    from haptic_gym.operators.trained import load_agent
    from haptic_gym.operators.training import evaluate_operator
    from haptic_gym.scenarios import run_episode

    a = evaluate_operator(load_agent("adversary-norm-limited"), "norm-limited", seeds=(1,),
                          duration=0.3)  # fmt: skip
    b = run_episode("norm-limited", "agent:adversary-norm-limited", 1, duration=0.3)
    assert a["violation_share"] == round(b["violation_share"], 6)
    assert a["energy_true_min"] == round(b["energy_true_min"], 6)


def _default_physics() -> dict:
    import gymnasium as gym

    from haptic_gym.envs import ENV_ID

    env = gym.make(ENV_ID, active_wall=True)
    try:
        return dict(env.unwrapped.loop.physics)
    finally:
        env.close()


def test_shipped_cards_were_scored_on_the_current_physics() -> None:
    """Every card's scores say which physics they hold for, and it is today's default."""
    physics = _default_physics()
    for name in list_agents():
        card = load_agent(name).card
        made = card["scores_environment"]["physics"]
        for key in ("integrator", "substeps", "timestep_s", "sensing"):
            assert made[key] == physics[key], (name, key, made[key], physics[key])
        assert "--write-card" in card["scores_protocol"], name
        assert card["env"]["controller"] in card["scores"], name


@pytest.mark.slow
@pytest.mark.libm
@pytest.mark.parametrize("name", REQUIRED_AGENTS)
def test_card_scores_against_the_target_reproduce(name: str) -> None:
    """The card's row for the PC the agent was trained against is what its protocol gives
    today (``eval-operator NAME --write-card``: seeds 0-2, 2 s), so that a version bump that
    moves the traces bitwise passes and a physics change like issue 9's fails.

    Which numbers are machine-independent is measured, not assumed: these are the episodes of
    suite-v3's ``agent:NAME/equal/ideal`` cell (seeds 0-2 of its 0-3), and the suite records
    which (controller, cell) pairs move between glibc's two libm paths (``libm_chaotic``,
    ``haptic-gym leaderboard crosscheck``). Where the target's pair is deterministic across
    them, each metric's seed mean must be within the golden tolerances
    (:data:`haptic_gym.studies.convergence.TOLERANCES`). Where it is chaotic (a last bit grows into
    another trajectory: ``stressor-prioritized`` against ``prioritized``, 5.4 % apart on
    ``violation_impulse`` between the two paths), the seed mean may instead lie within the
    seeds' noise: ``2·sqrt(2)·se``, ``se`` the standard error of today's three seeds, the
    card's mean taken to have the same spread (the study's rule,
    :func:`haptic_gym.studies.convergence.within_noise`)."""
    from haptic_gym.leaderboard.suite import load_suite
    from haptic_gym.operators.training import mean_scores
    from haptic_gym.scenarios import run_episode
    from haptic_gym.studies.convergence import TOLERANCES, within_noise

    card = load_agent(name).card
    assert "seeds 0, 1, 2" in card["scores_protocol"]
    assert "duration=2)" in card["scores_protocol"]
    target = card["env"]["controller"]
    episodes = [run_episode(target, f"agent:{name}", s, None, 2.0) for s in (0, 1, 2)]
    got = mean_scores(episodes)
    want = card["scores"][target]
    suite = load_suite("suite-v3")
    assert target in suite.libm_chaotic["controllers"], "suite-v3 measured the target"
    chaotic = suite.is_chaotic(target, f"agent:{name}/equal/ideal")
    checked = [k for k in TOLERANCES if k in want]
    assert {"violation_share", "energy_true_min", "inversion_share"} <= set(checked)
    for k in checked:
        rel, floor = TOLERANCES[k]
        if abs(got[k] - want[k]) <= max(rel * abs(want[k]), floor):
            continue
        se = float(np.std([e[k] for e in episodes], ddof=1)) / math.sqrt(3)
        assert chaotic and within_noise(got[k], want[k], se, se), (
            name, k, got[k], want[k], f"se {se:.3g}", "chaotic" if chaotic else "deterministic"
        )  # fmt: skip


def test_write_card_replaces_the_scores_and_records_the_physics(
    tmp_path: Path, monkeypatch, capsys
) -> None:
    """``eval-operator NAME --write-card`` writes what it printed into the card (weights kept)."""
    import haptic_gym.operators.trained as trained
    from haptic_gym.cli import main

    zoo = trained._zoo()
    name = "adversary-norm-limited"
    for suffix in (".json", ".pth"):
        (tmp_path / f"{name}{suffix}").write_bytes((zoo / f"{name}{suffix}").read_bytes())
    monkeypatch.setattr(trained, "_zoo", lambda: tmp_path)
    argv = ["eval-operator", name, "--controllers", "prioritized-active-set,tdpa"]
    assert main([*argv, "--seeds", "1", "--duration", "0.1", "--write-card", "--json"]) == 0
    printed = json.loads(capsys.readouterr().out.split("\n", 1)[1])["scores"]
    card = json.loads((tmp_path / f"{name}.json").read_text())
    assert card["scores"] == printed and list(card["scores"]) == ["prioritized-active-set", "tdpa"]
    assert "seeds 1" in card["scores_protocol"] and "duration=0.1)" in card["scores_protocol"]
    assert card["scores_environment"]["physics"]["integrator"] == _default_physics()["integrator"]
    old = json.loads((zoo / f"{name}.json").read_text())
    assert card["weights_sha256"] == old["weights_sha256"]
    assert load_operator(tmp_path / f"{name}.json").card["scores"] == printed  # still loads


def test_write_card_refuses_what_is_not_a_shipped_agent(capsys) -> None:
    from haptic_gym.cli import main

    assert main(["eval-operator", "tap", "--seeds", "0", "--write-card"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--write-card needs a shipped agent" in err[0] and "'tap'" in err[0]
