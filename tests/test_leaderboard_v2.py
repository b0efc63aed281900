"""Leaderboard issue 14 part B: suite-v2 (sensing axis, physics, agent cells), partial runs from
the CLI, skipped cells, exit status, workers that follow their parent, broken plug-ins scored at
the leaderboard level, and ``leaderboard verify``.

Most tests use :func:`haptic_gym.leaderboard.testing.fake_episode` (the real controllers on a
synthetic input stream); the broken plug-ins and one verification run the real MuJoCo episode,
a few hundred ticks each.
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from haptic_gym.harness.store import RESULTS_FILE, ResultsStore, seal
from haptic_gym.leaderboard.report import problems_markdown, write_reports
from haptic_gym.leaderboard.runner import run_leaderboard
from haptic_gym.leaderboard.suite import DEFAULT_SUITE, SuiteError, load_suite, validate_suite
from haptic_gym.leaderboard.testing import fake_episode
from haptic_gym.leaderboard.verify import agrees, verify_results

FAKE = "haptic_gym.leaderboard.testing:fake_episode"
SLOW_FAKE = "haptic_gym.leaderboard.testing:slow_fake_episode"
T = "haptic_gym.leaderboard.testing:"


def _main(argv: list[str]) -> int:
    from haptic_gym.cli import main

    return main(argv)


# ----------------------------------------------------------------------------- suite-v2
#: The agents shipped when suite-v2 was made (suite-v4 added a stress adversary per PC).
V2_AGENTS = (
    "adversary-norm-limited",
    "adversary-prioritized",
    "anisotropic-explorer",
    "stressor-prioritized",
    "stressor-prioritized-active-set",
    "stressor-prioritized-box-sampled",
)


def test_suite_v2_holds_both_sensings_every_shipped_agent_and_the_converged_physics():
    from haptic_gym.operators.trained import list_agents

    assert set(V2_AGENTS) <= set(list_agents())
    v2 = load_suite("suite-v2")
    assert v2.version == 2 and v2.sensings == ("ideal", "realistic")
    assert {e.seeds for e in v2.entries} == {(0, 1)}
    assert dict(v2.physics) == {"integrator": "RK4", "substeps": 1}
    labels = [e.label for e in v2.entries]
    assert len(labels) == len(set(labels)) == 2 * 22  # 12 scripted, 7 agents, 3 paper
    scripted = {(e.scenario, e.device) for e in load_suite("suite-v0").entries}
    for sn in ("ideal", "realistic"):
        cells = {(e.scenario, e.device) for e in v2.entries if e.sensing == sn}
        assert scripted <= cells
        assert {f"agent:{a}" for a in V2_AGENTS} <= {sc for sc, _ in cells}
    # the measured budget (docs/leaderboard.md, "Time budget"): 880 episodes for the ten
    # built-in PCs (760 of 2 s, 120 of the paper's 3.8 s protocols), 3 min 14 s on 2 idle
    # cores; adding cells or seeds needs a new measurement
    from haptic_gym.passivity import list_controllers

    assert len(v2.episodes(list_controllers())) == 880
    assert {e.duration for e in v2.entries} == {2.0, 3.8}
    paper = {(e.scenario, e.device) for e in v2.entries if e.scenario.startswith("paper-")}
    assert paper == {("paper-exp1", "equal"), ("paper-exp2", "weak-j2"), ("paper-exp3", "equal")}
    # v0 and v1 still load, with one preset each
    assert load_suite("suite-v0").sensings == load_suite("suite-v1").sensings == ("ideal",)


def test_suite_v3_is_suite_v2_with_four_seeds_and_its_chaotic_pairs_measured():
    """suite-v3 (the default since issue 20) changes nothing but the seeds, and records which
    pairs move between libm paths for every built-in PC (leaderboard crosscheck)."""
    from haptic_gym.passivity import list_controllers

    v2, v3 = load_suite("suite-v2"), load_suite("suite-v3")
    assert v3.name == DEFAULT_SUITE and v3.version == 3
    assert {e.seeds for e in v3.entries} == {(0, 1, 2, 3)}
    strip = [(e.scenario, e.device, e.duration, e.sensing) for e in v2.entries]
    assert strip == [(e.scenario, e.device, e.duration, e.sensing) for e in v3.entries]
    assert (v2.physics, v2.scoring, v2.tolerances) == (v3.physics, v3.scoring, v3.tolerances)
    assert len(v3.episodes(list_controllers())) == 1760
    block = v3.libm_chaotic
    assert set(block["controllers"]) == set(list_controllers())
    assert block["pairs_compared"] == 10 * 44
    cells = {e.cell_id for e in v3.entries}
    assert all(set(v) <= cells for v in block["chaotic"].values())
    libm = {m["libm_path"] for m in block["machines"]}
    assert libm == {"fma", "sse2"}, block["machines"]
    assert load_suite("suite-v0").physics == {}


def test_suite_v2_refuses_bad_sensing_physics_and_tolerances():
    entry = {"scenario": "tap", "device": "equal", "duration_s": 1.0, "seeds": [0]}
    base = {"suite": "suite-x", "version": 2, "entries": [entry]}
    for patch, match in [
        ({"sensing": ["ideal", "noisy"]}, "unknown sensing preset 'noisy'"),
        ({"sensing": []}, "'sensing' must be a preset name or a list"),
        ({"sensing": [["ideal"]]}, "'sensing' must be a preset name or a list"),
        ({"physics": {"integrator": ["RK4"]}}, "physics.integrator must be one of"),
        ({"physics": ["RK4"]}, "'physics' must be an object"),
        ({"tolerances": []}, "'tolerances' must be an object"),
        ({"physics": {"integrator": "leapfrog"}}, "physics.integrator must be one of"),
        ({"physics": {"substeps": 0}}, "physics.substeps must be an integer >= 1, got 0"),
        ({"tolerances": {"energy_true_min": {"abs": -1.0, "rel": 0.0}}}, "tolerances.energy"),
    ]:
        with pytest.raises(SuiteError, match=match):
            validate_suite(base | patch)
    dup = base | {"entries": [entry, entry | {"sensing": "ideal"}]}
    with pytest.raises(SuiteError, match="duplicate entry tap/equal/ideal"):
        validate_suite(dup)


def test_cells_filter_selects_by_name_glob_and_path():
    v2 = load_suite("suite-v2")
    assert {e.sensing for e in v2.with_cells(["realistic"]).entries} == {"realistic"}
    agents = v2.with_cells(["agent:*"])
    assert agents.name == "suite-v2+cells" and len(agents.entries) == 14
    ah = v2.with_cells(["approach-hold/equal"])
    assert [e.label for e in ah.entries] == ["approach-hold/equal", "approach-hold/equal/realistic"]
    both = v2.with_cells(["tap", "*/weak-j1-strong-j3/realistic"])
    assert {e.label for e in both.entries} == {
        "tap/weak-j2",
        "tap/weak-j2/realistic",
        *(e.label for e in v2.entries if e.device == "weak-j1-strong-j3" and e.sensing != "ideal"),
    }
    assert v2.with_cells(["*"]) is v2
    with pytest.raises(ValueError, match="--cells 'nope' selects no cell of suite-v2; its cells: "):
        v2.with_cells(["nope"])


@settings(max_examples=40, deadline=None)
@given(st.floats(allow_nan=True, allow_infinity=True))
def test_duration_variant_sets_every_episode_or_refuses(d):
    v0 = load_suite("suite-v0")
    if not (math.isfinite(d) and d > 0):
        with pytest.raises(ValueError, match="duration must be a finite number of seconds > 0"):
            v0.with_duration(d)
        return
    if d > 120.0:
        with pytest.raises(ValueError, match="duration must be <= 120 s"):
            v0.with_duration(d)
        return
    steps = d / 0.004
    if steps >= 1 and abs(steps - round(steps)) <= 1e-6:
        s = v0.with_duration(d)
        assert {e.duration for e in s.entries} == {d}
        assert s.name == (v0.name if d == 2.0 else f"suite-v0+{d:g}s")
    else:
        with pytest.raises(ValueError, match="duration must be a whole number of 4 ms operator"):
            v0.with_duration(d)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 5000))
def test_duration_variant_accepts_every_whole_number_of_operator_steps(n):
    d = n * 0.004
    assert {e.duration for e in load_suite("suite-v0").with_duration(d).entries} == {d}


def test_sensing_axis_keeps_records_and_cells_apart_and_resumes(tmp_path):
    kw = dict(suite="suite-v2", cells=["approach-hold/equal"], seeds=3, out=tmp_path, jobs=0,
              episode_fn=FAKE, progress=False, field=["tdpa"])  # fmt: skip
    res = run_leaderboard(["tdpa"], **kw)
    assert res.n_run == 6 and res.n_scored == 6
    recs = ResultsStore(tmp_path / RESULTS_FILE).load()
    assert sorted(r.get("sensing", "ideal") for r in recs) == ["ideal"] * 3 + ["realistic"] * 3
    cells = res.scores().cells["tdpa"]
    ideal = cells["approach-hold/equal"]["force_rms_error"].mean
    real = cells["approach-hold/equal/realistic"]["force_rms_error"].mean
    assert not math.isclose(ideal, real, rel_tol=1e-9)  # two cells, not one averaged
    paths = write_reports(res.scores(), tmp_path / "rep", figures=False)
    with open(paths["csv"], encoding="utf-8") as f:
        rows = [r for r in csv.DictReader(f) if r["metric"] == "force_rms_error"]
    by_cell = {r["cell"]: (r["scenario"], r["device"], float(r["mean"])) for r in rows}
    assert by_cell["approach-hold/equal/realistic"][:2] == ("approach-hold", "equal")
    assert math.isclose(by_cell["approach-hold/equal/realistic"][2], real, rel_tol=1e-12)
    assert "approach-hold/equal/realistic" in paths["md"].read_text()
    again = run_leaderboard(["tdpa"], **kw)
    assert (again.n_reused, again.n_run) == (6, 0)
    # the v0-style variant: --sensing on a suite with the axis keeps that preset's cells, and
    # reuses the episodes the run above stored (records keep the suite's own name)
    only = run_leaderboard(["tdpa"], **kw, sensing="realistic")
    assert only.suite.name == "suite-v2+realistic+seeds3+cells"
    assert [e.label for e in only.suite.entries] == ["approach-hold/equal/realistic"]
    assert (only.n_reused, only.n_run) == (3, 0)
    assert only.scores().cells["tdpa"]["approach-hold/equal/realistic"]["force_rms_error"].mean == (
        pytest.approx(real, rel=1e-12)
    )
    assert {r["suite"] for r in ResultsStore(tmp_path / RESULTS_FILE).load()} == {"suite-v2"}


def test_a_partial_run_is_reused_by_the_whole_suite(tmp_path):
    kw = dict(suite="suite-v2", quick=True, out=tmp_path, jobs=0, episode_fn=FAKE, progress=False,
              field=["tdpa"])  # fmt: skip
    part = run_leaderboard(["tdpa"], **kw, cells=["tap", "agent:stressor-prioritized"])
    assert part.n_run == 4
    whole = run_leaderboard(["tdpa"], **kw)
    cells = 2 * 22  # 22 cells under both presets
    assert (whole.n_reused, whole.n_run) == (4, cells - 4)
    more = run_leaderboard(["tdpa"], **kw, seeds=2)  # seed 0 of every cell is stored
    assert more.suite.name == "suite-v2+quick+seeds2"
    assert (more.n_reused, more.n_run) == (cells, cells)


# ----------------------------------------------------------------------------- skipped cells
def _hide_rl(monkeypatch):
    """Make the rl extra look missing (``import stable_baselines3`` raises ImportError)."""
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)


def test_agent_cells_are_skipped_not_failed_without_the_rl_extra(tmp_path, monkeypatch, capsys):
    _hide_rl(monkeypatch)
    rc = _main(["leaderboard", "--suite", "suite-v1", "--quick", "--controllers", "none",
                "--out", str(tmp_path), "--jobs", "0", "--no-progress", "--no-figures",
                "--episode-fn", FAKE])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 0
    assert "cell agent:adversary-norm-limited/equal skipped: " in err
    assert "needs the rl extra: pip install 'haptic-gym[rl]'" in err
    assert "6 cells skipped" in err
    rep = json.loads((tmp_path / "leaderboard.json").read_text())
    row = next(r for r in rep["ranking"] if r["controller"] == "none")  # the field's reference
    assert (row["failed"], row["episodes"]) == (0, 12)
    assert len(rep["ranking"]) == 10 and rep["quick"]  # the built-in field ran with it


def _needs_extra(**kw):
    from haptic_gym.validation import require_extra

    if kw["scenario"] == "tap":
        require_extra("rl", "this test's cell")
    return fake_episode(**kw)


def test_a_worker_without_an_extra_skips_the_cell_and_stores_nothing(tmp_path, monkeypatch):
    _hide_rl(monkeypatch)
    res = run_leaderboard(
        ["tdpa"],
        "suite-v0",
        quick=True,
        cells=["tap", "approach-hold"],
        out=tmp_path,
        jobs=0,
        episode_fn=_needs_extra,
        progress=False,
    )
    assert list(res.skipped) == ["tap/weak-j2"] and res.skipped["tap/weak-j2"].startswith("skipped")
    assert [e.scenario for e in res.suite.entries] == ["approach-hold"] * 3
    assert res.scores().ranking[0]["failed"] == 0
    assert all(r["scenario"] != "tap" for r in ResultsStore(tmp_path / RESULTS_FILE).load())


# ----------------------------------------------------------------------------- exit status, console
def test_exit_status_is_1_when_nothing_was_scored(tmp_path, capsys, monkeypatch):
    base = ["leaderboard", "--suite", "suite-v0", "--quick", "--cells", "tap", "--jobs", "0",
            "--no-progress", "--no-figures", "--episode-fn", FAKE]  # fmt: skip
    # a plug-in that fails everywhere: the reference field it runs with is still scored
    rc = _main([*base, "--controllers", T + "RaisingController", "--out", str(tmp_path / "a")])
    assert rc == 0 and "nothing was scored" not in capsys.readouterr().err
    rep = json.loads((tmp_path / "a" / "leaderboard.json").read_text())
    row = next(r for r in rep["ranking"] if r["controller"] == T + "RaisingController")
    assert row["failed"] == row["episodes"] == 1 and not row["in_field"]
    rc = _main([*base, "--controllers", "tdpa", "--out", str(tmp_path / "b")])
    assert rc == 0 and "nothing was scored" not in capsys.readouterr().err
    _hide_rl(monkeypatch)  # every cell skipped
    rc = _main(["leaderboard", "--suite", "suite-v2", "--quick", "--cells", "agent:*", "--jobs",
                "0", "--no-progress", "--no-figures", "--episode-fn", FAKE, "--controllers",
                "tdpa", "--out", str(tmp_path / "c")])  # fmt: skip
    assert rc == 1 and "nothing was scored" in capsys.readouterr().err


def test_repairs_and_reuse_are_printed_on_the_console(tmp_path, capsys):
    argv = ["leaderboard", "--suite", "suite-v0", "--quick", "--cells", "approach-hold",
            "--controllers", "tdpa", "--jobs", "0", "--no-progress", "--no-figures",
            "--episode-fn", FAKE, "--out", str(tmp_path)]  # fmt: skip
    assert _main(argv) == 0
    capsys.readouterr()
    path = tmp_path / RESULTS_FILE
    lines = path.read_bytes().splitlines(keepends=True)
    path.write_bytes(lines[0] + lines[1][:40] + b"\n" + b"".join(lines[2:]))  # one torn line
    assert _main(argv) == 0
    err = capsys.readouterr().err
    # the built-in field (ten PCs) runs with tdpa: 30 episodes, one of them torn
    assert "1 bad line repaired, 29 episodes reused, 1 run, 0 cells skipped; 30 episodes" in err


def test_cli_parses_the_partial_run_options():
    from haptic_gym.cli import build_parser

    p = build_parser()
    a = p.parse_args(["leaderboard", "--cells", "tap,agent:*", "--duration", "0.25", "--seeds",
                      "1"])  # fmt: skip
    assert (a.cells, a.duration, a.seeds) == ("tap,agent:*", 0.25, 1)
    v = p.parse_args(["leaderboard", "verify", "out", "--sample", "3", "--seed", "7"])
    assert (v.dir, v.sample, v.seed, v.func.__name__) == ("out", 3, 7, "verify_cli")
    for bad in (["--duration", "0"], ["--duration", "nan"], ["--duration", "-1"]):
        with pytest.raises(SystemExit):
            p.parse_args(["leaderboard", *bad])


def test_a_partial_run_that_cannot_be_made_is_refused_with_the_reason(tmp_path, capsys):
    for argv, why in [
        (["--cells", "nope"], "--cells 'nope' selects no cell of suite-v3; its cells: "),
        (["--duration", "0.005"], "duration must be a whole number of 4 ms operator steps"),
    ]:
        assert _main(["leaderboard", *argv, "--out", str(tmp_path), "--episode-fn", FAKE]) == 2
        assert why in capsys.readouterr().err
    assert not (tmp_path / RESULTS_FILE).exists()


# ----------------------------------------------------------------------------- parent death
_PARENT = textwrap.dedent(
    """
    import sys
    from haptic_gym.leaderboard.runner import run_leaderboard
    run_leaderboard(["tdpa", "prioritized", "norm-limited"], "suite-v0", out=sys.argv[1],
                    jobs=2, episode_fn="haptic_gym.leaderboard.testing:slow_fake_episode",
                    progress=False)
    """
)


def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(d.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_workers_end_when_the_parent_is_sigkilled(tmp_path):
    env = os.environ | {"HAPTIC_GYM_FAKE_SLEEP": "0.5"}
    proc = subprocess.Popen([sys.executable, "-c", _PARENT, str(tmp_path)], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        workers: list[int] = []
        while time.monotonic() < deadline:  # both workers started and one episode stored
            workers = _children(proc.pid)
            done = (tmp_path / RESULTS_FILE).exists()
            if done and len(workers) >= 2:
                break
            time.sleep(0.05)
        assert done and len(workers) >= 2, "the pool did not start"
        os.kill(proc.pid, signal.SIGKILL)  # the parent only, not its group
        proc.wait()
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and any(_alive(w) for w in workers):
            time.sleep(0.05)
        left = [w for w in workers if _alive(w)]
    finally:
        for w in _children(proc.pid):
            os.kill(w, signal.SIGKILL)
    assert not left, f"worker processes {left} outlived their SIGKILLed parent"


# ----------------------------------------------------------------------------- broken plug-ins
BROKEN = {
    "NaNController": "unusable command [nan",
    "PosInfController": "unusable command [inf",
    "NegInfController": ", -inf]",
    "WrongShapeController": "unusable command [",
    "TupleController": "unusable command [",
    "RaisingController": "raised RuntimeError: RaisingController: deliberate failure at tick 50",
}


def test_broken_plugins_are_scored_as_failures_with_the_reason(tmp_path):
    """The real episode (Python tick): every broken plug-in's episode fails, blamed on the PC
    by name with the bad value or exception; the report shows it; ``tdpa`` is unharmed."""
    names = [T + n for n in BROKEN]
    res = run_leaderboard([*names, "tdpa"], "suite-v0", cells=["approach-hold/equal"],
                          duration=0.1, seeds=1, out=tmp_path, jobs=0, progress=False)  # fmt: skip
    sc = res.scores()
    rows = {r["controller"]: r for r in sc.ranking}
    assert rows["tdpa"]["failed"] + rows["tdpa"]["diverged"] == 0
    md = problems_markdown(sc)
    write_reports(sc, tmp_path, figures=False)
    report = (tmp_path / "leaderboard.md").read_text()
    for n, why in BROKEN.items():
        row = rows[T + n]
        assert row["failed"] + row["diverged"] == row["episodes"] == 1, n
        assert row["failure_share"] == 1.0 and row["score"].mean == 0.0  # a failed episode scores 0
        (err,) = [e for e in sc.errors if e["controller"] == T + n]
        pc_name = f"'{_pc_name(n)}'"
        assert pc_name in err["error"] and why in err["error"], err["error"]
        assert why in md and why in report
    assert rows["tdpa"]["rank"] < min(rows[T + n]["rank"] for n in BROKEN)


def _pc_name(cls: str) -> str:
    import haptic_gym.leaderboard.testing as t

    return getattr(t, cls).name


# ----------------------------------------------------------------------------- verify
@settings(max_examples=60, deadline=None)
@given(
    st.floats(-1e3, 1e3),
    st.floats(-1e-3, 1e-3),
    st.floats(0, 1e-3),
    st.floats(0, 1e-2),
)
def test_agreement_is_symmetric_and_follows_the_tolerance(a, d, atol, rtol):
    b = a + d
    assert agrees(a, b, (atol, rtol)) == agrees(b, a, (atol, rtol))
    if abs(d) <= 0.5 * atol:
        assert agrees(a, b, (atol, rtol))
    if abs(b - a) > atol + rtol * max(abs(a), abs(b)):
        assert not agrees(a, b, (atol, rtol))
    assert agrees(None, None, (0, 0)) and not agrees(None, a, (1e9, 1.0))


def _tiny_results(tmp_path: Path) -> Path:
    run_leaderboard(["tdpa", "prioritized-box"], "suite-v2", quick=True,
                    cells=["approach-hold", "tap"], out=tmp_path, jobs=0, episode_fn=FAKE,
                    progress=False, field=["tdpa", "prioritized-box"])  # fmt: skip
    return tmp_path / RESULTS_FILE


def test_a_tiny_results_dir_verifies(tmp_path, capsys):
    path = _tiny_results(tmp_path)
    before = path.read_bytes()
    v = verify_results(tmp_path, sample=5, seed=3, episode_fn=FAKE)
    assert v.ok and len(v.sampled) == 5 and v.n_records == 16 and not v.disagreements
    assert v.metrics["energy_true_min"]["compared"] == 5
    rc = _main(["leaderboard", "verify", str(tmp_path), "--sample", "4", "--episode-fn", FAKE])
    assert rc == 0 and "Every sampled episode agrees." in capsys.readouterr().out
    assert path.read_bytes() == before  # verify never rewrites the file it checks


def _tamper(path: Path, fix_crc: bool) -> dict:
    lines = path.read_text().splitlines()
    i = next(i for i, ln in enumerate(lines) if json.loads(ln)["metrics"]["force_rms_error"] > 1)
    rec = json.loads(lines[i])
    rec["metrics"]["force_rms_error"] *= 0.5  # a better-looking controller
    if fix_crc:  # the per-record SHA-256 recomputed
        rec = seal(rec)
    lines[i] = json.dumps(rec, sort_keys=True)
    path.write_text("\n".join(lines) + "\n")
    return rec


def test_a_tampered_record_is_caught(tmp_path, capsys):
    path = _tiny_results(tmp_path)
    rec = _tamper(path, fix_crc=True)  # a careful forger: the record's SHA-256 matches
    v = verify_results(tmp_path, sample=100, episode_fn=FAKE)
    assert not v.ok and v.bad_lines == 0
    (bad,) = v.disagreements
    assert f"{rec['controller']} {rec['scenario']}/{rec['device']}" in bad
    assert "`force_rms_error` stored" in bad
    rc = _main(["leaderboard", "verify", str(tmp_path), "--sample", "100", "--episode-fn", FAKE])
    assert rc == 1 and "1 disagreement(s)" in capsys.readouterr().out
    # an edit that breaks the record's SHA-256 refuses the file even if the sample misses it
    path2 = _tiny_results(tmp_path / "b")
    _tamper(path2, fix_crc=False)
    v2 = verify_results(tmp_path / "b", sample=1, episode_fn=FAKE)
    assert v2.bad_lines == 1 and not v2.ok
    assert _main(["leaderboard", "verify", str(tmp_path / "none")]) == 2


def test_real_episodes_verify_within_the_suite_tolerance(tmp_path):
    run_leaderboard(["prioritized-box"], "suite-v2", cells=["tap"], duration=0.1, seeds=1,
                    out=tmp_path, jobs=0, progress=False)  # fmt: skip
    v = verify_results(tmp_path, sample=2)
    assert v.ok, v.markdown()
    assert {"violation_share", "energy_true_min", "diverged"} <= set(v.metrics)


_JSON = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-3, 3)
    | st.floats()
    | st.sampled_from(["ideal", "realistic", "RK4", "abs", "rel", "x"]),
    lambda inner: (
        st.lists(inner, max_size=3)
        | st.dictionaries(st.sampled_from(["abs", "rel", "integrator", "substeps", "x"]), inner)
    ),
    max_leaves=8,
)


@settings(max_examples=150, deadline=None)
@given(st.sampled_from(["sensing", "physics", "tolerances"]), _JSON, st.booleans())
def test_any_json_in_the_new_suite_blocks_is_loaded_or_refused_with_a_suite_error(key, x, entry):
    """Whatever JSON a suite file holds in ``sensing`` (top level or per entry), ``physics`` or
    ``tolerances``, loading gives a suite or a one-line SuiteError, never another exception."""
    e = {"scenario": "tap", "device": "equal", "duration_s": 1.0, "seeds": [0]}
    data = {"suite": "suite-x", "version": 2, "entries": [e]}
    if entry and key == "sensing":
        data["entries"] = [e | {"sensing": x}]
    else:
        data[key] = x
    try:
        s = validate_suite(data)
    except SuiteError as exc:
        assert "\n" not in str(exc)
    else:
        assert s.entries and all(en.sensing in ("ideal", "realistic") for en in s.entries)


def test_refined_variant_runs_finer_physics_under_its_own_records(tmp_path):
    """--refine N: substeps × N per tick, named <name>+refine<N> and stored under that name,
    so a refined episode never reuses (or is reused as) an unrefined one."""
    v2 = load_suite("suite-v2")
    r4 = v2.with_refinement(4)
    assert r4.name == "suite-v2+refine4" and r4.record_name == "suite-v2+refine4"
    assert r4.physics["substeps"] == 4 * v2.physics["substeps"]
    assert r4.physics["integrator"] == v2.physics["integrator"]
    assert v2.with_refinement(1) is v2
    assert r4.with_sensing("ideal").record_name == "suite-v2+refine4"  # variants keep it
    for bad in (0, 9, 2.0, True, "4"):
        with pytest.raises(ValueError, match="refine must be an integer from 1 to 8"):
            v2.with_refinement(bad)
    kw = dict(suite="suite-v2", cells=["approach-hold/equal"], seeds=1, out=tmp_path, jobs=0,
              episode_fn=FAKE, progress=False, field=["tdpa"])  # fmt: skip
    assert run_leaderboard(["tdpa"], **kw).n_run == 2
    res = run_leaderboard(["tdpa"], refine=4, **kw)
    assert res.n_run == 2 and res.n_reused == 0  # not the unrefined episodes
    recs = ResultsStore(tmp_path / RESULTS_FILE).load()
    assert sorted(r["suite"] for r in recs) == ["suite-v2"] * 2 + ["suite-v2+refine4"] * 2
    assert run_leaderboard(["tdpa"], refine=4, **kw).n_reused == 2  # and it resumes
    with pytest.raises(SystemExit) as exc:
        _main(["leaderboard", "--refine", "0", "--out", str(tmp_path)])
    assert exc.value.code == 2


def test_suite_v4_gives_every_pc_its_own_adversary():
    """suite-v4 is suite-v3 plus one cell per built-in PC but none: the stress adversary
    trained against it (agents/stress-<pc>, examples/stress_adversaries.py), on seeds it never
    trained on; every shipped agent is a cell; nothing else of suite-v3 changed."""
    from haptic_gym.operators.trained import list_agents, shipped_card
    from haptic_gym.passivity import BUILTIN

    v3, v4 = load_suite("suite-v3"), load_suite("suite-v4")
    assert v4.version == 4 and v4.sensings == v3.sensings
    assert dict(v4.physics) == dict(v3.physics) and dict(v4.scoring) == dict(v3.scoring)
    assert set(v3.entries) < set(v4.entries)
    new = [e for e in v4.entries if e not in v3.entries]
    owners = {}
    for e in new:
        name = e.scenario.removeprefix("agent:")
        card = shipped_card(name)
        owners[card["env"]["controller"]] = name
        assert e.device == card["env"]["device"] and e.seeds == (1000, 1001, 1002, 1003)
        assert v4.is_chaotic("prioritized-active-set", e.cell_id)  # never crosschecked
    assert set(owners) == set(BUILTIN) - {"none"} and len(new) == 2 * len(owners)
    assert all(owners[pc] == f"stress-{pc}" for pc in owners)
    assert {f"agent:{a}" for a in list_agents()} <= {e.scenario for e in v4.entries}
