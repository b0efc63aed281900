"""Numbers on another machine (issue 20): the crosscheck of two runs on two libm paths, the
chaotic pairs a suite records, and ``leaderboard verify --against`` a reference.

The machinery is tested on :func:`haptic_gym.leaderboard.testing.fake_episode` (real controllers
on a synthetic input stream, deterministic), with "another machine" made by editing a copy of a
run's records; one test re-runs real episodes of the committed reference, and belongs to the
number-sensitive tests that ``.ci/run`` repeats under the other libm path.
"""

from __future__ import annotations

import gzip
import json
import shutil
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from haptic_gym.harness.store import RESULTS_FILE, seal
from haptic_gym.leaderboard.crosscheck import compare_runs, write_suite_block
from haptic_gym.leaderboard.runner import run_leaderboard
from haptic_gym.leaderboard.suite import load_suite, suite_path
from haptic_gym.leaderboard.verify import means_agree, verify_against

FAKE = "haptic_gym.leaderboard.testing:fake_episode"
REFERENCE = Path(__file__).resolve().parent.parent / "docs" / "reference" / "suite-v3.jsonl.gz"


def _main(argv: list[str]) -> int:
    from haptic_gym.cli import main

    return main(argv)


def _run(out: Path, controllers=("tdpa", "prioritized-box", "none")) -> Path:
    cells = ["approach-hold/equal/ideal", "tap/weak-j2/ideal"]
    run_leaderboard(list(controllers), "suite-v3", cells=cells, seeds=4, duration=0.2, out=out,
                    jobs=0, episode_fn=FAKE, progress=False, field=list(controllers))  # fmt: skip
    return out / RESULTS_FILE


def _edit(path: Path, pick, change) -> int:
    """Apply ``change(metrics, rec)`` to the records ``pick(rec)`` selects, SHA-256 recomputed (a
    careful forger, or another machine's last bits); returns how many were edited."""
    lines = path.read_text().splitlines()
    n = 0
    for i, ln in enumerate(lines):
        rec = json.loads(ln)
        if pick(rec):
            change(rec["metrics"], rec)
            lines[i] = json.dumps(seal(rec), sort_keys=True)
            n += 1
    path.write_text("\n".join(lines) + "\n")
    return n


def _is(controller: str, scenario: str):
    return lambda r: r["controller"] == controller and r["scenario"] == scenario


# ----------------------------------------------------------------------------- means_agree
@given(
    st.lists(st.floats(-1e3, 1e3), min_size=2, max_size=8),
    st.floats(-1e3, 1e3),
    st.floats(0.0, 1e-3),
)
def test_seed_means_agreement_is_symmetric_and_far_means_disagree(xs, shift, floor):
    ys = [x + 1e-9 for x in xs]
    assert means_agree(xs, ys, (floor, 0.0)) == means_agree(ys, xs, (floor, 0.0))
    assert means_agree(xs, xs, (0.0, 0.0))[0]
    agree, bound = means_agree(xs, [x + shift for x in xs], (floor, 0.0))
    assert bound >= floor
    if abs(shift) > 2 * bound + 1e-9 * max(map(abs, [*xs, shift])):
        assert not agree


def test_seed_means_judged_against_their_spread():
    a = [1.0, 2.0, 3.0, 4.0]
    assert means_agree(a, [1.5, 2.5, 3.5, 4.5], (0.0, 0.0))[0]  # half a seed step: noise
    assert not means_agree(a, [11.0, 12.0, 13.0, 14.0], (0.0, 0.0))[0]
    assert not means_agree([1.0] * 4, [1.1] * 4, (0.01, 0.0))[0]  # no spread: the floor decides
    assert means_agree([1.0] * 4, [1.005] * 4, (0.01, 0.0))[0]
    assert not means_agree([1.0, None], [1.0, 2.0], (1.0, 0.0))[0]  # a lost value never agrees


# ----------------------------------------------------------------------------- crosscheck
def test_crosscheck_finds_the_chaotic_pair_and_keeps_the_verdicts(tmp_path, capsys):
    a = _run(tmp_path / "a")
    (tmp_path / "b").mkdir()
    b = tmp_path / "b" / RESULTS_FILE
    shutil.copy(a, b)

    def wobble(m, rec):  # a last bit grown into a slightly different episode, per seed
        m["force_rms_error"] *= 1.0 + 0.01 * (1 + rec["seed"])

    assert _edit(b, _is("tdpa", "tap"), wobble) == 4
    check = compare_runs(tmp_path / "a", tmp_path / "b")
    assert check.chaotic == {"tdpa": ["tap/weak-j2/ideal"]}
    assert check.same_ranking and not check.gate_flips and check.ok
    (((c, cell), shifts),) = check.shifts.items()
    assert (c, cell) == ("tdpa", "tap/weak-j2/ideal") and shifts["force_rms_error"][2] > 0
    assert shifts["violation_share"][2] == 0.0
    assert _main(["leaderboard", "crosscheck", str(tmp_path / "a"), str(tmp_path / "b")]) == 0
    text = capsys.readouterr().out
    assert "**1 chaotic**" in text and "Ranking: **the same**" in text and "**0 flipped**" in text
    # the suite file records it, and the suite then judges that pair by its seed mean
    suite_file = tmp_path / "suite-v3.json"
    shutil.copy(suite_path("suite-v3"), suite_file)
    write_suite_block(check, suite_file)
    s = load_suite(str(suite_file))
    assert s.is_chaotic("tdpa", "tap/weak-j2/ideal")
    assert not s.is_chaotic("tdpa", "approach-hold/equal/ideal")
    assert not s.is_chaotic("prioritized-box", "tap/weak-j2/ideal")
    assert s.is_chaotic("mypkg:MyPC", "tap/weak-j2/ideal")  # never measured: by distribution


def test_crosscheck_reports_a_gate_verdict_that_flips(tmp_path, capsys):
    a = _run(tmp_path / "a")
    (tmp_path / "b").mkdir()
    b = tmp_path / "b" / RESULTS_FILE
    shutil.copy(a, b)

    def breach(m, rec):
        m["violation_share"] = 0.5

    _edit(b, _is("prioritized-box", "tap"), breach)
    check = compare_runs(tmp_path / "a", tmp_path / "b")
    assert ("prioritized-box", "tap/weak-j2/ideal", "limits") in check.gate_flips
    assert not check.ok
    rc = _main(["leaderboard", "crosscheck", str(tmp_path / "a"), str(tmp_path / "b")])
    assert rc == 1 and "fails in B only" in capsys.readouterr().out
    assert _main(["leaderboard", "crosscheck", str(tmp_path / "a"), str(tmp_path / "x")]) == 2


# ----------------------------------------------------------------------------- --against
def _suite_with(tmp_path: Path, chaotic: dict) -> str:
    data = json.loads(suite_path("suite-v3").read_text())
    data["libm_chaotic"] = {"controllers": ["tdpa", "prioritized-box", "none"], "chaotic": chaotic}
    p = tmp_path / "suite.json"
    p.write_text(json.dumps(data))
    return str(p)


def test_a_reference_reproduces_and_a_tampered_cell_is_caught(tmp_path, capsys):
    ref = _run(tmp_path / "ref")
    gz = tmp_path / "ref.jsonl.gz"
    gz.write_bytes(gzip.compress(ref.read_bytes()))
    suite = _suite_with(tmp_path, {"tdpa": ["tap/weak-j2/ideal"]})
    v = verify_against(gz, suite=suite, episode_fn=FAKE)
    assert v.ok, v.markdown()
    assert len(v.pairs) == 6 and {p["mode"] for p in v.pairs} == {"episode", "distribution"}
    (chaotic,) = [p for p in v.pairs if p["mode"] == "distribution"]
    assert (chaotic["controller"], chaotic["cell"], chaotic["seeds"]) == (
        "tdpa",
        "tap/weak-j2/ideal",
        4,
    )

    # within the seeds' spread: a chaotic pair still reproduces, a deterministic one does not
    def nudge(m, rec):
        m["force_rms_error"] *= 1.0 + 1e-2 * (-1) ** rec["seed"]

    _edit(ref, _is("tdpa", "tap"), nudge)
    _edit(ref, _is("tdpa", "approach-hold"), nudge)
    v = verify_against(ref, suite=suite, episode_fn=FAKE)
    bad = [(p["controller"], p["cell"]) for p in v.pairs if not p["ok"]]
    assert bad == [("tdpa", "approach-hold/equal/ideal")], v.markdown()

    # one tampered chaotic cell, far outside its spread: caught, named, exit 1
    def forge(m, rec):  # a chatter-free controller, on paper
        m["chatter_share"] *= 0.5

    ref2 = _run(tmp_path / "ref2")
    _edit(ref2, _is("tdpa", "tap"), forge)
    v = verify_against(ref2, suite=suite, episode_fn=FAKE)
    (bad,) = [p for p in v.pairs if not p["ok"]]
    assert (bad["controller"], bad["cell"]) == ("tdpa", "tap/weak-j2/ideal")
    assert "`chatter_share` seed mean" in bad["details"][0]
    argv = ["leaderboard", "verify", "--against", str(ref2), "--suite", suite, "--episode-fn", FAKE]
    assert _main(argv) == 1
    out = capsys.readouterr().out
    assert "1 pair(s) do not reproduce" in out and "`tdpa` tap/weak-j2/ideal" in out
    assert _main([*argv, "--controllers", "prioritized-box"]) == 0
    capsys.readouterr()

    # a forged gate pass in a chaotic cell: its violations set to zero. The seeds' spread is
    # wide enough to hide a move of the mean, but the gate verdict may not flip (none did
    # between the two libm paths), so it is caught
    def clean(m, rec):
        m["violation_share"] = 0.0

    ref3 = _run(tmp_path / "ref3")
    _edit(ref3, _is("tdpa", "tap"), clean)
    v = verify_against(ref3, suite=suite, episode_fn=FAKE, pairs=[("tdpa", "tap/weak-j2/ideal")])
    (bad,) = v.pairs
    assert not bad["ok"] and bad["details"][0].startswith("gate check `limits`: passes in the")
    assert _main([*argv[:3], str(tmp_path / "nope.jsonl.gz")]) == 2
    assert _main(["leaderboard", "verify"]) == 2  # neither DIR nor --against


def test_a_reference_line_with_a_broken_crc_fails_the_verification(tmp_path):
    ref = _run(tmp_path / "ref", controllers=("tdpa",))
    text = ref.read_text().replace('"seed": 1', '"seed": 9', 1)
    ref.write_text(text)
    v = verify_against(ref, episode_fn=FAKE, sample=1)
    assert v.bad_lines == 1 and not v.ok


@pytest.mark.libm
@pytest.mark.skipif(not REFERENCE.exists(), reason="the committed reference is missing")
def test_the_committed_reference_reproduces_here():
    """Real episodes: a pair of the README's leaderboard that is deterministic across libm
    paths and a chaotic one, re-run on this machine and libm path and judged as ``verify
    --against`` judges them (``.ci/run`` runs this on both paths)."""
    suite = load_suite("suite-v3")
    chaotic = suite.libm_chaotic["chaotic"]
    det = ("prioritized-active-set", "tap/weak-j2/ideal")
    cha = ("reference-direction", "approach-hold/equal/ideal")
    assert not suite.is_chaotic(*det) and suite.is_chaotic(*cha), chaotic
    v = verify_against(REFERENCE, pairs=[det, cha])
    assert v.ok, v.markdown()
    assert {(p["controller"], p["cell"], p["mode"]) for p in v.pairs} == {
        (*det, "episode"),
        (*cha, "distribution"),
    }
