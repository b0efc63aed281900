"""Provenance: the environment record, the machine and libm path, the shipped lock pins and
their differences."""

from __future__ import annotations

import json
import os
import platform
import re
import subprocess
import sys
from pathlib import Path

import pytest

from haptic_gym import provenance
from haptic_gym.provenance import (
    environment,
    lock_differences,
    lock_warning,
    machine,
    machine_clause,
    machine_differences,
    parse_diagnostics,
    parse_lock,
    summary_line,
)

ROOT = Path(__file__).resolve().parents[1]
LOCK = ROOT / "requirements" / "lock.txt"


def test_parse_lock_reads_hashed_pins_with_canonical_names():
    text = (
        "# header\n"
        "Stable_Baselines3==2.9.2 \\\n    --hash=sha256:ab \\\n    --hash=sha256:cd\n"
        "    # via haptic-gym (pyproject.toml)\n"
        "torch==2.13.0+cpu \\\n    --hash=sha256:ef\n"
        "zope.interface==7.0 ; python_version >= '3.10'\n"
    )
    assert parse_lock(text) == {
        "stable-baselines3": "2.9.2",
        "torch": "2.13.0+cpu",
        "zope-interface": "7.0",
    }
    with pytest.raises(ValueError, match="no 'name==version'"):
        parse_lock("# only comments\n-e .\n")


def test_shipped_pins_are_the_lock_files():
    """haptic_gym/_lock.json is regenerated with the lock (./dev.sh lock); a hand edit of one
    without the other fails here."""
    shipped = json.loads(provenance.LOCK_JSON.read_text(encoding="utf-8"))
    assert shipped["packages"] == parse_lock(LOCK.read_text(encoding="utf-8"))
    assert shipped["python"] == "3.11"
    pins = shipped["packages"]
    assert pins["torch"].startswith("2.13.0")  # the CPU build on this machine's disk
    assert set(provenance.CORE_PACKAGES) <= set(pins)


def test_lock_differences_name_the_installed_and_the_locked_version(monkeypatch, tmp_path):
    installed = {"numpy": "2.4.6", "mujoco": "4.1.0", "torch": None}
    monkeypatch.setattr(provenance, "package_version", lambda d: installed.get(d, "1.0"))
    lock = {"numpy": "2.4.6", "mujoco": "4.0.1", "torch": "2.13.0+cpu", "scipy": "1.0"}
    fake = tmp_path / "_lock.json"
    fake.write_text(json.dumps({"packages": lock}))
    monkeypatch.setattr(provenance, "LOCK_JSON", fake)
    # numpy and scipy agree, torch is not installed (an extra: no difference), mujoco differs;
    # gymnasium, SB3 and mujoco-core are not in this lock
    assert lock_differences() == ["mujoco 4.1.0 (lock 4.0.1)"]
    monkeypatch.setattr(provenance, "LOCK_JSON", tmp_path / "missing.json")
    (msg,) = lock_differences()
    assert msg.startswith("no lock to compare with")


def test_environment_records_versions_code_and_physics_verbatim():
    physics = {"integrator": "mjtIntegrator.mjINT_RK4", "substeps": 1, "sensing": "ideal"}
    env = environment(physics=physics)
    json.dumps(env, allow_nan=False)  # plain JSON
    assert env["physics"] == physics and env["physics"] is not physics
    assert environment()["physics"] is None
    assert re.fullmatch(r"\d+\.\d+\.\d+", env["python"])
    assert {"numpy", "scipy", "mujoco", "gymnasium"} <= set(env["packages"])
    assert env["packages"]["numpy"] == provenance.package_version("numpy")
    assert isinstance(env["lock_differences"], list)
    if (ROOT / ".git").exists() and env["git_commit"] is not None:
        assert re.fullmatch(r"[0-9a-f]{40}", env["git_commit"])
        assert isinstance(env["git_dirty"], bool)
    with pytest.raises(TypeError, match="physics must be a dict or None, got list"):
        environment(physics=[1, 2])


def test_loop_physics_names_the_integrator_and_substeps():
    mujoco = pytest.importorskip("mujoco")
    from haptic_gym.loop import HapticLoop
    from haptic_gym.passivity import make_controller

    loop = HapticLoop(make_controller("none"), substeps=3, sensing="realistic")
    ph = provenance.loop_physics(loop)
    assert ph["substeps"] == 3
    # the name the loop set is the integrator MuJoCo really runs
    assert mujoco.mjtIntegrator(loop.device.model.opt.integrator).name == "mjINT_" + "RK4"
    assert ph["integrator"] == "RK4"
    assert ph["sensing"] == "realistic"
    assert ph["sensing_options"]["delay_ticks"] == 1


def test_summary_and_warning_say_whether_the_versions_are_the_locks():
    env = environment(physics={"substeps": 2})
    env["lock_differences"] = []
    locked = summary_line(env)
    assert "(the versions of requirements/lock.txt)" in locked and "substeps 2" in locked
    assert lock_warning(env) == ""
    env["lock_differences"] = ["mujoco 4.1.0 (lock 4.0.1)"]
    assert "(NOT the versions of requirements/lock.txt)" in summary_line(env)
    assert lock_warning(env).startswith("**Not the locked versions**")
    assert "mujoco 4.1.0 (lock 4.0.1)" in lock_warning(env)


# ----------------------------------------------------------------------------- machine
#: The lines of ``ld.so --list-diagnostics`` that matter, as glibc 2.36 printed them on an AMD
#: EPYC (FMA, AVX2, no FMA4), and under ``GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA``.
EPYC = """\
dl_hwcaps_subdirs="x86-64-v4:x86-64-v3:x86-64-v2"
dl_hwcaps_subdirs_active=0x6
x86.cpu_features.features[0x0].cpuid[0x2]=0xfff83203
x86.cpu_features.features[0x0].active[0x2]=0x7ed83203
x86.cpu_features.features[0x1].active[0x1]=0x208c0128
x86.cpu_features.features[0x2].cpuid[0x2]=0x4003f3
x86.cpu_features.features[0x2].active[0x2]=0x161
"""
MASKED = {"0x6": "0x4", "0x7ed83203": "0x7ed82203", "0x208c0128": "0x208c0108"}
FMA_OFF = "glibc.cpu.hwcaps=-AVX2,-FMA"


def _edit(text: str, swaps: dict[str, str]) -> str:
    for old, new in swaps.items():
        text = text.replace(f"={old}\n", f"={new}\n")
    return text


def test_parse_diagnostics_reads_the_level_and_glibcs_ifunc_choice():
    assert parse_diagnostics(EPYC) == ("x86-64-v3", "fma")
    assert parse_diagnostics(_edit(EPYC, MASKED)) == ("x86-64-v2", "sse2")
    # FMA without AVX2 is not glibc's condition for the fma variants
    assert parse_diagnostics(_edit(EPYC, {"0x208c0128": "0x208c0108"}))[1] == "sse2"
    # FMA4 (CPUID 0x80000001 ECX bit 16, features[0x2]) without AVX2: a Bulldozer; glibc 2.33
    # calls the words "usable"
    bulldozer = _edit(EPYC, MASKED | {"0x161": "0x10161"}).replace(".active[", ".usable[")
    assert parse_diagnostics(bulldozer) == ("x86-64-v2", "fma4")
    assert parse_diagnostics(_edit(EPYC, {"0x6": "0x0"}))[0] == provenance.BASELINE_LEVEL
    assert parse_diagnostics(_edit(EPYC, {"0x6": "0x7"}))[0] == "x86-64-v4"
    with pytest.raises(ValueError, match="no dl_hwcaps_subdirs"):
        parse_diagnostics("ld.so: unrecognized option '--list-diagnostics'\n")


def test_machine_is_plain_json_cached_and_in_every_environment():
    m = machine()
    assert list(m) == ["cpu", "glibc", "isa_level", "libm_path", "tunables", "reason"]
    json.dumps(m, allow_nan=False)
    assert isinstance(m["cpu"], str) and m["cpu"]
    assert m["glibc"] is None or re.fullmatch(r"\d+\.\d+", m["glibc"])
    assert m["tunables"] == os.environ.get("GLIBC_TUNABLES")
    if m["libm_path"] is None:  # not x86-64 glibc >= 2.33: says why
        assert m["isa_level"] is None and m["reason"]
    else:
        assert m["libm_path"] in ("fma", "fma4", "sse2") and m["reason"] is None
        assert re.fullmatch(r"x86-64-(v[234]|baseline)", m["isa_level"])
    m["cpu"] = "changed"  # a copy: the cache is not touched
    assert machine()["cpu"] != "changed" and provenance._machine.cache_info().currsize == 1
    assert environment()["machine"] == machine()


_PROBE = """\
import importlib.util, json, math, sys, hashlib
spec = importlib.util.spec_from_file_location("p", sys.argv[1])
p = importlib.util.module_from_spec(spec)
spec.loader.exec_module(p)
xs = [i * 0.000731 - 10.0 for i in range(30000)]
ys = [math.sin(x) for x in xs] + [math.exp(x) for x in xs] + [math.atan2(x, 1.7) for x in xs]
print(json.dumps([p.machine(), hashlib.sha256(repr(ys).encode()).hexdigest()]))
"""


def _probe(tunables: str | None) -> tuple[dict, str]:
    env = {k: v for k, v in os.environ.items() if k != "GLIBC_TUNABLES"}
    env |= {"GLIBC_TUNABLES": tunables} if tunables else {}
    out = subprocess.run(
        [sys.executable, "-I", "-c", _PROBE, provenance.__file__],
        capture_output=True, text=True, env=env, timeout=60, check=True,
    ).stdout  # fmt: skip
    m, digest = json.loads(out)
    return m, digest


def test_glibc_tunables_that_mask_fma_and_avx2_change_the_libm_path():
    """The recorded path is glibc's: masking FMA and AVX2 moves this machine's libm off the FMA
    variants (v3 needs both), and sin/exp/atan2 give other last bits there."""
    m = machine()
    if platform.machine() != "x86_64" or m["glibc"] is None or m["libm_path"] is None:
        pytest.skip(f"not x86-64 glibc >= 2.33: {m['reason']}")
    if m["libm_path"] != "fma" or m["tunables"]:
        pytest.skip(f"this process's libm is not on the FMA path ({m['libm_path']}, "
                    f"GLIBC_TUNABLES={m['tunables']})")  # fmt: skip
    plain, plain_digest = _probe(None)
    masked, masked_digest = _probe(FMA_OFF)
    assert plain == m
    assert masked["tunables"] == FMA_OFF and masked["cpu"] == m["cpu"]
    assert masked["libm_path"] in ("sse2", "fma4") and masked["isa_level"] == "x86-64-v2"
    assert machine_differences([{"machine": masked}]) == {
        "isa_level": ("x86-64-v2", m["isa_level"]),
        "libm_path": (masked["libm_path"], "fma"),
        "tunables": (FMA_OFF, "none"),
    }
    # the point of recording it: some of these 90 000 results differ in the last bit
    assert masked_digest != plain_digest


def test_summary_line_names_the_machine_when_recorded():
    env = environment()
    env["machine"] = {"cpu": "AMD EPYC", "glibc": "2.36", "isa_level": "x86-64-v3",
                      "libm_path": "fma", "tunables": None, "reason": None}  # fmt: skip
    assert "; on AMD EPYC, glibc 2.36, libm fma (x86-64-v3)" in summary_line(env)
    env["machine"] |= {"tunables": FMA_OFF, "libm_path": "sse2", "isa_level": "x86-64-v2"}
    assert f"libm sse2 (x86-64-v2), GLIBC_TUNABLES={FMA_OFF}" in summary_line(env)
    arm = {"cpu": "unknown", "glibc": "2.36", "isa_level": None, "libm_path": None}
    assert machine_clause(arm) == "unknown, glibc 2.36, libm path unknown"
    del env["machine"]  # a record made before the machine was recorded
    assert "libm" not in summary_line(env)


def test_machine_differences_are_per_field_and_skip_unrecorded_machines():
    here = {"cpu": "AMD EPYC", "glibc": "2.36", "isa_level": "x86-64-v3", "libm_path": "fma"}
    other = here | {"cpu": "Intel Xeon", "libm_path": "sse2"}
    recs = [{"machine": here}, {"machine": other}, {"machine": other | {"cpu": "Apple M2"}},
            {}, None, {"machine": None}]  # fmt: skip
    assert machine_differences(recs, here) == {
        "cpu": ("Apple M2, Intel Xeon", "AMD EPYC"),
        "libm_path": ("sse2", "fma"),
    }
    assert machine_differences([{"machine": here}, {}], here) == {}


FAKE = "haptic_gym.leaderboard.testing:fake_episode"


def test_records_reports_and_run_json_carry_the_machine(capsys):
    from haptic_gym.cli import main
    from haptic_gym.harness.episode import run_one

    ep = {"suite": "suite-test", "controller": "tdpa", "scenario": "approach-hold",
          "device": "equal", "seed": 0, "duration": 0.2}  # fmt: skip
    assert run_one(ep, FAKE)["environment"]["machine"] == machine()
    assert main(["run", "--controller", "none", "--duration", "0.02", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["environment"]["machine"] == machine()


def test_a_record_of_another_machine_is_reused_and_verify_names_the_difference(
    tmp_path, monkeypatch
):
    """The machine is information: it keys nothing (MATCHED_VERSIONS, the store key, the source
    digest), so a record made on another libm path is reused; ``verify`` says where it ran."""
    from haptic_gym.harness.versions import MATCHED_VERSIONS
    from haptic_gym.leaderboard import run_leaderboard
    from haptic_gym.leaderboard.report import write_reports
    from haptic_gym.leaderboard.verify import verify_results

    assert not {"machine", *provenance.MACHINE_FIELDS} & set(MATCHED_VERSIONS)
    suite = tmp_path / "suite-test.json"
    cell = {"scenario": "approach-hold", "device": "equal", "duration_s": 0.5, "seeds": [0]}
    suite.write_text(json.dumps({"suite": "suite-test", "version": 0, "entries": [cell]}))
    here = machine()
    path = "fma" if here["libm_path"] == "sse2" else "sse2"  # another libm path than here's
    there = here | {"cpu": "Other CPU", "libm_path": path}
    kw = {"out": tmp_path, "jobs": 0, "episode_fn": FAKE, "progress": False, "field": ["tdpa"]}
    with monkeypatch.context() as mp:
        mp.setattr(provenance, "machine", lambda: dict(there))
        first = run_leaderboard(["tdpa"], str(suite), **kw)
    assert first.n_run == 1 and first.records[0]["environment"]["machine"] == there
    again = run_leaderboard(["tdpa"], str(suite), **kw)
    assert again.n_reused == 1 and again.n_run == 0
    assert again.records[0]["environment"]["machine"] == there  # where it was computed
    md = write_reports(again.scores(), tmp_path, figures=False)["md"].read_text("utf-8")
    assert f"on {provenance.machine_clause(here)}" in md  # the report: where it was made
    v = verify_results(tmp_path, sample=1, suite=str(suite), episode_fn=FAKE)
    here_path = str(here["libm_path"]) if here["libm_path"] is not None else "none"
    assert v.ok and v.machine == {"cpu": ("Other CPU", here["cpu"]), "libm_path": (path, here_path)}
    line = next(ln for ln in v.markdown().splitlines() if "another machine" in ln)
    assert f"cpu Other CPU, here {here['cpu']}; libm_path {path}, here {here_path}" in line
