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
            rf"entries\[0\]: duration_s must be > 0 and <= {MAX_DURATION_S:g} s .*got 1000000000",
        ),
        (
            {"entries": [entry(duration_s=MAX_DURATION_S + 0.004)]},
            rf"duration_s must be > 0 and <= {MAX_DURATION_S:g} s",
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
        ({"entries": [entry(duration_s=1e9)]}, "duration_s must be > 0 and <= 120 s"),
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


# ----------------------------------------------------------------------------- agent cards
def card_with(tmp_path: Path, **over) -> Path:
    from haptic_gym.operators.trained import shipped_card

    card = shipped_card("adversary-norm-limited")
    card.update(over)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(card))
    return path


@pytest.mark.parametrize(
    ("over", "needle"),
    [
        ({"policy": "nope"}, "policy must be an object, got 'nope'"),
        (
            {"observation": {"dim": 99}},
            "observation.dim must be 13 (the entries of a HapticWall-v0 observation), got 99",
        ),
        (
            {"observation": {"center": [0.0] * 13}},
            "observation.scale is missing: expected 13 numbers",
        ),
        (
            {"observation": {"center": [0.0] * 12, "scale": [1.0] * 13}},
            "observation.center must be 13 finite numbers, got shape (12,)",
        ),
        ({"algo": "dqn"}, "algo must be one of ppo, sac; got 'dqn'"),
        (
            {"policy": {"net_arch": [64, -1]}},
            "policy.net_arch[1] must be an integer in [1, 4096], got -1",
        ),
        ({"policy": {"activation": "gelu"}}, "policy.activation must be one of tanh, relu"),
        ({"weights": "../x.pth"}, "weights must be a file name beside the card, got '../x.pth'"),
    ],
    ids=["policy", "obs-dim", "obs-scale", "obs-center", "algo", "net-arch", "act", "weights"],
)
def test_bad_card_fields_are_one_line_naming_field_value_and_expected(tmp_path, capsys, over,
                                                                      needle):  # fmt: skip
    from haptic_gym.operators.trained import agent_card

    path = card_with(tmp_path, **over)
    with pytest.raises(ValueError) as info:
        agent_card(path)
    assert needle in str(info.value) and str(path) in str(info.value)
    assert "\n" not in str(info.value)
    rc = main(["eval-operator", str(path), "--seeds", "0", "--duration", "0.1"])
    err = capsys.readouterr()
    assert rc == 2 and err.out == ""
    line = one_line(err.err)
    assert line.startswith("haptic-gym eval-operator: error: ") and needle in line


def test_a_shipped_card_with_a_bad_field_is_still_listed_and_named_on_load(tmp_path) -> None:
    # list_agents checks the format only, so a broken card is not silently dropped
    from haptic_gym.operators import trained

    path = card_with(tmp_path, policy="nope")
    assert trained._is_card(path)
    with pytest.raises(ValueError, match="policy must be an object"):
        trained.load_operator(path)


# ----------------------------------------------------------------------------- run, --version
def test_version_prints_the_package_version(capsys) -> None:
    import importlib.metadata

    import haptic_gym

    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out == f"haptic-gym {haptic_gym.__version__}\n"
    assert importlib.metadata.version("haptic-gym") == haptic_gym.__version__  # pyproject's


def test_run_defaults_to_the_envs_controller() -> None:
    from haptic_gym.cli import build_parser
    from haptic_gym.envs.config import default_config
    from haptic_gym.envs.defaults import DEFAULT_CONTROLLER

    args = build_parser().parse_args(["run"])
    assert args.controller == DEFAULT_CONTROLLER == "prioritized-active-set"
    # what gym.make("HapticWall-v0") and ("HapticSlider-v0") run unless told otherwise
    assert default_config("delta").controller == default_config("slider").controller
    assert default_config().controller == DEFAULT_CONTROLLER


# ----------------------------------------------------------------------------- zwidth --env
@pytest.mark.parametrize("command", ["zwidth", "spectrum"])
@pytest.mark.parametrize(
    ("value", "needle"),
    [
        ("weak-j2", "--env 'weak-j2' is a motor preset (what --device names in the other "
                    "commands), not an env id; env ids: HapticWall-v0, HapticSlider-v0"),
        ("nope-v9", "--env must be an env id (HapticWall-v0, HapticSlider-v0, or a registered "
                    "one), got 'nope-v9'"),
    ],
)  # fmt: skip
def test_zwidth_env_takes_env_ids_only(tmp_path, capsys, command, value, needle) -> None:
    out = tmp_path / ("z" if command == "zwidth" else "s.png")
    argv = [command, "--controllers", "tdpa", "--env", value, "--out", str(out)]
    if command == "zwidth":
        argv += ["--grid", "2x2", "--jobs", "0", "--no-progress"]
    assert main(argv) == 2
    err = capsys.readouterr()
    assert needle in one_line(err.err) and err.out == ""
    assert list(tmp_path.iterdir()) == []


def test_zwidth_refuses_device(tmp_path, capsys) -> None:
    argv = ["zwidth", "--controllers", "tdpa", "--device", "weak-j2", "--grid", "2x2",
            "--jobs", "0", "--out", str(tmp_path / "z")]  # fmt: skip
    assert main(argv) == 2
    line = one_line(capsys.readouterr().err)
    assert "--device 'weak-j2': zwidth takes the env id (such as HapticWall-v0) as --env" in line
    assert list(tmp_path.iterdir()) == []


def test_run_zwidth_refuses_a_bad_env_before_any_point(tmp_path) -> None:
    from haptic_gym.studies.zwidth.sweep import run_zwidth

    with pytest.raises(ValueError, match="env 'equal' is a motor preset"):
        run_zwidth(["tdpa"], grid=(2, 2), env="equal", out=tmp_path / "z", jobs=0)
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------------- OpenGL
def test_gl_backend_is_chosen_only_headless_and_unset(monkeypatch) -> None:
    import ctypes

    from haptic_gym.envs import choose_gl_backend

    assert choose_gl_backend({"MUJOCO_GL": "glfw"}) is None  # the user's choice stays
    assert choose_gl_backend({"DISPLAY": ":0"}) is None  # a display: GLFW works
    loads = {"libOSMesa.so.8"}

    def fake_cdll(name, *a, **k):
        if name not in loads:
            raise OSError(f"{name}: cannot open shared object file")

    monkeypatch.setattr(ctypes, "CDLL", fake_cdll)
    env: dict[str, str] = {}
    assert choose_gl_backend(env) == "osmesa" and env == {"MUJOCO_GL": "osmesa"}  # no EGL
    loads.add("libEGL.so.1")
    env = {}
    assert choose_gl_backend(env) == "egl" and env == {"MUJOCO_GL": "egl"}
    loads.clear()
    env = {}
    assert choose_gl_backend(env) is None and env == {}  # neither: left to MuJoCo's default


def test_the_cli_sets_the_backend_before_mujoco_is_imported(tmp_path) -> None:
    # a fresh process without MUJOCO_GL or a display: importing the CLI and then anything that
    # imports MuJoCo leaves MuJoCo on a headless backend
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY",
                                                             "WAYLAND_DISPLAY")}  # fmt: skip
    code = (
        "import sys, haptic_gym.cli; assert 'mujoco' not in sys.modules; "
        "import haptic_gym.loop.core; "
        "from mujoco.rendering.classic import gl_context as g; print(g._MUJOCO_GL)"
    )
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True, cwd=tmp_path).stdout.split()  # fmt: skip
    assert out[-1] in ("egl", "osmesa")


def test_gl_failure_names_the_backend_mujoco_uses_and_what_to_do(monkeypatch) -> None:
    mujoco = pytest.importorskip("mujoco")
    from mujoco.rendering.classic import gl_context

    from haptic_gym.video import gl_failure

    monkeypatch.setattr(gl_context, "_MUJOCO_GL", "egl")
    monkeypatch.setenv("MUJOCO_GL", "egl")
    msg = gl_failure("FatalError: no device")
    assert "MUJOCO_GL='egl' gives none (FatalError: no device)" in msg
    assert "libegl1" in msg and "MUJOCO_GL=osmesa" in msg and "imported before" not in msg
    # the variable set after MuJoCo was imported: said so, not "set MUJOCO_GL=egl"
    monkeypatch.setattr(gl_context, "_MUJOCO_GL", "")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    msg = gl_failure("FatalError: x")
    assert "MUJOCO_GL='glfw' gives none" in msg
    assert "MUJOCO_GL is 'egl' now but MuJoCo was imported before it was set" in msg
    assert "\n" not in msg and mujoco
