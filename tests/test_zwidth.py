"""Z-width maps: the stability criterion on synthetic traces, the grid, a small sweep end to
end with resume (real physics, and a killed run on the fake point), and the CLI's refusals."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from haptic_gym.cli import main
from haptic_gym.harness.store import RESULTS_FILE, ResultsStore, record_key
from haptic_gym.studies.zwidth import criterion
from haptic_gym.studies.zwidth.grid import (
    Point,
    axes,
    check_rate,
    parse_grid,
    parse_range,
    stable_area,
)
from haptic_gym.studies.zwidth.sweep import ZwidthResult, run_zwidth
from haptic_gym.studies.zwidth.testing import fake_boundary

#: Expected values come from simulated episodes: .ci/run repeats these on the other libm path.
pytestmark = pytest.mark.libm

TS = 2e-4
FAKE = "haptic_gym.studies.zwidth.testing:fake_point"
SLOW_FAKE = "haptic_gym.studies.zwidth.testing:slow_fake_point"


def synthetic(z: np.ndarray, energy: np.ndarray | None = None) -> dict:
    """A trace with handle height ``z`` (m) and true energy ``energy`` (J, default 0)."""
    n = len(z)
    x = np.zeros((n, 3))
    x[:, 2] = z
    return {"ts": TS, "x": x, "energy_true": np.zeros(n) if energy is None else energy}


def sine(n, freq, amp, offset=-0.17):
    return offset + amp * np.sin(2 * np.pi * freq * np.arange(n) * TS)


# ---------------------------------------------------------------- the criterion
@given(freq=st.floats(0.1, 2.5), amp=st.floats(0.0, 0.01))
@settings(max_examples=30, deadline=None)
def test_slow_deliberate_motion_passes_the_oscillation_test(freq, amp):
    """Motion below 2.5 Hz with up to 10 mm amplitude stays under the 0.1 mm bound: a 20 ms
    moving mean follows it to within 1 - sinc(0.05) = 0.4 % of the amplitude."""
    v = criterion.verdict(synthetic(sine(4000, freq, amp)))
    assert v["oscillation_amplitude"] < 0.5 * criterion.OSCILLATION_TOL
    assert v["stable"] == 1.0


@given(freq=st.floats(40.0, 1000.0), amp=st.floats(2e-4, 5e-3))
@settings(max_examples=30, deadline=None)
def test_a_contact_oscillation_is_measured_at_its_amplitude(freq, amp):
    """A wall ringing at 40 Hz to 1 kHz: the moving mean keeps at most sinc(0.8) = 23 % of it,
    so the measured amplitude is within 30 % of the true one, and the point is unstable."""
    v = criterion.verdict(synthetic(sine(4000, freq, amp)))
    assert 0.7 * amp <= v["oscillation_amplitude"] <= 1.3 * amp
    assert v["stable"] == 0.0
    # the tap's episodes are not oscillation-tested
    assert criterion.verdict(synthetic(sine(4000, freq, amp)), oscillation=False)["stable"] == 1.0


@given(
    freq=st.floats(40.0, 400.0),
    amp=st.floats(2e-4, 5e-3),
    tau=st.floats(0.02, 0.2),
    grow=st.booleans(),
)
@settings(max_examples=30, deadline=None)
def test_a_decaying_ring_passes_and_a_growing_one_fails(freq, amp, tau, grow):
    """An impact ringing with time constant tau (s) shrinks by e^(-0.1/tau) <= 0.61 over the
    0.1 s between the two scored windows of a 0.4 s episode: it passes even while still
    above the bound; the same ring growing at that rate fails."""
    n = 2000
    t = np.arange(n) * TS
    env = np.exp((t if grow else -t) / tau)
    z = -0.17 + amp * env / env.max() * np.sin(2 * np.pi * freq * t)
    v = criterion.verdict(synthetic(z))
    assert v["stable"] == float(not grow or v["oscillation_amplitude"] <= criterion.OSCILLATION_TOL)
    if grow:
        assert v["oscillation_decay"] > 1.0


def test_only_the_end_of_the_episode_is_scored():
    """A ringing impact that has died out before the last half of the episode passes."""
    n = 5000
    z = np.full(n, -0.17)
    z[: n // 2] += sine(n // 2, 60.0, 1e-3, 0.0)
    assert criterion.oscillation_amplitude(synthetic(z)) == pytest.approx(0.0, abs=1e-12)
    z[-300:] += 5e-4  # a step late in the episode is seen (half of it survives the mean)
    assert criterion.oscillation_amplitude(synthetic(z)) >= 2.4e-4


@given(deficit=st.floats(0.0, 0.2), rebound=st.floats(0.0, 1.0))
@settings(max_examples=40, deadline=None)
def test_energy_deficit_is_the_deepest_generated_energy(deficit, rebound):
    """True energy dips to -deficit and recovers part of it: the deficit is the dip, and the
    point is stable iff the dip is within ENERGY_TOL."""
    n = 1000
    e = np.r_[
        np.linspace(0, -deficit, n // 2), np.linspace(-deficit, -deficit * (1 - rebound), n // 2)
    ]
    v = criterion.verdict(synthetic(np.full(n, -0.17), e))
    assert v["energy_deficit"] == pytest.approx(deficit, rel=1e-12, abs=1e-15)
    assert v["stable"] == float(deficit <= criterion.ENERGY_TOL)


def test_divergence_is_unstable_whatever_the_numbers():
    tr = synthetic(np.full(1000, -0.17))
    assert criterion.verdict(tr)["stable"] == 1.0
    assert criterion.verdict(tr, diverged=True)["stable"] == 0.0
    tr["x"][500, 2] = np.nan
    v = criterion.verdict(tr)
    assert v["stable"] == 0.0 and v["diverged"] == 1.0
    tr = synthetic(np.full(1000, -0.17), np.r_[np.zeros(999), np.inf])
    assert criterion.verdict(tr)["stable"] == 0.0


# ---------------------------------------------------------------- the grid
def test_grid_and_range_parsing():
    assert parse_grid("20x20") == (20, 20) and parse_grid("3X5") == (3, 5)
    for bad in ("20", "20x", "axb", "1x20", "20x201", "2x2x2", "-3x3"):
        with pytest.raises(ValueError, match="grid"):
            parse_grid(bad)
    assert parse_range("--k-range", "1e3:1e5", positive=True) == (1e3, 1e5)
    for bad in ("0:10", "10:1", "1e3", "a:b", "nan:1"):
        with pytest.raises(ValueError, match="--k-range"):
            parse_range("--k-range", bad, positive=True)


def test_rates():
    assert check_rate(5000) == 5000.0 and check_rate("1250") == 1250.0
    for bad in (3000, 0, 20000, "fast", None, float("nan")):
        with pytest.raises(ValueError, match="loop rate must be one of"):
            check_rate(bad)


@given(
    k=st.floats(1.0, 1e7),
    b=st.floats(-1e4, 1e4),
    rate=st.sampled_from([1000.0, 5000.0, 10000.0]),
    velocity=st.sampled_from(["backward-difference", "lowpass", "lsq"]),
)
def test_point_strings_round_trip(k, b, rate, velocity):
    p = Point(k, b, rate, velocity, "haptic_gym:HapticWall-v0")
    assert Point.parse(p.spec()) == p


@given(nk=st.integers(2, 30), nb=st.integers(2, 30), cut=st.floats(-150.0, 150.0))
@settings(max_examples=40, deadline=None)
def test_stable_area_of_a_half_plane(nk, nb, cut):
    """Stable where B >= cut: the area is span(log K) × (B_max - cut) up to one cell of B."""
    ks, bs = axes((nk, nb))
    m = (bs[None, :] >= cut) * np.ones((nk, 1))
    lk = np.log10(ks[-1] / ks[0])
    db = bs[1] - bs[0]
    assert stable_area(np.ones((nk, nb)), ks, bs) == pytest.approx(lk * 300.0)
    assert stable_area(np.zeros((nk, nb)), ks, bs) == 0.0
    assert abs(stable_area(m, ks, bs) - lk * (150.0 - cut)) <= lk * db + 1e-9


# ---------------------------------------------------------------- sweeps
def test_a_3x3_sweep_end_to_end_and_its_resume(tmp_path):
    """Real physics: none and prioritized-box on a 3 × 3 grid; the reports and figures are
    written; a second run reuses every point; a lost tail (a killed run) reruns only it."""
    kw = dict(grid=(3, 3), out=tmp_path, jobs=0, progress=False)
    first = run_zwidth(["prioritized-box"], **kw)
    assert first.controllers == ["none", "prioritized-box"] and first.n_run == 18
    assert not first.errors
    for pc in first.controllers:
        assert set(np.unique(first.maps[pc])) <= {0.0, 1.0}
    # the active paper wall at the top corner: none fails, prioritized-box holds (B = -150)
    assert first.maps["none"][:, 0].sum() == 0
    assert first.area("prioritized-box") > first.area("none") > 0
    from haptic_gym.studies.zwidth.sweep import write_reports

    paths = write_reports(first, tmp_path)
    doc = json.loads((tmp_path / "zwidth.json").read_text())
    assert doc["controllers"]["none"]["ratio_to_none"] == pytest.approx(1.0)
    assert doc["controllers"]["prioritized-box"]["stable_area"] == pytest.approx(
        first.area("prioritized-box")
    )
    assert all(p.exists() and p.stat().st_size > 0 for p in paths)
    assert "| prioritized-box |" in (tmp_path / "zwidth.md").read_text()
    assert (tmp_path / "zwidth-maps.png") in paths
    back = ZwidthResult.from_json(doc)  # a finished sweep's report redraws the same tables
    assert back.markdown() == first.markdown()
    for pc in first.controllers:
        np.testing.assert_array_equal(back.maps[pc], first.maps[pc])

    again = run_zwidth(["prioritized-box"], **kw)
    assert again.n_run == 0 and again.n_reused == 18
    path = tmp_path / RESULTS_FILE
    lines = path.read_bytes().split(b"\n")
    path.write_bytes(b"\n".join(lines[:13]) + b"\n" + lines[13][:40])  # 13 whole + a torn one
    resumed = run_zwidth(["prioritized-box"], **kw)
    assert resumed.n_reused == 13 and resumed.n_run == 5
    for pc in first.controllers:
        np.testing.assert_array_equal(resumed.maps[pc], first.maps[pc])


def test_killed_sweep_resumes_without_redoing_points(tmp_path):
    out = tmp_path / "killed"
    code = (
        "from haptic_gym.studies.zwidth.sweep import run_zwidth;"
        f"run_zwidth(['tdpa'], grid=(3, 3), out={str(out)!r}, jobs=2, progress=False,"
        f" episode_fn={SLOW_FAKE!r})"
    )
    env = os.environ | {"HAPTIC_GYM_FAKE_SLEEP": "0.3"}
    proc = subprocess.Popen([sys.executable, "-c", code], env=env, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    results = out / RESULTS_FILE
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline:
            if results.exists() and results.read_bytes().count(b"\n") >= 4:
                break
            time.sleep(0.02)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its workers: the group we started
        proc.wait()
    n_before = results.read_bytes().count(b"\n")
    assert 4 <= n_before < 18, "the sweep was not killed halfway"
    resumed = run_zwidth(["tdpa"], grid=(3, 3), out=out, jobs=0, progress=False,
                         episode_fn=SLOW_FAKE)  # fmt: skip
    assert resumed.n_reused == n_before and resumed.n_run == 18 - n_before
    recs = ResultsStore(results).load()
    assert len(recs) == 18 and len({record_key(r) for r in recs}) == 18
    ks, bs = resumed.ks, resumed.bs
    for pc in ("none", "tdpa"):
        want = bs[None, :] >= np.array([fake_boundary(pc, k, 5000.0) for k in ks])[:, None]
        np.testing.assert_array_equal(resumed.maps[pc], want.astype(float))


def test_rate_and_estimator_are_part_of_a_point(tmp_path):
    """Another rate or velocity estimator is another point: nothing is reused across them."""
    kw = dict(grid=(2, 2), out=tmp_path, jobs=0, progress=False, episode_fn=FAKE)
    a = run_zwidth(["tdpa"], **kw)
    b = run_zwidth(["tdpa"], velocity="lowpass", **kw)
    c = run_zwidth(["tdpa"], rate=1000, **kw)
    assert a.n_run == b.n_run == c.n_run == 8
    assert run_zwidth(["tdpa"], rate=1000, **kw).n_reused == 8
    # the fake boundary moves with K·T/2: at 1 kHz high K needs more damping
    assert c.area("none") <= a.area("none")


# ---------------------------------------------------------------- the CLI
@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--controllers", "nope"], "unknown controller 'nope'; known controllers: none"),
        (["--controllers", "tdpa", "--grid", "20by20"], "grid must be"),
        (["--controllers", "tdpa", "--grid", "1x5"], "grid sides"),
        (["--controllers", "tdpa", "--rate", "3000"], "loop rate must be one of 1000, 1250"),
        (["--controllers", "tdpa", "--velocity", "kalman"], "velocity estimator must be one of"),
        (["--controllers", "tdpa", "--k-range", "0:1e5"], "--k-range must be finite with 0 <"),
        (["--controllers", "tdpa,,none"], "--controllers must be comma-separated"),
        # --device names a motor preset everywhere else: zwidth's env id is --env only
        (
            ["--controllers", "tdpa", "--device", "HapticSlider-v0"],
            "zwidth takes the env id (such as HapticWall-v0) as --env",
        ),
        (["--controllers", "tdpa", "--device", "weak-j2"], "maps always run on the 'equal'"),
    ],
)
def test_cli_refuses_bad_input_in_one_line(tmp_path, capsys, args, needle):
    assert main(["zwidth", *args, "--out", str(tmp_path), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and err.startswith("haptic-gym zwidth: error:") and "\n" not in err
    assert not (tmp_path / RESULTS_FILE).exists()  # refused before anything ran


def test_zwidth_help_names_env_and_not_device(capsys):
    """``--env`` is the env id; ``--device`` is no option of ``zwidth`` (it is refused)."""
    with pytest.raises(SystemExit):
        main(["zwidth", "--help"])
    out = capsys.readouterr().out
    assert "--env" in out and "--device" not in out


def test_spectrum_cli_writes_its_figure(tmp_path, capsys):
    out = tmp_path / "spectrum.png"
    assert main(["spectrum", "--controllers", "prioritized-box", "--out", str(out)]) == 0
    table = capsys.readouterr().out
    assert "| none |" in table and "| prioritized-box |" in table
    assert out.stat().st_size > 0


@pytest.mark.slow
def test_ray_backend_gives_the_local_maps(tmp_path):
    pytest.importorskip("ray")
    kw = dict(grid=(2, 3), jobs=1, progress=False, episode_fn=FAKE)
    local = run_zwidth(["tdpa"], out=tmp_path / "local", **kw)
    ray = run_zwidth(["tdpa"], out=tmp_path / "ray", backend="ray", **kw)
    assert ray.n_run == 12
    for pc in local.controllers:
        np.testing.assert_array_equal(ray.maps[pc], local.maps[pc])
    with pytest.raises(ValueError, match="backend must be 'local' or 'ray'"):
        run_zwidth(["tdpa"], out=tmp_path, backend="dask", **kw)
