"""Fuzz every entry point with bad input: each is refused in one line, before any work.

Entry points: ``gym.make("HapticWall-v0", ...)`` keywords, ``reset(options=...)``,
``make_controller`` and the PC inputs (including extreme but finite values), the plug-in
loaders (``module:attr`` paths, factories and episode functions returning garbage), and every
CLI sub-command through ``main(argv)`` (exit status 2, one stderr line, nothing written).

``EXAMPLES`` counts the examples each entry point ran; the module prints it at the end (run
with ``-s`` to see it).
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import sys
import types
from collections import Counter
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import haptic_gym  # noqa: F401  (registers HapticWall-v0)
from haptic_gym.cli import main
from haptic_gym.harness.episode import run_one
from haptic_gym.passivity import BUILTIN, PassivityController, make_controller
from haptic_gym.passivity.base import MAX_MAGNITUDE
from haptic_gym.passivity.registry import controller_factory
from haptic_gym.validation import EXTRAS, ConfigError, PluginError

EXAMPLES: Counter[str] = Counter()
FUZZ = settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck))


@pytest.fixture(scope="module", autouse=True)
def _report_counts():
    yield
    print("\nfuzz examples per entry point: " + ", ".join(f"{k} {v}" for k, v in EXAMPLES.items()))


def one_line(msg: str) -> bool:
    return bool(msg.strip()) and "\n" not in msg.strip() and "Traceback" not in msg


# ----------------------------------------------------------------------------- values
NAN, INF = math.nan, math.inf
junk = st.one_of(
    st.sampled_from([None, "a", "", b"x", True, False, [], {}, object(), NAN, INF, -INF]),
    st.text(max_size=4),
)
non_finite = st.sampled_from([NAN, INF, -INF])
huge = st.floats(1e300, 1.7e308)


def bad_positive():
    """Values a parameter that must be a finite number > 0 refuses."""
    return st.one_of(junk, non_finite, st.floats(-1e300, 0.0), st.just(0), st.just(-5))


def bad_vec3():
    return st.one_of(
        junk,
        st.lists(st.floats(-1, 1), min_size=0, max_size=2),
        st.lists(st.floats(-1, 1), min_size=4, max_size=5),
        st.lists(st.floats(-1, 1), min_size=3, max_size=3).map(lambda v: [v]),  # shape (1, 3)
        st.tuples(non_finite, st.floats(-0.1, 0.1), st.floats(-0.1, 0.1)).map(list),
        st.tuples(st.floats(-0.1, 0.1), st.floats(-0.1, 0.1), non_finite).map(list),
    )


#: Keyword -> strategy of values it must refuse.
BAD_KWARGS = {
    "observer": st.one_of(junk, st.just("powers")),
    "port": st.one_of(junk, st.just("polar")),
    "active_wall": st.sampled_from(["yes", 1, None, NAN]),
    "wall_height": st.one_of(junk, non_finite),
    "wall_stiffness": st.one_of(junk, non_finite, st.floats(-1e300, -1e-9)),
    "wall_damping": st.one_of(junk, non_finite, st.floats(-1e300, -1e-9)),
    "tau_max": st.one_of(bad_positive(), bad_vec3()),
    "torque_scale": st.one_of(bad_positive(), bad_vec3(), st.just([1.0, -1.0, 1.0])),
    "operator_rate": st.one_of(bad_positive(), st.just(300.0), st.just(7000.0)),
    "episode_seconds": st.one_of(bad_positive(), st.just(0.0033)),
    "max_target_speed": bad_positive(),
    "hand": st.one_of(
        st.sampled_from(["soft", 3, [1, 2, 3]]),
        st.fixed_dictionaries({"mass": st.one_of(non_finite, st.floats(-1e9, -1e-9), junk)}),
        st.just({"grip": 1.0}),
    ),
    "hand_force_limit": bad_positive(),
    "start_position": bad_vec3().filter(lambda v: v is not None),
    "reset_noise": st.one_of(junk, non_finite, st.floats(-1e300, -1e-9), huge),
    "substeps": st.one_of(junk, st.just(0), st.just(1.5), st.integers(-10, 0), huge),
    "integrator": st.one_of(
        junk.filter(lambda v: v not in ("Euler", "RK4", "implicit")), st.just("leapfrog")
    ),
    "sensing": st.one_of(
        junk.filter(lambda v: v is not None and not (isinstance(v, dict) and not v)),
        st.just("noisy"),
        st.just({"encoder_lines": 1024}),
        st.fixed_dictionaries({"encoder_cpr": st.one_of(st.integers(-5, 0), st.just(2.5))}),
        st.fixed_dictionaries({"delay_ticks": st.one_of(st.integers(-5, -1), st.just(0.5))}),
        st.fixed_dictionaries({"amplifier_bandwidth": st.one_of(non_finite, st.just(-1.0))}),
    ),
    "reward_mode": st.one_of(junk, st.just("fun")),
    "reward_weights": st.one_of(
        st.sampled_from(["all", 1.0, [1.0]]),
        st.fixed_dictionaries({"energy": st.one_of(non_finite, junk)}),
        st.just({"fun": 1.0}),
    ),
    "record_trace": st.sampled_from(["no", 0, None]),
    "gravity_balanced": st.sampled_from(["no", 1, None]),
    # strings only: gym.make itself calls render_mode.endswith() before the env sees it
    "render_mode": st.one_of(
        st.text(max_size=4).filter(lambda v: v != "rgb_array"), st.just("ascii")
    ),
    "width": st.one_of(junk, st.integers(-10, 0), st.just(10_000), st.just(2.5)),
    "height": st.one_of(junk, st.integers(-10, 0), st.just(10_000), st.just(2.5)),
}


@FUZZ
@given(data=st.data())
def test_gym_make_refuses_bad_keywords_in_one_line(data) -> None:
    key = data.draw(st.sampled_from(sorted(BAD_KWARGS)), label="key")
    value = data.draw(BAD_KWARGS[key], label="value")
    EXAMPLES["gym.make kwargs"] += 1
    with pytest.raises(ValueError) as info:
        gym.make("HapticWall-v0", **{key: value})
    msg = str(info.value)
    assert one_line(msg), msg
    assert key in msg or key.split("_")[0] in msg or "render_mode" in msg, (key, msg)


def test_recorded_episode_longer_than_the_trace_limit_is_refused_with_the_limit() -> None:
    EXAMPLES["gym.make kwargs"] += 1
    with pytest.raises(ConfigError, match=r"at most 120 s .* 600000 ticks"):
        gym.make("HapticWall-v0", episode_seconds=1e9, record_trace=True)
    env = gym.make("HapticWall-v0", episode_seconds=1e9)  # no trace: allowed, just long
    env.close()


@pytest.fixture(scope="module")
def wall_env():
    env = gym.make("HapticWall-v0", episode_seconds=0.02)
    # a good first reset: gymnasium's PassiveEnvChecker marks reset as checked even when the
    # first reset raises, and its first step() then fails on the missing reset data
    env.reset(seed=0)
    yield env
    env.close()


BAD_OPTIONS = {
    "target": bad_vec3().filter(lambda v: v is not None),
    "start_position": bad_vec3().filter(lambda v: v is not None),
    "reset_noise": st.one_of(
        junk.filter(lambda v: v is not None), non_finite, st.floats(-1e300, -1e-12), huge
    ),
    "bogus": st.just(1),
}


@FUZZ
@given(data=st.data())
def test_reset_refuses_bad_options_and_the_env_stays_usable(wall_env, data) -> None:
    key = data.draw(st.sampled_from(sorted(BAD_OPTIONS)), label="key")
    value = data.draw(BAD_OPTIONS[key], label="value")
    EXAMPLES["reset options"] += 1
    with pytest.raises(ValueError) as info:
        wall_env.reset(seed=0, options={key: value})
    assert one_line(str(info.value)) and key in str(info.value)


def test_env_after_refused_reset_gives_finite_observations(wall_env) -> None:
    with pytest.raises(ValueError, match="target"):
        wall_env.reset(seed=0, options={"target": [NAN] * 3})
    obs, _ = wall_env.reset(seed=0, options={"target": [0.0, 0.0, -0.16]})
    obs, r, *_ = wall_env.step(np.zeros(3))
    assert np.all(np.isfinite(obs)) and math.isfinite(r) and obs[11] != 0.0


# ----------------------------------------------------------------------------- controllers
@FUZZ
@given(
    name=st.sampled_from(BUILTIN),
    key=st.sampled_from(["ts", "observer", "bogus"]),
    value=st.one_of(junk, non_finite, st.floats(-1e300, 0.0)),
)
def test_make_controller_refuses_bad_arguments(name, key, value) -> None:
    if key == "observer" and value in ("displacement", "power"):
        return
    EXAMPLES["make_controller"] += 1
    with pytest.raises(ValueError) as info:
        make_controller(name, **{key: value})
    assert one_line(str(info.value)) and key in str(info.value)


@FUZZ
@given(name=st.sampled_from(BUILTIN), energy=st.one_of(non_finite, junk))
def test_reset_energy_must_be_finite(name, energy) -> None:
    EXAMPLES["PC reset(energy)"] += 1
    pc = make_controller(name)
    with pytest.raises(ValueError, match="energy"):
        pc.reset(energy=energy)


def magnitude(top: float):
    return st.floats(-top, top, allow_nan=False, allow_infinity=False)


@settings(max_examples=80, deadline=None)
@given(
    name=st.sampled_from(BUILTIN),
    f=st.lists(magnitude(MAX_MAGNITUDE), min_size=3, max_size=3),
    v=st.lists(magnitude(MAX_MAGNITUDE), min_size=3, max_size=3),
    m=st.lists(st.floats(1e-6, MAX_MAGNITUDE), min_size=3, max_size=3),
    energy=st.floats(-1.7e308, 0.0),
)
def test_extreme_finite_inputs_inside_the_bound_give_finite_commands(name, f, v, m, energy):
    """Every built-in returns finite outputs for entries up to MAX_MAGNITUDE (1e100) and any
    finite energy, through dissipate() and step()."""
    EXAMPLES["PC extreme inputs"] += 1
    pc = make_controller(name)
    r = pc.dissipate(np.array(f), np.array(v), energy, np.array(m))
    assert np.all(np.isfinite(r.f_cmd)) and math.isfinite(r.dissipated)
    s = pc.step(np.array(f), np.array(v), np.array(m))
    assert np.all(np.isfinite(s.f_cmd)) and math.isfinite(s.energy)


@settings(max_examples=60, deadline=None)
@given(
    name=st.sampled_from(BUILTIN),
    which=st.sampled_from(["f_ref", "v", "f_max"]),
    axis=st.integers(0, 2),
    big=st.floats(MAX_MAGNITUDE * 1.0000001, 1.7e308).flatmap(lambda x: st.sampled_from([x, -x])),
)
def test_entries_beyond_the_bound_are_refused_naming_the_entry(name, which, axis, big) -> None:
    if which == "f_max":
        big = abs(big)
    EXAMPLES["PC extreme inputs"] += 1
    args = {"f_ref": np.ones(3), "v": np.ones(3), "f_max": np.full(3, 5.0)}
    args[which] = args[which].copy()
    args[which][axis] = big
    pc = make_controller(name)
    with pytest.raises(ValueError, match=rf"{which}\[{axis}\]"):
        pc.dissipate(args["f_ref"], args["v"], -1.0, args["f_max"])
    with pytest.raises(ValueError, match=rf"{which}\[{axis}\]"):
        pc.step(args["f_ref"], args["v"], args["f_max"])


# ----------------------------------------------------------------------------- plug-ins
GARBAGE = [
    1,
    "text",
    2.5,
    None,
    [1, 2],
    {"a": 1},
    math.nan,
    object(),
    int,
    type("NoMethods", (), {}),
]


@pytest.fixture(scope="module")
def garbage_module():
    mod = types.ModuleType("haptic_gym_fuzz_plugins")
    for i, g in enumerate(GARBAGE):
        setattr(mod, f"g{i}", g)
    mod.plain_function = lambda **kw: make_controller("tdpa", **kw)  # not marked: refused
    for i, g in enumerate(GARBAGE):
        setattr(mod, f"factory{i}", controller_factory(lambda g=g, **kw: g))

    @controller_factory
    def good(ts: float = 2e-4, observer: str = "displacement"):
        return make_controller("tdpa", ts=ts, observer=observer)

    mod.good = good
    sys.modules[mod.__name__] = mod
    yield mod
    del sys.modules[mod.__name__]


@settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
@given(attr=st.sampled_from([f"g{i}" for i in range(len(GARBAGE))] + ["plain_function"]))
def test_path_to_something_else_than_a_pc_says_what_it_found(garbage_module, attr) -> None:
    EXAMPLES["plug-in loader"] += 1
    with pytest.raises(PluginError) as info:
        make_controller(f"{garbage_module.__name__}:{attr}")
    msg = str(info.value)
    assert one_line(msg) and "found a" in msg and attr in msg


@settings(max_examples=20, deadline=None, suppress_health_check=list(HealthCheck))
@given(i=st.integers(0, len(GARBAGE) - 1))
def test_factory_returning_garbage_is_refused(garbage_module, i) -> None:
    EXAMPLES["plug-in loader"] += 1
    with pytest.raises(PluginError, match="must return a controller instance"):
        make_controller(f"{garbage_module.__name__}:factory{i}")


def test_marked_factory_is_accepted(garbage_module) -> None:
    pc = make_controller(f"{garbage_module.__name__}:good", ts=1e-3)
    assert isinstance(pc, PassivityController) and pc.ts == 1e-3


@FUZZ
@given(spec=st.text(max_size=20).filter(lambda s: ":" not in s or not s.split(":")[0]))
def test_malformed_paths_are_refused_in_one_line(spec) -> None:
    """Paths without a module part never import anything."""
    EXAMPLES["plug-in loader"] += 1
    with pytest.raises(ValueError) as info:
        make_controller(spec if ":" in spec else spec + "-not-registered")
    assert one_line(str(info.value))


garbage_metrics = st.one_of(
    st.sampled_from([None, 1, "x", [1, 2], math.nan]),
    st.dictionaries(
        st.text(max_size=3), st.one_of(st.floats(), st.text(max_size=3), st.none()), max_size=3
    ),
)


@FUZZ
@given(ret=garbage_metrics)
def test_episode_function_returning_garbage_gives_a_record_not_a_crash(ret) -> None:
    EXAMPLES["episode-fn plug-in"] += 1
    ep = {"suite": "s", "controller": "tdpa", "scenario": "tap", "device": "equal",
          "seed": 0, "duration": 0.5}  # fmt: skip
    rec = run_one(ep, lambda **kw: ret)
    if rec["error"] is None:
        assert all(v is None or math.isfinite(v) for v in rec["metrics"].values())
    else:
        assert rec["metrics"] is None and one_line(rec["error"])


# ----------------------------------------------------------------------------- CLI
def _valid_int(s: str, lo: int, hi: int) -> bool:
    try:
        n = int(s.strip())
    except ValueError:
        return False
    return lo <= n <= hi


def _valid_float(s: str, lo: float, hi: float) -> bool:
    try:
        x = float(s)
    except ValueError:
        return False
    return lo < x <= hi


def bad_int_text(lo: int, hi: int):
    return st.one_of(
        st.integers(max_value=lo - 1).map(str),
        st.integers(min_value=hi + 1).map(str),
        st.text(max_size=6).filter(lambda s: not _valid_int(s, lo, hi)),
    )


def bad_float_text(lo: float = 0.0, hi: float = 120.0):
    return st.one_of(
        st.sampled_from(["nan", "inf", "-inf", "1e9", "-1", "0", "1e400"]),
        st.floats(max_value=lo).map(repr),
        st.floats(min_value=hi, exclude_min=True).map(repr),
        st.text(max_size=6).filter(lambda s: not _valid_float(s, lo, hi)),
    )


bad_seed_list = st.text(max_size=8).filter(
    lambda s: not all(_valid_int(x, 0, 2**63 - 1) for x in s.split(",")) or not s.strip()
)
bad_name = st.text(max_size=10).filter(
    lambda s: not (s and all(c.isascii() and (c.isalnum() or c in "-_") for c in s))
)
unknown = st.text("abcxyz-", min_size=1, max_size=8).map(lambda s: "no-" + s)


def cli_cases(file_path: str, dir_path: str) -> dict[str, list]:
    """Sub-command -> [(prefix argv, option, strategy of bad values)]."""
    seed_bad = bad_int_text(0, 2**63 - 1)
    return {
        "run": [
            (["run"], "--duration", bad_float_text()),
            (["run"], "--seed", seed_bad),
            (["run"], "--observer", unknown),
            (["run"], "--port", unknown),
            (["run"], "--scenario", unknown),
            (["run"], "--device", unknown),
            (["run"], "--controller", unknown),
            (["run"], "--plot", st.sampled_from([dir_path, "fig.txt", file_path + "/x.png"])),
            (
                ["run"],
                "--video",
                st.sampled_from(
                    [dir_path, "ep.avi", "ep", file_path + "/x.mp4", "no_dir/x.mp4", file_path]
                ),
            ),
        ],
        "leaderboard": [
            (["leaderboard"], "--seeds", bad_int_text(1, 1000)),
            (["leaderboard"], "--jobs", bad_int_text(0, 1024)),
            (["leaderboard"], "--out", st.just(file_path)),
            (["leaderboard"], "--controllers", st.sampled_from(["", ",", "a,,b", " "])),
            (["leaderboard"], "--backend", unknown),
            (["leaderboard"], "--address", st.just("127.0.0.1:1")),  # without --backend ray
            (["leaderboard", "--backend", "ray"], "--address", st.just("127.0.0.1:1")),
            (["leaderboard", "--backend", "ray"], "--address", unknown),
            (["leaderboard"], "--suite", unknown),
            (
                ["leaderboard"],
                "--episode-fn",
                st.sampled_from(
                    ["os:sep", "math:pi", "json:dumps", "haptic_gym:nope", "nomod_xyz:f", "x"]
                ),
            ),
        ],
        "eval-operator": [
            (["eval-operator", "approach-hold"], "--seeds", bad_seed_list),
            (["eval-operator", "approach-hold"], "--duration", bad_float_text()),
            (
                ["eval-operator", "approach-hold"],
                "--controllers",
                st.sampled_from(["", ",", "nope"]),
            ),
            (["eval-operator", "approach-hold"], "--device", unknown),
            (["eval-operator"], "", unknown),  # the operator itself
        ],
        "train-operator": [
            (["train-operator", "--against", "tdpa"], "--threads", bad_int_text(0, 1024)),
            (["train-operator", "--against", "tdpa"], "--timesteps", bad_int_text(1, 10**9)),
            (["train-operator", "--against", "tdpa"], "--n-envs", bad_int_text(1, 64)),
            (["train-operator", "--against", "tdpa"], "--eval-episodes", bad_int_text(1, 1000)),
            (["train-operator", "--against", "tdpa"], "--seed", bad_int_text(0, 2**32 - 1)),
            (["train-operator", "--against", "tdpa"], "--name", bad_name),
            (["train-operator", "--against", "tdpa"], "--episode-seconds", bad_float_text()),
            (
                ["train-operator", "--against", "tdpa"],
                "--weight",
                st.sampled_from(["energy", "energy=nan", "energy=x", "fun=1", "=1", "energy=inf"]),
            ),
            (["train-operator", "--against", "tdpa"], "--out", st.just(file_path)),
            (["train-operator", "--against", "tdpa"], "--device", unknown),
            (["train-operator", "--against", "tdpa"], "--algo", unknown),
            (["train-operator"], "--against", unknown),
        ],
        "bench": [
            (["bench", "controllers"], "--ticks", bad_int_text(1, 1_000_000)),
            (["bench", "env"], "--seconds", bad_float_text()),
            (["bench", "env"], "--seed", seed_bad),
            ([], "bench", unknown),
        ],
    }


def _run_main(argv: list[str]) -> tuple[int, str, str]:
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            rc = main(argv)
        except SystemExit as exc:
            rc = exc.code if isinstance(exc.code, int) else 1
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def cli_sandbox(tmp_path_factory):
    """A working folder that must stay empty, and a file and a folder to misuse."""
    root = tmp_path_factory.mktemp("cli")
    work = root / "work"
    work.mkdir()
    afile = root / "a_file.txt"
    afile.write_text("x")
    adir = root / "a_dir"
    adir.mkdir()
    old = os.getcwd()
    os.chdir(work)
    yield work, str(afile), str(adir)
    os.chdir(old)


@pytest.mark.parametrize(
    "command", ["run", "leaderboard", "eval-operator", "train-operator", "bench"]
)
def test_cli_refuses_bad_options_in_one_line_writing_nothing(cli_sandbox, command) -> None:
    work, afile, adir = cli_sandbox
    cases = cli_cases(afile, adir)[command]
    out_dir = str(work / "out")

    @settings(max_examples=50, deadline=None, suppress_health_check=list(HealthCheck))
    @given(case=st.sampled_from(cases), data=st.data())
    def check(case, data) -> None:
        prefix, opt, strat = case
        value = data.draw(strat, label=opt or "operator")
        argv = [*prefix, f"{opt}={value}" if opt.startswith("--") else value]
        if opt.startswith("--") and command in ("leaderboard", "train-operator") and opt != "--out":
            argv.append(f"--out={out_dir}")
        EXAMPLES[f"cli {command}"] += 1
        rc, out, err = _run_main(argv)
        assert rc == 2, (argv, rc, out, err)
        assert one_line(err), (argv, err)
        assert out == "", (argv, out)
        assert list(work.iterdir()) == [], (argv, list(work.iterdir()))

    check()


def test_missing_extras_are_named_in_one_line(cli_sandbox, monkeypatch) -> None:
    work, _, _ = cli_sandbox
    monkeypatch.setitem(EXTRAS, "rl", ("haptic_gym_no_such_module",))
    monkeypatch.setitem(EXTRAS, "ray", ("haptic_gym_no_such_module",))
    for argv, extra in [
        (["eval-operator", "adversary-prioritized"], "rl"),
        (["eval-operator", "agent:adversary-prioritized"], "rl"),
        (["run", "--scenario", "agent:adversary-prioritized", "--duration", "0.2"], "rl"),
        (["train-operator", "--against", "tdpa", "--out", "o"], "rl"),
        (["leaderboard", "--backend", "ray", "--quick", "--out", "o"], "ray"),
    ]:
        EXAMPLES["cli extras"] += 1
        rc, _out, err = _run_main(argv)
        assert rc == 2 and one_line(err) and f"pip install 'haptic-gym[{extra}]'" in err, err
        assert list(work.iterdir()) == []


def test_help_lists_controllers_scenarios_suites_and_agents() -> None:
    from haptic_gym.operators.trained import list_agents

    rc, out, _ = _run_main(["--help"])
    assert rc == 0
    for needle in ("prioritized-box", "approach-hold", "suite-v0", list_agents()[0]):
        assert needle in out


def test_python_dash_m_runs_the_cli() -> None:
    import subprocess

    p = subprocess.run(
        [sys.executable, "-m", "haptic_gym", "bench", "env", "--seconds", "-1"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 2 and one_line(p.stderr) and "--seconds" in p.stderr


def test_agent_names_stay_in_the_agent_folder() -> None:
    from haptic_gym.operators.trained import load_agent, shipped_card

    for name in ("../../etc/passwd", "../agents/adversary-prioritized", "/abs", "a/b", ".."):
        EXAMPLES["agent loader"] += 1
        for f in (load_agent, shipped_card):
            with pytest.raises(ValueError, match="no paths"):
                f(name)


def test_checkpoint_refusals_say_what_and_why(tmp_path: Path) -> None:
    """A pickle with a payload is refused by torch's weights_only loader: one line that names
    what was blocked, and no advice to retry with weights_only=False; a zip renamed .json and
    non-UTF-8 bytes are refused in one line."""
    import hashlib
    import json
    import zipfile

    import torch

    from haptic_gym.operators.trained import UnsafeCheckpointError, _zoo, load_operator

    class Payload:
        def __reduce__(self):
            return (os.getcwd, ())

    torch.save({"w": Payload()}, tmp_path / "evil.pth")
    card = json.loads((_zoo() / "adversary-prioritized.json").read_text())
    card["weights"] = "evil.pth"
    card["weights_sha256"] = hashlib.sha256((tmp_path / "evil.pth").read_bytes()).hexdigest()
    (tmp_path / "evil.json").write_text(json.dumps(card))
    with pytest.raises(UnsafeCheckpointError) as info:
        load_operator(tmp_path / "evil.json")
    msg = str(info.value)
    assert one_line(msg) and "getcwd" in msg and "nothing in the file was run" in msg
    assert "weights_only" not in msg
    with zipfile.ZipFile(tmp_path / "renamed.json", "w") as zf:
        zf.writestr("data", "{}")
    with pytest.raises(ValueError, match="zip archive"):
        load_operator(tmp_path / "renamed.json")
    (tmp_path / "bin.json").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ValueError, match="not UTF-8 JSON"):
        load_operator(tmp_path / "bin.json")
    rc, _, err = _run_main(["eval-operator", str(tmp_path / "evil.json")])
    assert rc == 2 and one_line(err) and err.startswith("haptic-gym eval-operator: refused:")
