"""A non-editable install carries the model, the suites, the lock's pins and the shipped agents."""

import glob
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from haptic_gym.provenance import parse_lock

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel_install(tmp_path_factory, build_backend):
    """``(member names of the wheel, folder it was pip-installed into)``, built once."""
    tmp = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "--no-build-isolation",
         "-q", "-w", str(tmp / "whl")],
        check=True, capture_output=True,
    )  # fmt: skip
    wheel = glob.glob(str(tmp / "whl" / "*.whl"))[0]
    names = set(zipfile.ZipFile(wheel).namelist())
    target = tmp / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target), wheel],
        check=True,
        capture_output=True,
    )
    return names, target


def run_installed(target: Path, code: str) -> str:
    """Run ``code`` against the installed copy; its stdout."""
    code = (
        "import haptic_gym;"
        f"assert haptic_gym.__file__.startswith({str(target)!r}), haptic_gym.__file__;" + code
    )
    env = {**os.environ, "PYTHONPATH": str(target)}
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, cwd=target.parent
    )  # not the repository: its haptic_gym/ would shadow the installed one
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout


def test_wheel_carries_its_data(wheel_install):
    names, _ = wheel_install
    for needed in ("haptic_gym/assets/delta.xml", "haptic_gym/assets/suite-v0.json",
                   "haptic_gym/agent_zoo/adversary-norm-limited.pth",
                   "haptic_gym/_lock.json"):  # fmt: skip
        assert needed in names
    assert not any(n.startswith(("envs/", "agents/")) for n in names)  # no generic top level


def test_installed_wheel_loads_its_model_and_suites_and_knows_the_lock(wheel_install):
    _, target = wheel_install
    out = run_installed(
        target,
        "import json;"
        "from haptic_gym.device.model import DeltaDevice;"
        "from haptic_gym.leaderboard.suite import load_suite;"
        "from haptic_gym.provenance import environment, locked_versions;"
        "DeltaDevice(); load_suite('suite-v1'); env = environment();"
        "print(json.dumps([locked_versions(), env['git_commit'], env['lock_differences']]))",
    )
    pins, commit, diffs = json.loads(out)
    assert pins == parse_lock((ROOT / "requirements" / "lock.txt").read_text(encoding="utf-8"))
    assert commit is None  # installed, not a checkout
    assert isinstance(diffs, list) and not any("no lock" in d for d in diffs)


@pytest.mark.slow
def test_installed_wheel_loads_a_shipped_agent(wheel_install):
    pytest.importorskip(
        "stable_baselines3", reason="stable-baselines3 not installed (pip install 'haptic-gym[rl]')"
    )
    _, target = wheel_install
    code = "from haptic_gym.operators.trained import load_agent;"
    code += "load_agent('adversary-norm-limited'); print('ok')"
    assert run_installed(target, code).strip().endswith("ok")
