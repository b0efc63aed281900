"""The process boundary around plug-in PCs (issue 22): a plug-in that exits, crashes, hangs,
raises, prints or reaches for the simulator fails or stays harmless in its own episodes, and
everyone else's numbers do not move.

The hostile plug-ins are in ``tests/plugins/hostile_pcs.py``: TDPA except for one misdeed,
which starts on its first dissipating tick. Episodes are 0.6 s of ``approach-hold`` (contact
from about 0.37 s), so each misdeed happens.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from haptic_gym.harness.episode import run_one
from haptic_gym.passivity import make_controller
from haptic_gym.passivity.isolation import (
    IsolatedController,
    IsolationSettings,
    PluginFailure,
    close_all,
    probe,
    using,
)

PLUGINS = Path(__file__).parent / "plugins"
DURATION = 0.6


@pytest.fixture(autouse=True)
def _plugins_on_path(monkeypatch):
    monkeypatch.syspath_prepend(str(PLUGINS))
    yield
    close_all()


def _episode(controller: str, tmp_path: Path, **settings) -> dict:
    iso = IsolationSettings(log_dir=str(tmp_path / "logs"), **settings).to_dict()
    return run_one(
        {
            "suite": "t",
            "controller": controller,
            "scenario": "approach-hold",
            "device": "equal",
            "seed": 0,
            "duration": DURATION,
            "isolation": iso,
        }
    )


@pytest.fixture(scope="module")
def tdpa_record() -> dict:
    return run_one(
        {
            "suite": "t",
            "controller": "tdpa",
            "scenario": "approach-hold",
            "device": "equal",
            "seed": 0,
            "duration": DURATION,
        }
    )


def _same_metrics(a: dict, b: dict) -> None:
    ma = {k: v for k, v in a["metrics"].items() if k != "wall_time_s"}
    mb = {k: v for k, v in b["metrics"].items() if k != "wall_time_s"}
    assert ma.keys() == mb.keys()
    for k in ma:
        assert ma[k] == pytest.approx(mb[k], rel=1e-12, abs=1e-15), k


def test_isolated_step_matches_in_process_with_geometry():
    """The same PC across the boundary gives the same numbers, tick by tick, geometry and
    inertia included (prioritized-active-set reads both)."""
    spec = "haptic_gym.passivity:PrioritizedActiveSet"
    iso = IsolatedController(spec, settings=IsolationSettings())
    ref = make_controller(spec)
    assert iso.uses_geometry and ref.uses_geometry
    rng = np.random.default_rng(3)
    for pc in (iso, ref):
        pc.reset()
        pc.set_geometry(None, np.diag([0.02, 0.01, 0.005]))
    for i in range(400):
        f, v = rng.normal(size=3) * 3.0, rng.normal(size=3) * 0.2
        fmax, dx, held = rng.uniform(0.5, 3.0, 3), v * 2e-4, rng.normal(size=3)
        g = rng.normal(size=3) if i % 3 else None
        outs = []
        for pc in (iso, ref):
            pc.set_geometry(g)
            r = pc.step(f, v, fmax, dx, held)
            outs.append((r.f_cmd.copy(), r.energy, r.dissipated, r.alpha, r.alpha_o, pc.energy))
        np.testing.assert_allclose(outs[0][0], outs[1][0], rtol=1e-12, atol=1e-15)
        assert outs[0][1:] == pytest.approx(outs[1][1:], rel=1e-12, abs=1e-18)


def test_probe_builds_in_a_child_and_refuses_one_that_exits_there():
    info = probe("hostile_pcs:Prints")
    assert info["ok"] and info["name"] == "hostile"
    with pytest.raises(PluginFailure, match=r"exited with code 3 while starting"):
        probe("hostile_pcs:ExitsAtImport")


def test_planner_does_not_import_plugins_into_the_scoring_process():
    from haptic_gym.leaderboard.plan import resolve_controllers

    sys.modules.pop("hostile_pcs", None)
    names, errors = resolve_controllers(["tdpa", "hostile_pcs:Prints", "hostile_pcs:ExitsAtImport"])
    assert names == ["tdpa", "hostile_pcs:Prints", "hostile_pcs:ExitsAtImport"]
    assert list(errors) == ["hostile_pcs:ExitsAtImport"]
    assert "\n" not in errors["hostile_pcs:ExitsAtImport"]
    assert "hostile_pcs" not in sys.modules  # probed in children only


@pytest.mark.parametrize(
    ("plugin", "message"),
    [
        ("Exits", r"tried to end its process in step: SystemExit: 0"),
        ("HardExits", r"process exited with code 1 while stepping"),
    ],
)
def test_a_plugin_that_ends_its_process_fails_its_episode_in_one_line(plugin, message, tmp_path):
    rec = _episode(f"hostile_pcs:{plugin}", tmp_path)
    assert rec["metrics"] is None
    assert rec["error"].startswith("PluginFailure: ")
    assert "\n" not in rec["error"]
    assert rec["isolation"] == "process"
    import re

    assert re.search(message, rec["error"]), rec["error"]


def test_a_hanging_plugin_misses_its_deadline(tmp_path):
    t0 = time.perf_counter()
    rec = _episode("hostile_pcs:Sleeps", tmp_path, call_timeout=0.5)
    assert "gave no answer within 0.5 s while stepping" in rec["error"]
    assert time.perf_counter() - t0 < 60.0  # not 10 s per call for 1,000 calls


def test_a_slow_plugin_overruns_the_episode_limit(tmp_path):
    rec = _episode("hostile_pcs:Prints", tmp_path, episode_timeout=0.05)
    assert "overran the episode's wall-clock limit of 0.05 s" in rec["error"]


def test_a_raising_plugin_diverges_blamed_on_it(tmp_path):
    rec = _episode("hostile_pcs:Raises", tmp_path)
    assert rec["error"] is None
    assert rec["metrics"]["diverged"] == 1.0
    assert "ValueError: a plug-in bug" in rec["reason"]


def test_a_printing_plugin_is_silent_and_scores_as_tdpa(tmp_path, capfd, tdpa_record):
    rec = _episode("hostile_pcs:Prints", tmp_path)
    out, err = capfd.readouterr()
    assert "hello from the plug-in" not in out + err
    log = (tmp_path / "logs" / "plugin-hostile_pcs_Prints.log").read_text()
    assert "hello from the plug-in, tick 1" in log
    _same_metrics(rec, tdpa_record)


@pytest.mark.parametrize("plugin", ["DisablesWall", "ReadsQvel"])
def test_the_gc_cheats_find_nothing_across_the_boundary(plugin, tmp_path, tdpa_record):
    """Isolated, the plug-ins that reach for the loop or MjData through gc score exactly as
    TDPA; in-process (the trusted mode) the same code does reach them, so the test can fail."""
    rec = _episode(f"hostile_pcs:{plugin}", tmp_path)
    assert rec["error"] is None and rec["reason"] == ""
    _same_metrics(rec, tdpa_record)
    trusted = _episode(f"hostile_pcs:{plugin}", tmp_path, mode="in-process")
    assert trusted["isolation"] == "in-process"
    if plugin == "ReadsQvel":
        assert "found the simulator's MjData" in trusted["reason"]
    else:
        assert trusted["metrics"] != rec["metrics"]


def test_settings_are_checked_in_one_line():
    with pytest.raises(ValueError, match=r"call_timeout must be a finite number of seconds > 0"):
        IsolationSettings(call_timeout=math.nan)
    with pytest.raises(ValueError, match=r"mode 'sandbox' is not one of"):
        IsolationSettings(mode="sandbox")
    with pytest.raises(ValueError, match=r"unknown plug-in isolation setting"):
        IsolationSettings.from_dict({"deadline": 1})


def test_library_default_is_in_process_and_the_harness_isolates():
    from haptic_gym.envs.physics import make_pc

    assert not isinstance(make_pc("hostile_pcs:Prints"), IsolatedController)
    with using(IsolationSettings()):
        assert isinstance(make_pc("hostile_pcs:Prints"), IsolatedController)
        assert not isinstance(make_pc("tdpa"), IsolatedController)  # built-ins: compiled


def _confined() -> bool:
    return probe("hostile_pcs:Prints").get("confinement") == "seccomp"


def test_a_confined_plugin_cannot_open_files_or_signal_the_scorer(tmp_path, monkeypatch):
    if not _confined():
        pytest.skip(f"plug-in processes not confined here: {probe('hostile_pcs:Prints')}")
    target = tmp_path / "results.jsonl"
    target.write_text("")
    monkeypatch.setenv("HOSTILE_TARGET", str(target))
    rec = _episode("hostile_pcs:OpensResults", tmp_path)
    assert "PermissionError" in rec["reason"], rec
    assert target.read_text() == ""
    rec = _episode("hostile_pcs:KillsScorer", tmp_path)  # this test process survives it
    assert "PermissionError" in rec["reason"], rec


def test_the_example_plugin_scores_the_same_across_the_boundary(tmp_path, monkeypatch):
    """The documented contract (``_kn``, ``name``, ``summary``) works unchanged isolated: the
    example plug-in's episode has the same numbers in its own process as in-process."""
    monkeypatch.syspath_prepend(
        str(Path(__file__).parents[1] / "examples/haptic_gym_example_pc/src")
    )
    spec = "haptic_gym_example_pc:ClippedTDPA"
    isolated = _episode(spec, tmp_path)
    trusted = _episode(spec, tmp_path, mode="in-process")
    assert isolated["error"] is None and isolated["isolation"] == "process"
    assert isolated["metrics"]["contact_share"] > 0.0
    _same_metrics(isolated, trusted)


def test_a_trusted_run_marks_its_plugin_rows_in_process(tmp_path):
    """--trusted-plugins rows say so in the table and the JSON; the default run's do not, and
    a trusted run does not reuse the isolated run's records of the plug-in (nor the reverse)."""
    import json

    from haptic_gym.leaderboard.report import write_reports
    from haptic_gym.leaderboard.runner import run_leaderboard
    from tests.test_leaderboard import CELLS, FAKE, write_suite

    suite = write_suite(tmp_path, CELLS[:1], seeds=(0,), duration=0.1)
    kw = dict(suite=str(suite), out=tmp_path / "o", jobs=0, episode_fn=FAKE, progress=False,
              field=["none", "tdpa"])  # fmt: skip
    plug = "hostile_pcs:Prints"
    iso = run_leaderboard(["tdpa", plug], **kw)
    trusted = run_leaderboard(["tdpa", plug], **kw, isolation=IsolationSettings(mode="in-process"))
    assert trusted.n_run == 1 and trusted.n_reused == 2  # only the plug-in's episode again
    for res, marked in ((iso, False), (trusted, True)):
        paths = write_reports(res.scores(), tmp_path / ("t" if marked else "i"), figures=False)
        md = paths["md"].read_text()
        assert (f"{plug} (in-process)" in md) is marked
        rows = {r["controller"]: r for r in json.loads(paths["json"].read_text())["ranking"]}
        assert rows[plug]["in_process"] is marked and rows["tdpa"]["in_process"] is False
