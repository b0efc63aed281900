"""The haptic-gym command: run, errors, parser."""

import json

import pytest

from haptic_gym.cli import build_parser, main


def test_run_prints_json_metrics_and_writes_a_figure(tmp_path, capsys):
    fig = tmp_path / "ep.png"
    rc = main(["run", "--controller", "prioritized-box", "--scenario", "approach-hold",
               "--duration", "0.4", "--json", "--plot", str(fig)])  # fmt: skip
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["controller"] == "prioritized-box" and out["metrics"]["violation_share"] == 0.0
    assert out["metrics"]["diverged"] == 0.0
    env = out["environment"]  # where the numbers came from, physics included
    assert env["packages"]["mujoco"] and isinstance(env["lock_differences"], list)
    assert env["physics"]["integrator"] == "RK4" and env["physics"]["sensing"] == "ideal"
    assert env["physics"]["substeps"] >= 1
    assert fig.stat().st_size > 10_000


def test_run_table_output(capsys):
    assert main(["run", "--controller", "none", "--duration", "0.2"]) == 0
    text = capsys.readouterr().out
    assert "| metric | value |" in text and "violation_share" in text


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--controller", "prioritised"], "known controllers: none, tdpa"),
        (["--scenario", "dance"], "known scenarios: approach-hold"),
        (["--device", "weak-j9"], "known: equal"),
    ],
)
def test_run_bad_names_exit_2_naming_the_known_ones(args, needle, capsys):
    assert main(["run", "--duration", "0.2", *args]) == 2
    assert needle in capsys.readouterr().err


def test_parser_knows_every_subcommand():
    p = build_parser()
    for argv in (["bench", "leaderboard"], ["leaderboard", "--quick"], ["run"],
                 ["train-operator", "--against", "tdpa"]):  # fmt: skip
        assert callable(p.parse_args(argv).func)
