"""Leaderboard: suite data, runner (resume, repair, determinism, bad input), Ray, scoring, reports.

Most tests use :func:`haptic_gym.leaderboard.testing.fake_episode` (the real controllers on a
synthetic input stream, ~1 ms per simulated second) and small suites written to ``tmp_path``;
one test runs the real MuJoCo episode, one (``slow``) pip-installs the example plug-in.
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from haptic_gym.harness.store import RESULTS_FILE, ResultsStore, record_key
from haptic_gym.leaderboard.report import markdown_table, scores_json, write_reports
from haptic_gym.leaderboard.runner import run_leaderboard
from haptic_gym.leaderboard.scoring import Stat, bootstrap_ci
from haptic_gym.leaderboard.suite import SuiteError, load_suite, validate_suite
from haptic_gym.leaderboard.testing import fake_episode

ROOT = Path(__file__).resolve().parents[1]
FAKE = "haptic_gym.leaderboard.testing:fake_episode"
SLOW_FAKE = "haptic_gym.leaderboard.testing:slow_fake_episode"
RAISES = "haptic_gym.leaderboard.testing:RaisingController"
NAN = "haptic_gym.leaderboard.testing:NaNController"
EXAMPLE_SRC = ROOT / "examples" / "haptic_gym_example_pc" / "src"


def write_suite(tmp_path: Path, cells, seeds=(0, 1, 2), duration=0.5, name="suite-test") -> Path:
    """A small suite file: ``cells`` is a list of (scenario, device)."""
    data = {
        "suite": name,
        "version": 0,
        "entries": [
            {"scenario": s, "device": d, "duration_s": duration, "seeds": list(seeds)}
            for s, d in cells
        ],
    }
    p = tmp_path / f"{name}.json"
    p.write_text(json.dumps(data))
    return p


CELLS = [("approach-hold", "equal"), ("slide-anisotropic", "weak-j2"), ("tap", "weak-j1-strong-j3")]


def numbers(res) -> list[tuple[str, str, float]]:
    return res.scores().table_numbers()


def same_numbers(a, b) -> bool:
    """Exact equality, with nan equal to nan."""
    if len(a) != len(b):
        return False
    for x, y in zip(a, b, strict=True):
        if x[:2] != y[:2]:
            return False
        if not (x[2] == y[2] or (math.isnan(x[2]) and math.isnan(y[2]))):
            return False
    return True


# ----------------------------------------------------------------------------- suite
def test_suite_v0_is_valid_versioned_data_within_the_time_budget():
    s = load_suite("suite-v0")
    assert s.name == "suite-v0" and s.version == 0
    assert 10 <= len(s.entries) <= 12
    devices = {e.device for e in s.entries}
    assert {"equal", "weak-j2"} <= devices and len(devices) >= 3
    assert all(e.seeds == (0, 1, 2) for e in s.entries)
    # the documented arithmetic: 72 simulated s per controller; 7 closed-form PCs at >= 3x
    # real time and qp at 0.5x must fit 5 min on 2 processes
    sim = sum(e.duration * len(e.seeds) for e in s.entries)
    assert sim == pytest.approx(72.0)
    assert (7 * sim / 3.0 + sim / 0.5) / 2 < 300
    # installed as package data (envs/ -> haptic_gym.assets)
    from importlib import resources

    assert resources.files("haptic_gym.assets").joinpath("suite-v0.json").is_file()


def _entries(n: int = 1, **kw) -> dict:
    """A suite patch with ``n`` copies of one entry, fields overridden by ``kw``."""
    e = {"scenario": "tap", "device": "equal", "duration_s": 1.0, "seeds": [0]} | kw
    return {"entries": [{k: v for k, v in e.items() if v is not None}] * n}


@pytest.mark.parametrize(
    ("patch", "match"),
    [
        ({"version": "0"}, "version"),
        ({"suite": "x+y"}, "suite"),
        ({"entries": []}, "entries"),
        (_entries(duration_s=None), "missing"),
        (_entries(duration_s=-1), "> 0"),
        (_entries(duration_s=float("inf")), "finite"),
        (_entries(seeds=[0, 0]), "distinct"),
        (_entries(seeds=[True]), "seeds"),
        (_entries(scenario="nope"), "unknown scenario"),
        (_entries(device="nope"), "unknown device"),
        (_entries(2), "duplicate"),
        (_entries(color="red"), "unknown keys"),
        ({"scoring": {"ranking": [{"metric": "x", "better": "up"}]}}, "better"),
        ({"scoring": {"composite": {"x": {"weight": 1, "scale": 0}}}}, "scale"),
    ],
)
def test_bad_suites_are_refused_with_the_reason(patch, match):
    data = {
        "suite": "suite-x",
        "version": 0,
        "entries": [{"scenario": "tap", "device": "equal", "duration_s": 1.0, "seeds": [0]}],
    }
    data.update(patch)
    with pytest.raises(SuiteError, match=match):
        validate_suite(data, scenarios=["tap", "approach-hold"], devices=["equal"])


def test_unknown_suite_name_lists_the_available_ones():
    with pytest.raises(SuiteError, match="suite-v0"):
        load_suite("suite-v99")


def test_seed_and_quick_variants_are_named_apart():
    s = load_suite("suite-v0")
    assert s.with_seeds(3) is s
    s5 = s.with_seeds(5)
    assert s5.name == "suite-v0+seeds5" and s5.entries[0].seeds == (0, 1, 2, 3, 4)
    assert s.with_seeds(1).entries[0].seeds == (0,)
    q = s.quick_variant()
    assert q.name == "suite-v0+quick"
    assert all(e.duration <= 0.5 and len(e.seeds) == 1 for e in q.entries)


# ----------------------------------------------------------------------------- scoring
def test_bootstrap_ci_matches_scipy_and_handles_degenerate_samples():
    x = np.array([1.0, 2.0, 4.0, 3.5, 0.5])
    (s,) = bootstrap_ci(x, seed=0)
    ref = stats.bootstrap(
        (x,), np.mean, n_resamples=9999, method="BCa", rng=np.random.default_rng(0)
    ).confidence_interval
    assert (s.low, s.high) == pytest.approx((ref.low, ref.high))
    assert s.low <= s.mean <= s.high and s.mean == pytest.approx(2.2) and s.n == 5
    one, flat, gap, empty = bootstrap_ci(
        [[3.0, np.nan, np.nan], [2.0, 2.0, 2.0], [1.0, np.nan, 5.0], [np.nan] * 3]
    )
    assert one.mean == 3.0 and math.isnan(one.low) and one.n == 1
    assert (flat.low, flat.mean, flat.high) == (2.0, 2.0, 2.0)
    assert gap.n == 2 and gap.mean == 3.0 and gap.low <= 3.0 <= gap.high
    assert math.isnan(empty.mean) and empty.n == 0
    assert bootstrap_ci(x) == bootstrap_ci(x)  # fixed generator: reproducible


# ----------------------------------------------------------------------------- runner
def test_two_runs_in_worker_processes_give_identical_numbers(tmp_path):
    suite = write_suite(tmp_path, CELLS)
    kw = dict(controllers=["tdpa", "prioritized-box"], suite=str(suite), jobs=2,
              episode_fn=FAKE, progress=False, field=["tdpa", "prioritized-box"])  # fmt: skip
    a = run_leaderboard(out=tmp_path / "a", **kw)
    b = run_leaderboard(out=tmp_path / "b", **kw)
    assert a.n_run == b.n_run == 18 and not a.controller_errors
    assert same_numbers(numbers(a), numbers(b))
    ja = scores_json(a.scores())
    jb = scores_json(b.scores())
    assert ja == jb
    assert markdown_table(a.scores()) == markdown_table(b.scores())
    # in-process gives the same numbers as worker processes
    c = run_leaderboard(out=tmp_path / "c", **(kw | {"jobs": 0}))
    assert same_numbers(numbers(a), numbers(c))
    # a second run in the same folder reuses every episode
    again = run_leaderboard(out=tmp_path / "a", **kw)
    assert again.n_run == 0 and again.n_reused == 18
    assert same_numbers(numbers(a), numbers(again))
    # records name the versions
    assert {"haptic_gym", "mujoco", "numpy"} <= set(a.records[0]["versions"])


def test_truncated_or_corrupt_results_file_is_repaired_and_redone(tmp_path):
    suite = write_suite(tmp_path, CELLS[:2], seeds=(0, 1))
    kw = dict(controllers=["tdpa", "norm-limited"], suite=str(suite), jobs=0,
              episode_fn=FAKE, progress=False, out=tmp_path, field=["tdpa"])  # fmt: skip
    first = run_leaderboard(**kw)
    path = tmp_path / RESULTS_FILE
    lines = path.read_bytes().splitlines(keepends=True)
    assert len(lines) == 8
    # flip a digit inside line 3 (valid JSON, wrong CRC) and cut the last line in half
    bad = lines[2].replace(b'"seed": ', b'"seed": 1', 1)
    path.write_bytes(b"".join([*lines[:2], bad, *lines[3:-1], lines[-1][: len(lines[-1]) // 2]]))
    second = run_leaderboard(**kw)
    assert second.repaired == 2 and second.n_run == 2 and second.n_reused == 6
    assert same_numbers(numbers(first), numbers(second))
    recs = ResultsStore(path).load()
    assert len(recs) == 8 and len({record_key(r) for r in recs}) == 8
    assert path.read_bytes().endswith(b"\n")


def test_resume_after_killing_a_run_gives_the_same_table(tmp_path):
    suite = write_suite(tmp_path, CELLS, seeds=(0, 1))
    ctrls = "tdpa,prioritized,prioritized-box"  # built-ins: the CLI runs the whole field
    n_all = 10 * 6  # ten built-ins x 3 cells x 2 seeds
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "haptic_gym.cli", "leaderboard", "--controllers", ctrls,
           "--suite", str(suite), "--out", str(out), "--jobs", "2", "--no-progress",
           "--no-figures", "--episode-fn", SLOW_FAKE]  # fmt: skip
    env = os.environ | {"HAPTIC_GYM_FAKE_SLEEP": "0.25"}
    proc = subprocess.Popen(cmd, env=env, start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)  # fmt: skip
    results = out / RESULTS_FILE
    deadline = time.monotonic() + 30
    try:
        while time.monotonic() < deadline:
            if results.exists() and results.read_bytes().count(b"\n") >= 5:
                break
            time.sleep(0.02)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the run, its workers: the group we started
        proc.wait()
    n_before = results.read_bytes().count(b"\n")
    assert 5 <= n_before < n_all, "the run was not killed halfway"
    # resume with the same (slow) episode function: results of another one are never reused
    resumed = run_leaderboard(ctrls.split(","), str(suite), out=out, jobs=2,
                              episode_fn=SLOW_FAKE, progress=False)  # fmt: skip
    assert resumed.n_reused >= 5 and resumed.n_reused + resumed.n_run == n_all
    recs = ResultsStore(results).load()
    assert len(recs) == n_all and len({record_key(r) for r in recs}) == n_all  # no loss, no dupes
    whole = run_leaderboard(ctrls.split(","), str(suite), out=tmp_path / "whole", jobs=0,
                            episode_fn=FAKE, progress=False)  # fmt: skip
    assert markdown_table(resumed.scores()) == markdown_table(whole.scores())
    assert same_numbers(numbers(resumed), numbers(whole))


def test_bad_input_is_reported_and_the_run_goes_on(tmp_path):
    suite = write_suite(tmp_path, [("tap", "equal"), ("no-such-scenario", "equal"),
                                   ("approach-hold", "bogus-device")], seeds=(0, 1))  # fmt: skip
    names = ["tdpa", "nope", "no_such_module.x:Y", "haptic_gym.passivity:Nope", RAISES, NAN]
    res = run_leaderboard(names, str(suite), out=tmp_path, jobs=2, episode_fn=FAKE,
                          progress=False, field=["tdpa"])  # fmt: skip
    assert set(res.controller_errors) == {"nope", "no_such_module.x:Y", "haptic_gym.passivity:Nope"}
    assert "unknown controller" in res.controller_errors["nope"]
    assert "cannot import" in res.controller_errors["no_such_module.x:Y"]
    assert set(res.entry_errors) == {"no-such-scenario/equal", "approach-hold/bogus-device"}
    sc = res.scores()
    assert sc.ranking[0]["controller"] == "tdpa"
    assert sc.ranking[0]["failed"] == 0 and sc.ranking[0]["metrics"]["energy_true_min"].n == 2
    errs = {(e["controller"], e["error"].split(":")[0]) for e in sc.errors}
    assert errs == {(RAISES, "RuntimeError"), (NAN, "FloatingPointError")}
    for r in sc.ranking[1:]:
        assert r["failed"] == 2 and r["score"].mean == 0.0  # every episode failed: scores 0
    paths = write_reports(sc, tmp_path / "rep", res.entry_errors, figures=False)
    md = paths["md"].read_text()
    for s in ["nope", "no-such-scenario/equal", "deliberate failure", "non-finite force"]:
        assert s in md
    # the tdpa episodes are kept; the broken ones are tried again next time (code may be fixed)
    again = run_leaderboard(names, str(suite), out=tmp_path, jobs=0, episode_fn=FAKE,
                            progress=False, field=["tdpa"])  # fmt: skip
    assert again.n_reused == 2 and again.n_run == 4


def test_reports_markdown_csv_json_and_figures(tmp_path):
    suite = write_suite(tmp_path, CELLS[:2], seeds=(0, 1, 2))
    res = run_leaderboard(["tdpa", "prioritized-box"], str(suite), out=tmp_path, jobs=0,
                          episode_fn=FAKE, progress=False,
                          field=["tdpa", "prioritized-box"])  # fmt: skip
    paths = write_reports(res.scores(), tmp_path, res.entry_errors, {"episodes run": res.n_run})
    for p in paths.values():
        assert p.stat().st_size > 0
    table = markdown_table(res.scores()).splitlines()
    assert table[0].startswith("| rank | controller | gate | score IQM")
    assert len(table) == 4 and table[2].startswith("| 1 |")
    rows = list(csv.DictReader(paths["csv"].open()))
    overall = [r for r in rows if r["cell"] == "ALL" and r["metric"] == "energy_true_min"]
    assert len(overall) == 2 and all(float(r["ci_low"]) <= float(r["mean"]) for r in overall)
    data = json.loads(paths["json"].read_text())
    assert data["suite"]["suite"] == "suite-test" and data["versions"]["mujoco"]
    assert data["ranking"][0]["rank"] == 1
    assert set(data["cells"]["tdpa"]) == {"approach-hold/equal", "slide-anisotropic/weak-j2"}
    for fig in ("fig_metrics", "fig_heatmap", "fig_pareto", "fig_poi", "fig_profiles"):
        assert paths[fig].read_bytes()[:4] == b"\x89PNG"
    assert paths["html"].read_text(encoding="utf-8").count("data:image/png;base64,") == 5


@pytest.mark.parametrize("diffs", [[], ["mujoco 4.1.0 (lock 4.0.1)"]])
def test_results_and_reports_record_the_environment(tmp_path, monkeypatch, diffs):
    """Every record and report names where it ran; a report made under versions other than the
    lock's says so first."""
    from haptic_gym import provenance

    monkeypatch.setattr(provenance, "lock_differences", lambda: list(diffs))
    suite = write_suite(tmp_path, CELLS[:1], seeds=(0,))
    res = run_leaderboard(["tdpa"], str(suite), out=tmp_path, jobs=0, episode_fn=FAKE,
                          progress=False)  # fmt: skip
    stored = ResultsStore(tmp_path / RESULTS_FILE).load()
    assert stored and all(r["environment"]["lock_differences"] == diffs for r in stored)
    assert stored[0]["environment"]["packages"]["numpy"] == np.__version__
    paths = write_reports(res.scores(), tmp_path, figures=False)
    md = paths["md"].read_text(encoding="utf-8").splitlines()
    data = json.loads(paths["json"].read_text())
    assert data["environment"]["lock_differences"] == diffs
    assert data["environment"]["packages"] == stored[0]["environment"]["packages"]
    if diffs:
        assert md[2].startswith("> **Not the locked versions**") and diffs[0] in md[2]
        assert "(NOT the versions of requirements/lock.txt)" in md[4]
    else:
        assert not any("Not the locked" in line for line in md)
        assert md[2].startswith("Suite `suite-test`")
        assert "(the versions of requirements/lock.txt)" in md[2]


# ----------------------------------------------------------------------------- ray
@pytest.mark.slow
def test_ray_backend_gives_the_same_numbers_as_local(tmp_path):
    pytest.importorskip("ray", reason="Ray not installed (pip install 'haptic-gym[ray]')")
    suite = write_suite(tmp_path, CELLS[:2], seeds=(0, 1))
    kw = dict(controllers=["tdpa", "prioritized-box"], suite=str(suite), jobs=2,
              episode_fn=FAKE, progress=False)  # fmt: skip
    local = run_leaderboard(out=tmp_path / "local", **kw)
    ray_ = run_leaderboard(out=tmp_path / "ray", backend="ray", **kw)
    n = len(ray_.controllers) * 2 * 2  # the field and the entries, 2 cells x 2 seeds
    assert ray_.controllers == local.controllers and n == 40
    assert ray_.n_run == n and ray_.backend == "ray"
    assert same_numbers(numbers(local), numbers(ray_))
    lines = (tmp_path / "ray" / RESULTS_FILE).read_bytes().count(b"\n")
    assert lines == n  # the driver wrote the results file: resume works the same


# ----------------------------------------------------------------------------- plug-ins
def test_example_controller_by_import_path_is_ranked(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(EXAMPLE_SRC))
    suite = write_suite(tmp_path, CELLS[:1], seeds=(0, 1))
    path = "haptic_gym_example_pc:ClippedTDPA"
    res = run_leaderboard([path, "tdpa"], str(suite), out=tmp_path, jobs=0, episode_fn=FAKE,
                          progress=False)  # fmt: skip
    sc = res.scores()
    assert not res.controller_errors and not sc.errors
    row = next(r for r in sc.ranking if r["controller"] == path)
    assert row["metrics"]["violation_share"].mean == 0.0  # clipped into the box
    assert f"`{path}`" in markdown_table(sc)


@pytest.mark.slow
def test_installed_example_plugin_appears_in_the_table(tmp_path, build_backend):
    pip = [sys.executable, "-m", "pip", "-q"]
    subprocess.run([*pip, "install", "--no-deps", "--no-build-isolation", "-e",
                    str(EXAMPLE_SRC.parent)], check=True)  # fmt: skip
    try:
        suite = write_suite(tmp_path, CELLS[:1], seeds=(0,), duration=0.1)
        cmd = [sys.executable, "-m", "haptic_gym.cli", "leaderboard", "--suite", str(suite),
               "--out", str(tmp_path / "out"), "--jobs", "0", "--no-progress", "--no-figures",
               "--episode-fn", FAKE]  # fmt: skip
        out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
        assert "| `example-clipped-tdpa` |" in out  # found through the entry point, unnamed
        assert "| `prioritized-box` |" in out
    finally:
        subprocess.run([*pip, "uninstall", "-y", "haptic-gym-example-pc"], check=True)


# ----------------------------------------------------------------------------- CLI, bench
def test_cli_parses_every_documented_option():
    from haptic_gym.cli import build_parser

    p = build_parser()
    a = p.parse_args(["leaderboard", "--controllers", "a,b", "--suite", "suite-v0", "--seeds",
                      "2", "--out", "x", "--jobs", "2", "--backend", "ray", "--address", "auto",
                      "--quick"])  # fmt: skip
    assert (a.controllers, a.seeds, a.jobs, a.backend, a.address, a.quick) == (
        "a,b",
        2,
        2,
        "ray",
        "auto",
        True,
    )
    assert p.parse_args(["leaderboard"]).out == os.path.join("haptic_gym_out", "leaderboard")
    assert p.parse_args(["bench", "leaderboard"]).what == "leaderboard"
    assert p.parse_args(["bench", "controllers"]).what == "controllers"


def test_cli_prints_the_table_and_reports_a_bad_suite(tmp_path, capsys):
    from haptic_gym.cli import main

    suite = write_suite(tmp_path, CELLS[:1], seeds=(0,))
    rc = main(["leaderboard", "--controllers", "tdpa,nope", "--suite", str(suite), "--out",
               str(tmp_path), "--jobs", "0", "--no-progress", "--episode-fn", FAKE])  # fmt: skip
    out = capsys.readouterr().out
    assert rc == 0 and "`tdpa` |" in out and "`nope`" in out
    assert "Reference field" in out and "`qp`" in out  # the built-in field runs with tdpa
    assert main(["leaderboard", "--suite", "suite-v99", "--out", str(tmp_path)]) == 2


def test_bench_leaderboard_reports_episodes_per_minute_and_scaling():
    from haptic_gym.leaderboard.bench import bench_leaderboard

    b = bench_leaderboard(jobs=(1, 2), n_episodes=4, duration=0.5, episode_fn=SLOW_FAKE)
    assert [r["jobs"] for r in b["rows"]] == [1, 2]
    assert all(r["episodes"] == 4 and r["errors"] == 0 for r in b["rows"])
    assert b["scaling"] > 0 and "episodes/min" in b["markdown"]


# ----------------------------------------------------------------------------- real episode
def test_real_episodes_end_to_end(tmp_path):
    suite = write_suite(tmp_path, [("approach-hold", "equal")], seeds=(0,), duration=0.2)
    res = run_leaderboard(["tdpa", "prioritized-box", RAISES, NAN], str(suite), out=tmp_path,
                          jobs=2, progress=False, field=["tdpa", "prioritized-box"])  # fmt: skip
    sc = res.scores()
    ok = [r for r in sc.ranking if r["controller"] not in (RAISES, NAN)]
    assert [r["failed"] + r["diverged"] for r in ok] == [0, 0]
    assert {r["controller"] for r in sc.ranking[2:]} == {RAISES, NAN}  # failures rank last
    for r in ok:
        for m in ("energy_true_min", "violation_share", "force_rms_error", "inversion_share"):
            assert math.isfinite(r["metrics"][m].mean)
    assert {e["controller"] for e in sc.errors} == {RAISES, NAN}  # NaN: raised or diverged
    assert res.records[0]["metrics"]["ticks"] == pytest.approx(1000.0)


def test_fake_episode_is_deterministic_and_validates_names():
    a = fake_episode("tdpa", "tap", 3, "weak-j2", 0.5)
    b = fake_episode("tdpa", "tap", 3, "weak-j2", 0.5)
    a.pop("wall_time_s"), b.pop("wall_time_s")
    assert a == b
    with pytest.raises(ValueError, match="scenario"):
        fake_episode("tdpa", "nope")
    with pytest.raises(ValueError, match="unknown controller"):
        fake_episode("nope", "tap")
    assert isinstance(Stat(1.0, 0.0, 2.0, 3).to_dict()["mean"], float)


def test_results_from_another_episode_function_are_not_reused(tmp_path):
    """A dry run with one episode function must not be served back to a run with another."""
    from haptic_gym.leaderboard.runner import run_leaderboard

    kw = {"suite": "suite-v0", "out": tmp_path, "jobs": 0, "quick": True, "progress": False}
    first = run_leaderboard(
        ["none"], episode_fn="haptic_gym.leaderboard.testing:fake_episode", **kw
    )
    assert first.n_run > 0 and first.n_reused == 0
    same = run_leaderboard(["none"], episode_fn="haptic_gym.leaderboard.testing:fake_episode", **kw)
    assert same.n_run == 0 and same.n_reused == first.n_run
    other = run_leaderboard(
        ["none"], episode_fn="haptic_gym.leaderboard.testing:slow_fake_episode", **kw
    )
    assert other.n_reused == 0 and other.n_run == first.n_run


def test_report_only_modules_stay_out_of_the_episode_path():
    """The source digest leaves out the REPORT_ONLY modules so that re-scoring reuses stored
    episodes; that is only right while running an episode imports none of them."""
    import subprocess
    import sys

    from haptic_gym.harness.versions import REPORT_ONLY

    code = (
        "import sys\n"
        "from haptic_gym.harness.episode import run_one\n"
        "from haptic_gym.scenarios import run_episode\n"
        "run_episode('none', 'approach-hold', seed=0, duration=0.04)\n"
        "print('\\n'.join(sorted(m for m in sys.modules if m.startswith('haptic_gym'))))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.split()
    loaded = {m.replace(".", "/") + ".py" for m in out}
    for rel in REPORT_ONLY:
        assert f"haptic_gym/{rel}" not in loaded, f"running an episode imports {rel}"
    assert "haptic_gym/scenarios.py" in loaded  # the check sees the episode's imports


def test_report_only_names_existing_files():
    """A REPORT_ONLY entry that no longer names a file (a module moved) would put the moved
    module back into the source digest unnoticed."""
    from pathlib import Path

    import haptic_gym
    from haptic_gym.harness.versions import REPORT_ONLY

    root = Path(haptic_gym.__file__).resolve().parent
    missing = [rel for rel in REPORT_ONLY if not (root / rel).is_file()]
    assert not missing, f"REPORT_ONLY names files that do not exist: {missing}"
