"""The reference field (issue 22, item 3): no entry moves another by joining, scores are
clipped against the field, the gate's rendering check, ``all`` and the ``--quick`` notes."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from haptic_gym.leaderboard.aggregate import field_scores, min_max_scores
from haptic_gym.leaderboard.plan import reference_field, resolve_controllers
from haptic_gym.leaderboard.report import markdown_report, scores_json
from haptic_gym.leaderboard.runner import run_leaderboard
from haptic_gym.leaderboard.scoring import score
from haptic_gym.leaderboard.suite import load_suite, validate_suite
from haptic_gym.passivity import BUILTIN

REFERENCE = Path(__file__).resolve().parent.parent / "docs" / "reference" / "suite-v3.jsonl.gz"
FAKE = "haptic_gym.leaderboard.testing:fake_episode"
DROP = "haptic_gym.leaderboard.testing:DropWallController"
CELLS = [("approach-hold", "equal"), ("tap", "weak-j2")]
SEEDS = (0, 1)


def _suite():
    return validate_suite(
        {"suite": "suite-field", "version": 0,
         "entries": [{"scenario": s, "device": d, "duration_s": 1.0, "seeds": list(SEEDS)}
                     for s, d in CELLS],
         "scoring": {"n_resamples": 100, "ci_method": "percentile"}},
        check_names=False,
    )  # fmt: skip


metric = st.floats(1e-4, 10.0)
episode = st.one_of(
    st.none(),  # the episode raised
    st.fixed_dictionaries(
        {"energy_true_min": metric.map(lambda x: -x), "force_rms_error": metric,
         "chatter_share": st.floats(0.0, 1.0), "violation_share": st.floats(0.0, 0.002),
         "inversion_share": st.floats(0.0, 0.02), "contact_force_mean": metric,
         "diverged": st.just(0.0)}
    ),
)  # fmt: skip
table = st.lists(episode, min_size=len(CELLS) * len(SEEDS), max_size=len(CELLS) * len(SEEDS))


def _records(name, eps):
    out = []
    for k, m in enumerate(eps):
        sc, dev = CELLS[k // len(SEEDS)]
        out.append({"suite": "suite-field", "controller": name, "scenario": sc, "device": dev,
                    "seed": SEEDS[k % len(SEEDS)], "metrics": m,
                    "error": None if m else "RuntimeError: boom"})  # fmt: skip
    return out


def _view(sc, names):
    rows = {r["controller"]: r for r in sc.ranking}
    return {
        c: (rows[c]["rank"], rows[c]["tied"], rows[c]["n_gate"], rows[c]["score"].mean,
            sc.episode_scores[c])
        for c in names
    }  # fmt: skip


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    field_tables=st.lists(table, min_size=1, max_size=3),
    entry_tables=st.lists(table, min_size=1, max_size=3),
)
def test_joining_entries_never_moves_a_field_member_or_another_entry(field_tables, entry_tables):
    suite = _suite()
    field = ["none", *[f"f{i}" for i in range(len(field_tables) - 1)]]
    entries = [f"e{i}" for i in range(len(entry_tables))]
    recs = [r for n, t in zip(field, field_tables, strict=True) for r in _records(n, t)]
    extra = [r for n, t in zip(entries, entry_tables, strict=True) for r in _records(n, t)]
    alone = score(recs, suite, field, field=field)
    joined = score(recs + extra, suite, field + entries, field=field)
    assert joined.reference_field == field and joined.entries == sorted(
        entries, key=[r["controller"] for r in joined.ranking].index
    )
    assert _view(alone, field) == _view(joined, field)  # score, rank, gate, every episode
    for e in entries:  # an entry's row is the same with or without the other entries
        mine = [r for r in extra if r["controller"] == e]
        one = score(recs + mine, suite, [*field, e], field=field)
        assert _view(one, [e]) == _view(joined, [e])
        assert all(0.0 <= x <= 1.0 for xs in joined.episode_scores[e].values() for x in xs)


def test_field_scores_clip_beyond_the_field_and_equal_min_max_inside_it():
    f = np.array([1.0, 2.0, 3.0, np.nan])
    assert np.array_equal(field_scores(f, f), min_max_scores(f))
    assert field_scores(np.array([0.5, 2.0, 4.0, np.inf]), f).tolist() == [1.0, 0.5, 0.0, 0.0]
    same = np.array([2.0, 2.0])
    assert field_scores(np.array([1.0, 2.0, 3.0]), same).tolist() == [1.0, 1.0, 0.0]
    assert field_scores(np.array([1.0]), np.array([np.nan])).tolist() == [0.0]


def test_all_names_every_builtin_and_the_field_is_the_builtins():
    assert reference_field() == tuple(BUILTIN) and "none" in reference_field()
    names, errors = resolve_controllers(
        ["tdpa", "all", "haptic_gym.leaderboard.testing:NaNController"]
    )
    assert names[:1] == ["tdpa"] and set(names) == {*BUILTIN, names[-1]} and not errors


# ----------------------------------------------------------------------------- reference records
@pytest.fixture(scope="module")
def reference():
    from haptic_gym.leaderboard.crosscheck import read_results

    recs, bad = read_results(REFERENCE)
    assert bad == 0 and len(recs) == 1760
    suite = load_suite("suite-v3")
    return recs, replace(
        suite, scoring=dict(suite.scoring, n_resamples=100, ci_method="percentile")
    )


def test_reference_builtins_score_as_before_and_none_fails_the_rendering_check(reference):
    """On the committed suite-v3 records: every built-in's per-episode scores are the old
    min-max over the run's controllers, and the rendering check fails no built-in anywhere."""
    recs, suite = reference
    assert any(g["label"] == "rendering" for g in suite.scoring["gate"])
    sc = score(recs, suite, list(BUILTIN))
    assert sc.reference_field == list(BUILTIN) and not sc.entries
    for row in sc.ranking:
        assert not [g for g in row["gate"] if g["check"] == "rendering"], row["controller"]
    # the old normalization, computed here from the raw metrics of one cell
    e = suite.entries[0]
    key = (e.scenario, e.device, e.sensing)
    by = {(r["controller"], r["seed"]): r["metrics"] for r in recs
          if (r["scenario"], r["device"], r.get("sensing", "ideal")) == key}  # fmt: skip
    total = {c: np.zeros(len(e.seeds)) for c in BUILTIN}
    wsum = 0.0
    for spec in suite.scoring["aggregate"]:
        costs = np.array([[by[(c, s)][spec["metric"]] for s in e.seeds] for c in BUILTIN])
        costs = -costs if spec["better"] == "higher" else costs
        if spec.get("scale") == "log":
            costs = np.log10(np.maximum(costs, spec["floor"]))
        s = min_max_scores(costs)
        for i, c in enumerate(BUILTIN):
            total[c] += spec["weight"] * s[i]
        wsum += spec["weight"]
    for c in BUILTIN:
        assert sc.episode_scores[c][e.label] == (total[c] / wsum).tolist()


def test_a_pc_that_drops_the_wall_fails_the_rendering_check_everywhere(reference):
    """Records of a PC that renders no force once in deficit (the mean contact force 0.13 N of
    none's 28 N, measured on approach-hold/equal; see the slow test): none's records with the
    force gone. It would pass passivity, limits and pulling; it fails rendering in every cell,
    which disqualifies the cell (every other check fails with it, as for a failed episode), so
    it ranks after every built-in; it moves no built-in's score."""
    recs, suite = reference
    drop = []
    for r in recs:
        if r["controller"] == "none":
            m = dict(r["metrics"])
            m |= {"contact_force_mean": 0.005 * m["contact_force_mean"], "energy_true_min": 0.0,
                  "force_rms_error": m["contact_force_mean"], "chatter_share": 0.0}  # fmt: skip
            drop.append(r | {"controller": "drop-wall", "metrics": m})
    base = score(recs, suite, list(BUILTIN))
    sc = score(recs + drop, suite, [*BUILTIN, "drop-wall"])
    row = next(r for r in sc.ranking if r["controller"] == "drop-wall")
    own = [g for g in row["gate"] if not g.get("because")]
    assert {g["check"] for g in own} == {"rendering"} and len(own) == len(suite.entries)
    assert all(g["because"] == "rendering" for g in row["gate"] if g not in own)
    assert row["n_gate"] == len(suite.entries) * len(suite.scoring["gate"])
    assert not row["in_field"]
    passing = next(r for r in sc.ranking if r["controller"] == "prioritized-active-set")
    assert passing["n_gate"] == 0 and passing["rank"] == 1
    assert row["rank"] > max(r["rank"] for r in sc.ranking if r["in_field"] and not r["reference"])
    for c in BUILTIN:
        assert sc.episode_scores[c] == base.episode_scores[c]


# ----------------------------------------------------------------------------- runs and reports
def test_a_plugin_run_alone_runs_the_field_and_quick_says_so(tmp_path):
    res = run_leaderboard([DROP], "suite-v3", quick=True, cells=["tap"], out=tmp_path, jobs=0,
                          episode_fn=FAKE, progress=False)  # fmt: skip
    assert res.field == list(BUILTIN) and res.controllers == [*BUILTIN, DROP]
    sc = res.scores()
    assert sc.reference_field == list(BUILTIN) and sc.entries == [DROP]
    assert not any("not applied" in n for n in sc.rule["notes"])  # gated against none
    md = markdown_report(sc)
    assert "--quick smoke test, not the full suite's verdicts" in md
    assert "Reference field (10)" in md and "`(" in md  # the entry's parenthesized rank
    js = scores_json(sc)
    assert js["quick"] and js["field"] == list(BUILTIN) and "--quick" in js["quick_note"]
    assert [r["in_field"] for r in js["ranking"] if r["controller"] == DROP] == [False]
    again = run_leaderboard([DROP, "tdpa"], "suite-v3", quick=True, cells=["tap"], out=tmp_path,
                            jobs=0, episode_fn=FAKE, progress=False)  # fmt: skip
    assert again.n_run == 0  # the field's episodes are reused from the folder
    full = scores_json(run_leaderboard(["tdpa"], "suite-v3", cells=["tap"], seeds=1,
                                       out=tmp_path / "b", jobs=0, episode_fn=FAKE,
                                       progress=False).scores())  # fmt: skip
    assert not full["quick"] and full["quick_note"] == ""


@pytest.mark.slow
def test_drop_wall_plugin_fails_the_rendering_check_on_real_episodes(tmp_path):
    """The zero-force-in-deficit PC, as a plug-in, on two cells for 1 s (about 30 s)."""
    res = run_leaderboard([DROP], "suite-v3", cells=["approach-hold/equal/ideal",
                          "tap/weak-j2/ideal"], seeds=1, duration=1.0, out=tmp_path, jobs=0,
                          progress=False, field=["none", "prioritized-active-set"])  # fmt: skip
    sc = res.scores()
    rows = {r["controller"]: r for r in sc.ranking}
    own = [g for g in rows[DROP]["gate"] if not g.get("because")]
    assert {g["check"] for g in own} == {"rendering"} and len(own) == 2  # both cells
    # a failed rendering check disqualifies its cell: every other check fails with it
    assert all(g["because"] == "rendering" for g in rows[DROP]["gate"] if g not in own)
    assert rows[DROP]["n_gate"] == 2 * len(res.suite.scoring["gate"])
    assert not [g for g in rows["prioritized-active-set"]["gate"] if g["check"] == "rendering"]
    f = [sc.cells[c]["approach-hold/equal"]["contact_force_mean"].mean for c in (DROP, "none")]
    assert math.isfinite(f[1]) and f[0] < 0.1 * f[1]
    json.dumps(scores_json(sc))
