"""The leaderboard's one ranking: gate, normalized score, IQM, bootstrap, probability of
improvement and profiles (issue 14).

The ranking tests score a synthetic results table, built record by record, that holds ties,
gate failures of every kind and a dominated row; the statistics are checked against hand
computations and a brute-force enumeration of the bootstrap.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from haptic_gym.leaderboard.aggregate import (
    iqm,
    min_max_scores,
    performance_profile,
    probability_of_improvement,
    stratified_bootstrap_ci,
    stratified_resamples,
)
from haptic_gym.leaderboard.report import markdown_table
from haptic_gym.leaderboard.report_text import rank_label, ranking_text
from haptic_gym.leaderboard.scoring import DEFAULT_SCORING, rank_rows, score
from haptic_gym.leaderboard.suite import SuiteError, load_suite, validate_suite

CELLS = [("approach-hold", "equal"), ("tap", "weak-j2"), ("slide-anisotropic", "weak-j2")]
SEEDS = (0, 1, 2)

finite = st.floats(-1e3, 1e3, allow_nan=False)
cell_scores_st = st.lists(st.lists(finite, min_size=1, max_size=5), min_size=1, max_size=4)


# ----------------------------------------------------------------------------- statistics
def test_iqm_is_the_mean_of_the_middle_half():
    # 8 scores: 2 cut from each end, mean of 3, 4, 5, 6
    assert iqm([100.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]) == pytest.approx(4.5)
    # 5 scores: floor(5/4) = 1 cut from each end
    assert iqm([0.0, 10.0, 1.0, 2.0, 3.0]) == pytest.approx(2.0)
    assert iqm([0.3]) == pytest.approx(0.3)
    assert math.isnan(iqm([]))
    with pytest.raises(ValueError, match="finite"):
        iqm([0.0, float("nan")])


def test_stratified_resamples_stay_in_their_cell():
    cells = [[0.0, 1.0], [10.0, 11.0, 12.0], [100.0]]
    r = stratified_resamples(cells, 500, seed=3)
    assert r.shape == (500, 6)
    assert set(np.unique(r[:, :2])) == {0.0, 1.0}
    assert set(np.unique(r[:, 2:5])) == {10.0, 11.0, 12.0}
    assert np.all(r[:, 5] == 100.0)
    assert np.array_equal(r, stratified_resamples(cells, 500, seed=3))  # fixed generator


def test_bootstrap_interval_matches_brute_force_enumeration():
    """3 cells × 3 seeds: all 27³ equally likely stratified resamples enumerated; the
    bootstrap's percentile interval must sit at the exact distribution's quantiles."""
    cells = [[0.1, 0.4, 0.9], [0.0, 0.5, 0.55], [0.2, 0.8, 1.0]]
    per_cell = [list(itertools.product(c, repeat=3)) for c in cells]  # 27 each
    exact = np.array(
        [iqm(np.concatenate(x)) for x in itertools.product(*per_cell)]
    )  # 19683 outcomes, each of probability 27**-3
    point, low, high = stratified_bootstrap_ci(cells, 0.9, n_resamples=40000, seed=1)
    assert point == pytest.approx(iqm(np.concatenate(cells)))
    # exact quantiles bracketing the 5 % and 95 % points of the enumerated distribution
    q = lambda p: float(np.quantile(exact, p))  # noqa: E731
    assert q(0.04) - 1e-12 <= low <= q(0.06) + 1e-12
    assert q(0.94) - 1e-12 <= high <= q(0.96) + 1e-12
    assert low < point < high


def test_bootstrap_of_one_seed_per_cell_is_degenerate():
    point, low, high = stratified_bootstrap_ci([[0.2], [0.7], [0.4]], n_resamples=200)
    assert low == pytest.approx(point) and high == pytest.approx(point)


@given(cell_scores_st)
def test_probability_of_improvement_against_itself_is_one_half(cells):
    assert probability_of_improvement(cells, cells) == pytest.approx(0.5)


@given(st.data())
def test_probability_of_improvement_of_a_pair_sums_to_one(data):
    x = data.draw(cell_scores_st)
    y = [data.draw(st.lists(finite, min_size=1, max_size=5)) for _ in x]
    pxy, pyx = probability_of_improvement(x, y), probability_of_improvement(y, x)
    assert 0.0 <= pxy <= 1.0
    assert pxy + pyx == pytest.approx(1.0)


def test_probability_of_improvement_by_hand():
    # cell 1: x beats y in 3 of 4 pairs; cell 2: one tie of 1 pair -> 0.5; mean 0.625
    assert probability_of_improvement([[2.0, 3.0], [1.0]], [[1.0, 2.5], [1.0]]) == 0.625
    with pytest.raises(ValueError, match="same cells"):
        probability_of_improvement([[1.0]], [[1.0], [2.0]])


@given(st.lists(st.floats(0, 1), min_size=1, max_size=30))
def test_performance_profile_is_a_non_increasing_share(scores):
    taus = np.linspace(0.0, 1.0, 21)
    prof = performance_profile(scores, taus)
    assert np.all((prof >= 0) & (prof <= 1)) and np.all(np.diff(prof) <= 0)
    s = np.asarray(scores)
    assert prof[10] == pytest.approx(np.mean(s > 0.5))


@given(st.lists(st.one_of(finite, st.just(float("nan"))), min_size=1, max_size=20))
def test_min_max_scores_put_best_at_one_worst_at_zero(costs):
    c = np.asarray(costs)
    s = min_max_scores(c)
    ok = np.isfinite(c)
    assert np.all((s >= 0) & (s <= 1)) and np.all(s[~ok] == 0)
    if ok.any():
        assert s[ok][np.argmin(c[ok])] == 1.0
        order = np.argsort(c[ok], kind="stable")
        assert np.all(np.diff(s[ok][order]) <= 1e-12)  # lower cost, higher score
        if c[ok].max() > c[ok].min():
            assert s[ok][np.argmax(c[ok])] == 0.0


# ----------------------------------------------------------------------------- ranking rule
def follows_rule(ranking) -> None:
    """The caption's rule on every consecutive pair, and ranks that count rows before."""
    refs = [r for r in ranking if r.get("reference")]
    assert ranking[len(ranking) - len(refs) :] == refs  # references last, unranked
    ranking = ranking[: len(ranking) - len(refs)]
    for a, b in itertools.pairwise(ranking):
        ka = (a["n_gate"], -a["score"].mean if math.isfinite(a["score"].mean) else math.inf)
        kb = (b["n_gate"], -b["score"].mean if math.isfinite(b["score"].mean) else math.inf)
        assert ka <= kb, (a["controller"], b["controller"])
        if a["rank"] == b["rank"]:
            assert a["n_gate"] == b["n_gate"] and math.isclose(a["score"].mean, b["score"].mean)
            assert a["controller"] < b["controller"] and a["tied"] and b["tied"]
        else:
            assert b["rank"] == ranking.index(b) + 1
    assert not ranking or ranking[0]["rank"] == 1


@given(
    st.lists(
        st.tuples(st.integers(0, 3), st.sampled_from([0.1, 0.5, 0.5, 0.9, float("nan")])),
        min_size=1,
        max_size=12,
    )
)
def test_rank_rows_follows_the_rule_on_any_table(rows):
    table = [{"controller": f"c{i:02d}", "n_gate": g, "iqm": s} for i, (g, s) in enumerate(rows)]
    out = rank_rows(table)
    assert sorted(r["controller"] for r in out) == sorted(r["controller"] for r in table)
    for a, b in itertools.pairwise(out):
        ka = (a["n_gate"], -a["iqm"] if math.isfinite(a["iqm"]) else math.inf)
        kb = (b["n_gate"], -b["iqm"] if math.isfinite(b["iqm"]) else math.inf)
        assert ka <= kb
        same = a["n_gate"] == b["n_gate"] and (
            a["iqm"] == b["iqm"] or (math.isnan(a["iqm"]) and math.isnan(b["iqm"]))
        )
        assert (a["rank"] == b["rank"]) == same
        assert b["rank"] == (a["rank"] if same else out.index(b) + 1)


GOOD = {"energy_true_min": -1e-3, "force_rms_error": 2.0, "chatter_share": 0.01,
        "violation_share": 0.0, "inversion_share": 0.0, "diverged": 0.0}  # fmt: skip


def _metrics(name: str, cell: int, seed: int) -> dict | None:
    """The synthetic table: metrics of one episode (``None``: the episode raised)."""
    jitter = 1.0 + 0.05 * seed + 0.01 * cell
    m = {k: v * jitter for k, v in GOOD.items()}
    if name == "best":
        return m
    if name in ("tie-a", "tie-b"):  # identical rows: a tie on both keys
        return m | {"force_rms_error": 3.0 * jitter}
    if name == "dominated":  # worse than best on every aggregate metric of every episode
        return m | {"energy_true_min": m["energy_true_min"] * 2, "force_rms_error": 2.5 * jitter,
                    "chatter_share": 0.02 * jitter}  # fmt: skip
    if name == "pulls-once":  # the best transparency, but pulls in one cell: one gate failure
        return m | {"force_rms_error": 0.5, "inversion_share": 0.05 if cell == 1 else 0.0}
    if name == "at-tolerance":  # exactly on the gate's tolerances: passes
        return m | {"violation_share": 0.001, "inversion_share": 0.01, "force_rms_error": 9.0}
    if name == "violates-twice":
        return m | {"violation_share": 0.2 if cell < 2 else 0.0, "energy_true_min": -1e-6}
    if name == "diverges":  # one diverged episode: a failed cell
        return m | {"diverged": 1.0} if (cell, seed) == (2, 0) else m
    if name == "crashes":  # every episode raised
        return None
    if name == "none":  # renders perfectly, dissipates nothing: fails passivity everywhere
        return m | {"energy_true_min": -1.0 * jitter, "force_rms_error": 0.0, "chatter_share": 0.0}
    raise AssertionError(name)


NAMES = ["best", "tie-a", "tie-b", "dominated", "pulls-once", "at-tolerance",
         "violates-twice", "diverges", "crashes", "none"]  # fmt: skip


def synthetic_scores(names=tuple(NAMES)):
    suite = validate_suite(
        {"suite": "suite-synth", "version": 0,
         "entries": [{"scenario": s, "device": d, "duration_s": 1.0, "seeds": list(SEEDS)}
                     for s, d in CELLS],
         "scoring": {"n_resamples": 500}},
        check_names=False,
    )  # fmt: skip
    records = []
    for name in names:
        for ci, (sc, dev) in enumerate(CELLS):
            for seed in SEEDS:
                m = _metrics(name, ci, seed)
                records.append({"suite": "suite-synth", "controller": name, "scenario": sc,
                                "device": dev, "seed": seed, "metrics": m,
                                "error": None if m else "RuntimeError: boom"})  # fmt: skip
    return score(records, suite, list(names), field=list(names))  # every row in the field


def test_synthetic_table_is_ranked_by_the_captions_rule():
    sc = synthetic_scores()
    rows = {r["controller"]: r for r in sc.ranking}
    order = [r["controller"] for r in sc.ranking]
    follows_rule(sc.ranking)
    # the gate
    assert [rows[c]["n_gate"] for c in ("best", "tie-a", "dominated", "at-tolerance")] == [0] * 4
    assert [(g["check"], g["cell"]) for g in rows["pulls-once"]["gate"]] == [
        ("pulling", "tap/weak-j2")
    ]
    assert rows["violates-twice"]["n_gate"] == 2
    assert [g["check"] for g in rows["diverges"]["gate"]] == ["failed"]
    assert rows["crashes"]["n_gate"] == 12  # 3 cells × (failed, and no number for 3 checks)
    # the no-PC baseline passes limits and pulling but generates energy: fails passivity
    assert [g["check"] for g in rows["none"]["gate"]] == ["passivity"] * 3
    # 10 % of its own deficit in cell 0: 1 J × mean jitter over seeds 0-2 (1.05)
    assert rows["none"]["gate"][0]["max"] == pytest.approx(-0.1 * 1.05)
    # gate passers first whatever their score: pulls-once has the best transparency
    passers = {"best", "tie-a", "tie-b", "dominated", "at-tolerance"}
    assert set(order[:5]) == passers
    assert rows["pulls-once"]["score"].mean > rows["dominated"]["score"].mean
    assert order[-2] == "crashes" and order.index("violates-twice") > order.index("pulls-once")
    # the passivity check's reference is listed last, unranked, whatever its gate count
    assert order[-1] == "none" and rows["none"]["reference"]
    assert not any(rows[c]["reference"] for c in order[:-1])
    assert rank_label(rows["none"]) == "ref" and "`none`, what the gate" in ranking_text(sc)
    # the dominated row ranks below the row that dominates it
    assert order.index("dominated") > order.index("best")
    # the tie: same rank, marked, listed by name
    assert rows["tie-a"]["rank"] == rows["tie-b"]["rank"]
    assert order.index("tie-b") == order.index("tie-a") + 1
    # every episode of crashes scores 0
    assert rows["crashes"]["score"].mean == 0.0
    # the IQM is the IQM of the per-episode scores the page and profiles use
    for c in NAMES:
        allv = np.concatenate([sc.episode_scores[c][f"{s}/{d}"] for s, d in CELLS])
        assert rows[c]["score"].mean == pytest.approx(iqm(allv))
        assert rows[c]["score"].low <= rows[c]["score"].mean <= rows[c]["score"].high
    for a in NAMES:
        assert sc.poi[a][a] == pytest.approx(0.5)
        for b in NAMES:
            assert sc.poi[a][b] + sc.poi[b][a] == pytest.approx(1.0)
    assert sc.poi["best"]["dominated"] == 1.0  # better on every metric of every episode


def test_passivity_check_is_skipped_and_said_when_its_reference_was_not_run():
    sc = synthetic_scores(("best", "dominated"))
    assert all(r["n_gate"] == 0 for r in sc.ranking)
    assert sc.rule["notes"] == [
        f"gate check {c!r} not applied: its reference controller 'none' was not run"
        for c in ("passivity", "rendering")
    ]
    assert "reference controller 'none' was not run" in ranking_text(sc)


def test_gate_relative_check_uses_the_reference_in_the_same_cell():
    from haptic_gym.leaderboard.scoring import gate_failures

    gate = [g for g in DEFAULT_SCORING["gate"] if g.get("relative_to")]
    refs = {"none": {"a": {"energy_true_min": -1.0}, "b": {"energy_true_min": -0.01},
                     "c": {"energy_true_min": math.nan}}}  # fmt: skip
    mine = {"a": {"energy_true_min": -0.05}, "b": {"energy_true_min": -0.005},
            "c": {"energy_true_min": -5.0}}  # fmt: skip
    fails = gate_failures(mine, gate, refs)
    # a: 50 mJ <= 10 % of 1 J passes; b: 5 mJ > 10 % of 10 mJ fails; c: no reference, skipped
    assert [(g["cell"], g["check"]) for g in fails] == [("b", "passivity")]
    assert fails[0]["max"] == pytest.approx(-0.001)


def test_table_shows_the_rank_keys_monotone_and_states_the_rule():
    sc = synthetic_scores()
    lines = markdown_table(sc).splitlines()
    head = [h.strip() for h in lines[0].strip("|").split("|")]
    body = [[x.strip() for x in ln.strip("|").split("|")] for ln in lines[2:]]
    assert [r[1].strip("`") for r in body] == [r["controller"] for r in sc.ranking]
    # the reference rows (last, rank "ref") are not ranked; the rule holds on the others
    assert [r[0] for r in body if r[0] == "ref"] == ["ref"] and body[-1][0] == "ref"
    body = body[:-1]
    sc_ranked = [r for r in sc.ranking if not r["reference"]]
    gate = [0 if r[head.index("gate")] == "pass" else int(r[2].split()[1]) for r in body]
    score_ = [float(r[head.index("score IQM (0-1)")].split()[0]) for r in body]
    ranks = [int(r[0].rstrip("=")) for r in body]
    keys = [(g, -s) for g, s in zip(gate, score_, strict=True)]
    assert keys == sorted(keys) and ranks == sorted(ranks)
    assert [r[0].endswith("=") for r in body] == [r["tied"] for r in sc_ranked]
    cap = ranking_text(sc)
    for phrase in ("pass the safety gate in every cell come first, by IQM score",
                   "by number of gate failures (fewer first), then by IQM score",
                   "limit violations ≤ 0.1 % of the cell's ticks",
                   "pulling into the wall ≤ 1 % of the cell's contact ticks",
                   "true energy deficit ≤ 10 % of `none`'s in the same cell",
                   "stratified bootstrap"):  # fmt: skip
        assert phrase in cap


# ----------------------------------------------------------------------------- suites
@pytest.mark.parametrize(
    ("scoring", "match"),
    [
        ({"gate": []}, "gate must be a non-empty list"),
        ({"gate": [{"metric": "violation_share", "max": -1}]}, r"gate\[0\].max .* got -1"),
        ({"gate": [{"metric": "x", "max": 1, "relative_to": 3}]}, "relative_to .* got 3"),
        ({"aggregate": [{"metric": "x", "better": "up"}]}, r"better .* got 'up'"),
        ({"aggregate": [{"metric": "x", "better": "lower", "weight": 0}]}, "weight"),
        ({"aggregate": [{"metric": "x", "better": "lower", "scale": "sqrt"}]}, "'sqrt'"),
        ({"aggregate": [{"metric": "x", "better": "lower", "scale": "log", "floor": 0}]},
         "floor"),
    ],
)  # fmt: skip
def test_bad_scoring_blocks_are_refused_naming_the_value(scoring, match):
    data = {"suite": "suite-x", "version": 0, "scoring": scoring,
            "entries": [{"scenario": "tap", "device": "equal", "duration_s": 1.0,
                         "seeds": [0]}]}  # fmt: skip
    with pytest.raises(SuiteError, match=match):
        validate_suite(data, check_names=False)


@pytest.mark.parametrize("name", ["suite-v0", "suite-v1"])
def test_older_suites_still_load_and_take_the_default_gate(name):
    s = load_suite(name, check_names=False)
    assert "ranking" in s.scoring and "gate" not in s.scoring  # written before the v2 rule
    from haptic_gym.leaderboard.scoring import scoring_params

    p = scoring_params(s.scoring)
    assert p["gate"] == DEFAULT_SCORING["gate"] and p["aggregate"] == DEFAULT_SCORING["aggregate"]


@settings(max_examples=30, deadline=None)
@given(st.floats(0.0, 0.002), st.floats(0.0, 0.02))
def test_gate_tolerances_are_inclusive(viol, pull):
    from haptic_gym.leaderboard.scoring import gate_failures

    fails = gate_failures(
        {"c": {"failure_share": 0.0, "violation_share": viol, "inversion_share": pull}},
        DEFAULT_SCORING["gate"],
    )
    assert {g["check"] for g in fails} == (
        ({"limits"} if viol > 0.001 else set()) | ({"pulling"} if pull > 0.01 else set())
    )


metric_value = st.floats(0.0, 0.05)


@settings(max_examples=25, deadline=None)
@given(
    st.lists(st.lists(st.tuples(metric_value, metric_value, metric_value), min_size=6,
                      max_size=6), min_size=1, max_size=3),
    st.floats(1.01, 3.0),
)  # fmt: skip
def test_a_dominated_controller_never_ranks_above_its_dominator(others, factor):
    """Controller ``dom`` is ``top`` with every cost of every episode multiplied by ``factor``
    (worse energy, error, chatter, violations and pulling): it ranks strictly below ``top``."""
    suite = validate_suite(
        {"suite": "suite-dom", "version": 0,
         "entries": [{"scenario": s, "device": d, "duration_s": 1.0, "seeds": [0, 1]}
                     for s, d in CELLS],
         "scoring": {"n_resamples": 100}},
        check_names=False,
    )  # fmt: skip
    tables = {f"o{i}": t for i, t in enumerate(others)} | {"top": others[0]}
    records = []
    for name, t in [*tables.items(), ("dom", others[0])]:
        f = factor if name == "dom" else 1.0
        for k, (e, err, ch) in enumerate(t):
            sc, dev = CELLS[k // 2]
            m = {"energy_true_min": -(e + 1e-5) * f, "force_rms_error": (err + 1e-3) * f,
                 "chatter_share": (ch + 1e-4) * f, "violation_share": e * f / 10,
                 "inversion_share": err * f / 2, "diverged": 0.0}  # fmt: skip
            records.append({"suite": "suite-dom", "controller": name, "scenario": sc,
                            "device": dev, "seed": k % 2, "metrics": m, "error": None})  # fmt: skip
    names = [*tables, "dom"]
    ranking = score(records, suite, names).ranking
    follows_rule(ranking)
    order = [r["controller"] for r in ranking]
    assert order.index("dom") > order.index("top")
    top, dom = ranking[order.index("top")], ranking[order.index("dom")]
    assert dom["n_gate"] >= top["n_gate"] and dom["score"].mean < top["score"].mean
