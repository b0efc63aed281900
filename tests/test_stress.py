"""``haptic-gym stress``: the budget's split, agent card files as cells, and one small run end to
end with its resume."""

from __future__ import annotations

import json
import math
import re
import shutil

import pytest
from hypothesis import given
from hypothesis import strategies as st

from haptic_gym.studies.stress import plan as sp
from haptic_gym.validation import ConfigError, check_name


# ----------------------------------------------------------------------------- the budget
@pytest.mark.parametrize(
    ("text", "sec"),
    [("10m", 600), ("90s", 90), ("1h30m", 5400), ("2h", 7200), ("45", 45), ("1.5m", 90)],
)
def test_budgets_are_read_in_seconds(text, sec):
    assert sp.parse_budget(text) == sec


@pytest.mark.parametrize("text", ["", "ten minutes", "10x", "m10", "-5m", "0", "10m5", "8d"])
def test_a_bad_budget_is_refused_naming_it(text):
    with pytest.raises(ConfigError, match=re.escape(repr(text))):
        sp.parse_budget(text)


def _plan(budget, sps=800.0, ep=0.5, probe=10.0, jobs=2, n=(5, 2, 1), builtins=True):
    emph, motors, seeds = list(sp.EMPHASES)[: n[0]], ["equal", "weak-j2"][: n[1]], range(n[2])
    return sp.plan_stress(
        "tdpa", budget, motors, "ideal", emph, list(seeds), 4, jobs, builtins, sps, ep, probe
    )


@given(
    sps=st.floats(50, 5000),
    ep=st.floats(0.1, 5.0),
    probe=st.floats(1.0, 120.0),
    jobs=st.integers(1, 8),
    n=st.tuples(st.integers(1, 5), st.integers(1, 2), st.integers(1, 3)),
    budget=st.floats(30, 6 * 3600),
    builtins=st.booleans(),
)
def test_a_plan_fits_its_budget_and_a_refusal_names_a_budget_that_fits(
    sps, ep, probe, jobs, n, budget, builtins
):
    """Measuring + evaluating + training, as planned, within the budget; whole PPO rollouts,
    at least MIN_STEPS each; too small a budget is refused with a minimum that then plans."""
    try:
        plan = _plan(budget, sps, ep, probe, jobs, n, builtins)
    except ConfigError as exc:
        need = re.search(r"needs at least (.+?) \(", str(exc)).group(1)
        assert sp.parse_budget(need.replace(" ", "")) > budget
        plan = _plan(sp.parse_budget(need.replace(" ", "")), sps, ep, probe, jobs, n, builtins)
    assert len(plan.members) == n[0] * n[1] * n[2] == len({m.name for m in plan.members})
    steps = {m.steps for m in plan.members}
    assert len(steps) == 1 and min(steps) >= sp.MIN_STEPS and min(steps) % sp.ROLLOUT == 0
    assert plan.probe_s + plan.eval_s + plan.train_s <= plan.budget_s * (1 + 1e-9)
    assert plan.minimum_s <= plan.budget_s * (1 + 1e-9)
    assert all(check_name("agent", m.name) == m.name for m in plan.members)


def test_the_budget_pays_the_evaluation_first():
    """Twice the evaluation costs (episodes twice as slow) leaves less training, and the
    episodes counted are the scripted cells, the operators' cells and the built-in replays."""
    a, b = _plan(1800, ep=0.5), _plan(1800, ep=1.0)
    assert b.eval_s == pytest.approx(2 * a.eval_s) and b.members[0].steps < a.members[0].steps
    eps = sp.eval_episodes(a)
    assert eps["agents"] == 10 * 4 * 2 and eps["builtins"] == 5 * 4 * 8
    assert eps["scripted"] == 2 * sum(len(e["seeds"]) for e in sp.scripted_cells(a.motors))
    assert sp.eval_episodes(_plan(1800, builtins=False))["builtins"] == 0


def test_unknown_emphasis_is_refused_with_the_list():
    with pytest.raises(ConfigError, match="unknown emphasis 'nope'; emphases: violations"):
        sp.plan_stress("tdpa", 600, ["equal"], "ideal", ["nope"], [0], 4, 2, True, 800, 0.5, 5)


@given(st.text(min_size=1, max_size=60))
def test_default_agent_names_are_valid_for_any_pc_spec(spec):
    pytest.importorskip("gymnasium")
    from haptic_gym.operators.training import default_agent_name

    name = default_agent_name("adversarial", spec, "ppo", 3)
    assert check_name("agent", name) == name and name.endswith("-ppo-s3")
    assert check_name("agent", sp.member_name(spec, "energy", "weak-j2", 0))


# ----------------------------------------------------------------------------- card files
@pytest.fixture
def card_file(tmp_path):
    pytest.importorskip("torch", reason="the rl extra (torch, stable-baselines3) is missing")
    from haptic_gym.operators.trained import shipped_card_path

    src = shipped_card_path("adversary-norm-limited")
    dst = tmp_path / "agents" / "mine.json"
    dst.parent.mkdir()
    card = json.loads(src.read_text())
    shutil.copy(src.with_suffix(".pth"), dst.with_suffix(".pth"))
    card["weights"] = "mine.pth"
    dst.write_text(json.dumps(card))
    return dst


def test_an_agent_card_file_plays_as_the_shipped_agent_does(card_file):
    from haptic_gym.scenarios import get_scenario, run_episode

    shipped = get_scenario("agent:adversary-norm-limited")
    mine = get_scenario(f"agent:{card_file}")
    assert (mine.device, mine.duration, mine.env_kwargs) == (
        shipped.device,
        shipped.duration,
        shipped.env_kwargs,
    )
    a = run_episode("tdpa", f"agent:{card_file}", seed=5, duration=0.4)
    b = run_episode("tdpa", "agent:adversary-norm-limited", seed=5, duration=0.4)
    a.pop("wall_time_s"), b.pop("wall_time_s")
    assert a == b


def test_agents_become_cells_and_a_retrained_card_runs_again(card_file, tmp_path):
    from haptic_gym.harness.store import ResultsStore
    from haptic_gym.harness.versions import AGENT_SOURCE, agent_source
    from haptic_gym.leaderboard.runner import run_leaderboard
    from haptic_gym.leaderboard.suite import load_suite

    s = load_suite("suite-v3").with_agents([str(card_file)])
    new = [e for e in s.entries if e.scenario == f"agent:{card_file}"]
    assert s.name == "suite-v3+agents" and [e.sensing for e in new] == ["ideal", "realistic"]
    assert {e.device for e in new} == {"equal"} and new[0].seeds == (0, 1, 2, 3)
    with pytest.raises(ValueError, match="already a cell"):
        s.with_agents([str(card_file)])
    with pytest.raises(ValueError, match="no agent card file"):
        s.with_agents([str(tmp_path / "missing.json")])
    kw = dict(suite="suite-v3", agents=[str(card_file)], cells=[f"agent:{card_file}/*/ideal"],
              seeds=1, duration=0.2, out=tmp_path / "out", jobs=0, progress=False,
              field=["none"])  # fmt: skip
    first = run_leaderboard(["tdpa"], **kw)
    assert first.n_run == 2 and first.suite.name == "suite-v3+agents+seeds1+0.2s+cells"
    from haptic_gym.leaderboard.report import write_reports

    paths = write_reports(first.scores(), tmp_path / "rep", figures=False)
    said = f"`agent:{card_file}`: trained against `norm-limited` (PPO, reward adversarial"
    assert said in paths["md"].read_text() and "whom each operator" in paths["html"].read_text()
    digest = agent_source(f"agent:{card_file}")
    stored = ResultsStore(first.results_path).load()
    assert {r["versions"][AGENT_SOURCE] for r in stored} == {digest}
    assert run_leaderboard(["tdpa"], **kw).n_run == 0  # reused while the files stay
    pth = card_file.with_suffix(".pth")
    pth.write_bytes(pth.read_bytes() + b"\0")  # the operator trained again, same name
    assert agent_source(f"agent:{card_file}") != digest
    assert run_leaderboard(["tdpa"], **kw).n_run == 2


# ----------------------------------------------------------------------------- end to end
@pytest.mark.slow
def test_a_small_stress_run_reports_and_resumes(tmp_path, monkeypatch):
    """One operator (pulling, weak-j2), two scripted cells of one seed, one evaluation seed:
    the report, the cards, the leaderboard command; the same call again trains and runs
    nothing and writes the same table. About a minute."""
    pytest.importorskip("torch", reason="the rl extra (torch, stable-baselines3) is missing")
    from haptic_gym.studies.stress import evaluate as se
    from haptic_gym.studies.stress import run_stress

    cells = [c for c in sp.scripted_cells(["weak-j2"]) if c["scenario"] in ("tap", "weak-joint")]
    one = [dict(c, seeds=[0], duration_s=0.5) for c in cells]
    monkeypatch.setattr(sp, "scripted_cells", lambda motors: [dict(c) for c in one])
    monkeypatch.setattr(se, "scripted_cells", lambda motors: [dict(c) for c in one])
    kw = dict(budget_s=900, motors=["weak-j2"], emphases=["pulling"], seeds=[0], eval_seeds=1,
              jobs=1, out=tmp_path, against_builtins=False, progress=False, figure=True,
              steps=sp.MIN_STEPS)  # fmt: skip
    res = run_stress("tdpa", **kw)
    (name,) = res.trained
    assert not res.resumed and not res.trained[name].get("error")
    card = json.loads((tmp_path / "agents" / name / f"{name}.json").read_text())
    assert card["stress"]["plan_id"] == res.plan.plan_id and card["env"]["device"] == "weak-j2"
    assert card["training"]["timesteps"] == sp.MIN_STEPS == res.plan.members[0].steps
    md = res.paths["md"].read_text()
    labels = [f"{v[1]} ({v[2]})" for v in sp.METRICS.values()]
    table = [x for x in md.splitlines() if x.startswith("| ") and any(b in x for b in labels)]
    assert len(table) == len(sp.METRICS)
    rows = json.loads(res.paths["json"].read_text())["metrics"]
    assert [r["metric"] for r in rows] == list(sp.METRICS)
    assert f"haptic-gym leaderboard --agents {res.trained[name]['card']}" in md
    assert res.paths["figure"].stat().st_size > 10_000
    assert "<table>" in res.paths["html"].read_text()
    n_eps = len(one) * 2 + 1 * 2  # (tdpa, none) on two scripted cells and the operator's
    assert res.evaluation.n_run == n_eps
    for k in sp.METRICS:
        s, lw = res.evaluation.worst_scripted[k], res.evaluation.worst_learned[k]
        assert s.cell in {f"{c['scenario']}/weak-j2/ideal" for c in one} and lw.learned
        assert math.isfinite(s.mean) and math.isfinite(lw.mean)
    again = run_stress("tdpa", **kw)
    assert again.resumed and again.trained[name]["reused"] and again.evaluation.n_run == 0
    again_md = again.paths["md"].read_text()
    first = json.loads((tmp_path / "stress.json").read_text())["calls"][0]
    assert f"first call {sp.format_seconds(first['wall_s'])} ({n_eps} episodes run)" in again_md
    assert [x for x in again_md.splitlines() if x in table] == table
    with pytest.raises(ConfigError, match=r"another request \(differs in budget_s\)"):
        run_stress("tdpa", **{**kw, "budget_s": 1000})


def test_stress_video_renders_the_worst_learned_episode(tmp_path):
    """``--video``: the worst learned episode of the weakest metric, rerun into worst.mp4
    (here a scripted cell stands in for an operator's, so that no training is needed)."""
    import importlib.util

    from haptic_gym.validation import EXTRAS, ConfigError
    from haptic_gym.video import require_gl

    if not all(importlib.util.find_spec(m) is not None for m in EXTRAS["video"]):
        pytest.skip("the video extra is missing: pip install 'haptic-gym[video]'")
    try:
        require_gl()
    except ConfigError as exc:
        pytest.skip(f"no OpenGL context: {exc}")
    from types import SimpleNamespace

    from haptic_gym.studies.stress import report
    from haptic_gym.studies.stress.evaluate import CellStats

    worst = CellStats("approach-hold/weak-j2/ideal", "approach-hold", 0.2, 0.1, 0.3, 2, 0,
                      {3: 0.1, 4: 0.3})  # fmt: skip
    ev = SimpleNamespace(worst_learned={"force_rms_error": worst})
    plan = SimpleNamespace(target="tdpa")
    path = report._worst_video(plan, ev, "force_rms_error", tmp_path)
    assert path == tmp_path / "worst.mp4" and path.stat().st_size > 10_000
    import imageio.v2 as imageio

    with imageio.get_reader(str(path)) as reader:
        n = sum(1 for _ in reader)
        fps = reader.get_meta_data()["fps"]
    from haptic_gym.scenarios import make_scenario_env

    env, _op = make_scenario_env("tdpa", "approach-hold", device="weak-j2")
    seconds = env.unwrapped.config.episode_seconds
    env.close()
    assert n == int(seconds * fps)  # the whole episode, at the video's frame rate
