"""Provenance: the environment record, the shipped lock pins and their differences."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from haptic_gym import provenance
from haptic_gym.provenance import (
    environment,
    lock_differences,
    lock_warning,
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
