"""A non-editable install carries the model, the suites and the shipped agents."""

import glob
import os
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_wheel_installs_with_its_data(tmp_path):
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "--no-build-isolation",
         "-q", "-w", str(tmp_path / "whl")],
        check=True, capture_output=True,
    )  # fmt: skip
    wheel = glob.glob(str(tmp_path / "whl" / "*.whl"))[0]
    names = set(zipfile.ZipFile(wheel).namelist())
    for needed in ("haptic_gym/assets/delta.xml", "haptic_gym/assets/suite-v0.json",
                   "haptic_gym/agent_zoo/adversary-norm-limited.pth"):  # fmt: skip
        assert needed in names
    assert not any(n.startswith(("envs/", "agents/")) for n in names)  # no generic top level
    target = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target), wheel],
        check=True,
        capture_output=True,
    )
    code = (
        "import haptic_gym, importlib.resources as r;"
        "from haptic_gym.device.model import DeltaDevice;"
        "from haptic_gym.leaderboard.suite import load_suite;"
        "from haptic_gym.operators.trained import load_agent;"
        f"assert haptic_gym.__file__.startswith({str(target)!r}), haptic_gym.__file__;"
        "DeltaDevice(); load_suite('suite-v1'); load_agent('adversary-norm-limited');"
        "print('ok')"
    )
    env = {**os.environ, "PYTHONPATH": str(target)}
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, cwd=tmp_path
    )  # not the repository: its haptic_gym/ would shadow the installed one
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().endswith("ok")
