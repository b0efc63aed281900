"""Issue 22, item 5: limits checked at load and one-line errors.

Each refusal is one line that names the bad value and what was expected, and happens before
anything runs or is written (no results file, no report).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from haptic_gym.cli import main
from haptic_gym.leaderboard.suite import (
    MAX_CELLS,
    MAX_DURATION_S,
    MAX_ENTRIES,
    MAX_EPISODES,
    MAX_RESAMPLES,
    MAX_SEEDS,
    SuiteError,
    known_metrics,
    validate_suite,
)

FAKE = "haptic_gym.leaderboard.testing:fake_episode"


def suite_data(**over) -> dict:
    """A small valid suite, with top-level keys replaced by ``over``."""
    data = {
        "suite": "suite-lim",
        "version": 0,
        "entries": [
            {"scenario": "approach-hold", "device": "equal", "duration_s": 0.1, "seeds": [0]}
        ],
        "scoring": {"n_resamples": 100},
    }
    data.update(over)
    return data


def one_line(text: str) -> str:
    lines = [x for x in text.splitlines() if x.strip()]
    assert len(lines) == 1, text
    assert "Traceback" not in text
    return lines[0]


def entry(**over) -> dict:
    e = {"scenario": "approach-hold", "device": "equal", "duration_s": 0.1, "seeds": [0]}
    e.update(over)
    return e


# ----------------------------------------------------------------------------- suite files
@pytest.mark.parametrize(
    ("over", "match"),
    [
        (
            {"entries": [entry(seeds=list(range(100_000)))]},
            rf"entries\[0\]: seeds must list at most {MAX_SEEDS} seeds, got 100000",
        ),
        (
            {"entries": [entry(duration_s=1e9)]},
            rf"entries\[0\]: duration_s must be in \(0, {MAX_DURATION_S:g}\] s .*got 1000000000",
        ),
        (
            {"entries": [entry(duration_s=MAX_DURATION_S + 0.004)]},
            rf"duration_s must be in \(0, {MAX_DURATION_S:g}\] s",
        ),
        (
            {"entries": [entry(seeds=[i]) for i in range(MAX_ENTRIES + 1)]},
            rf"'entries' must list at most {MAX_ENTRIES} entries, got {MAX_ENTRIES + 1}",
        ),
        (
            {"scoring": {"n_resamples": 10**12}},
            rf"scoring: n_resamples must be an int in \[100, {MAX_RESAMPLES}\], got 1000000000000",
        ),
        (
            {"scoring": {"aggregate": [{"metric": "no_such_metric", "better": "lower"}]}},
            r"scoring: aggregate\[0\]\.metric: unknown metric 'no_such_metric'; known: "
            r"failure_share, violation_share, ",
        ),
        (
            {"scoring": {"gate": [{"metric": "no_such_metric", "max": 0.1}]}},
            r"scoring: gate\[0\]\.metric: unknown metric 'no_such_metric'; known: ",
        ),
        (
            {"scoring": {"ranking": [{"metric": "no_such_metric", "better": "lower"}]}},
            r"scoring: ranking\[0\]\.metric: unknown metric 'no_such_metric'; known: ",
        ),
        (
            {"scoring": {"composite": {"no_such_metric": {"weight": 1, "scale": 1}}}},
            r"scoring: composite: unknown metric 'no_such_metric'; known: ",
        ),
    ],
    ids=[
        "seeds",
        "duration-1e9",
        "duration-over",
        "entries",
        "resamples",
        "aggregate-metric",
        "gate-metric",
        "ranking-metric",
        "composite-metric",
    ],
)
def test_suite_sizes_and_metrics_are_checked_at_load(over, match) -> None:
    with pytest.raises(SuiteError, match=match) as info:
        validate_suite(suite_data(**over), check_names=False)
    assert "\n" not in str(info.value)


def test_cells_and_episodes_are_bounded() -> None:
    # 300 entries x 2 sensing presets = 600 cells
    many = [entry(seeds=[0], scenario=f"s{i}") for i in range(300)]
    with pytest.raises(SuiteError, match=rf"more than {MAX_CELLS} cells"):
        validate_suite(suite_data(entries=many, sensing=["ideal", "realistic"]), check_names=False)
    big = [entry(scenario=f"s{i}", seeds=list(range(MAX_SEEDS))) for i in range(101)]
    with pytest.raises(SuiteError, match=rf"plans 101000 episodes .* at most {MAX_EPISODES}"):
        validate_suite(suite_data(entries=big), check_names=False)


def test_the_limits_themselves_are_accepted() -> None:
    s = validate_suite(
        suite_data(
            entries=[entry(seeds=list(range(MAX_SEEDS)), duration_s=MAX_DURATION_S)],
            scoring={"n_resamples": MAX_RESAMPLES},
        ),
        check_names=False,
    )
    assert s.n_seeds == MAX_SEEDS
    assert set(known_metrics()) >= {"failure_share", "energy_true_min", "diverged"}


@pytest.mark.parametrize(
    ("over", "needle"),
    [
        ({"entries": [entry(seeds=list(range(100_000)))]}, "at most 1000 seeds"),
        ({"scoring": {"n_resamples": 10**12}}, "n_resamples must be an int in [100, 100000]"),
        ({"entries": [entry(duration_s=1e9)]}, "duration_s must be in (0, 120] s"),
        (
            {"scoring": {"aggregate": [{"metric": "no_such_metric", "better": "lower"}]}},
            "unknown metric 'no_such_metric'; known: failure_share",
        ),
    ],
    ids=["seeds", "resamples", "duration", "metric"],
)
def test_leaderboard_refuses_a_bad_suite_before_any_episode(tmp_path, capsys, over, needle):
    suite = tmp_path / "suite-lim.json"
    suite.write_text(json.dumps(suite_data(**over)))
    out = tmp_path / "out"
    rc = main(["leaderboard", "--suite", str(suite), "--out", str(out), "--jobs", "0",
               "--no-progress", "--no-figures", "--episode-fn", FAKE])  # fmt: skip
    err = capsys.readouterr()
    assert rc == 2
    assert needle in one_line(err.err)
    assert err.out == ""
    assert not out.exists()  # nothing ran, nothing was written


# ----------------------------------------------------------------------------- --out
def run_lb(out: Path, suite: str, *extra: str) -> int:
    return main(["leaderboard", "--suite", suite, "--controllers", "tdpa", "--cells",
                 "approach-hold/equal", "--duration", "0.1", "--seeds", "1", "--out", str(out),
                 "--jobs", "0", "--no-progress", "--no-figures", "--episode-fn", FAKE,
                 *extra])  # fmt: skip


def test_out_holding_another_suites_reports_is_refused(tmp_path, capsys) -> None:
    out = tmp_path / "v2"
    assert run_lb(out, "suite-v2") == 0
    capsys.readouterr()
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert run_lb(out, "suite-v0") == 2
    err = one_line(capsys.readouterr().err)
    assert "holds the reports of suite-v2, not suite-v0" in err
    assert "give another --out for suite-v0" in err and "--force" in err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # nothing written
    # the same suite (another variant of it) writes there as before
    assert run_lb(out, "suite-v2", "--quick") == 0
    # --force overwrites
    capsys.readouterr()
    assert run_lb(out, "suite-v0", "--force") == 0
    rep = json.loads((out / "leaderboard.json").read_text())
    assert rep["suite"]["records_as"] == "suite-v0"


def test_out_with_a_too_long_name_is_one_line(tmp_path, capsys) -> None:
    out = tmp_path / ("a" * 300)
    with pytest.raises(SystemExit) as info:
        run_lb(out, "suite-v0")
    assert info.value.code == 2
    err = one_line(capsys.readouterr().err)
    assert "argument --out: cannot use path '" in err and "File name too long" in err
    assert list(tmp_path.iterdir()) == []


def test_os_error_on_the_output_at_run_time_is_one_line(tmp_path, capsys, monkeypatch) -> None:
    import errno

    from haptic_gym.leaderboard import report

    def refuse(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "o" / "x.md"))

    monkeypatch.setattr(report, "write_reports", refuse)
    assert run_lb(tmp_path / "o", "suite-v0") == 2
    err = capsys.readouterr().err
    line = [x for x in err.splitlines() if "error" in x]
    assert line == [f"haptic-gym leaderboard: error: cannot use path "
                    f"'{tmp_path / 'o' / 'x.md'}': No space left on device"]  # fmt: skip
