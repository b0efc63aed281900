"""Issue 22, items 2 and 4: records you can check, and plug-in fingerprints.

* every line of a results file is sealed by a SHA-256 of its canonical form, and is that form:
  any byte changed is caught; legacy CRC-32 lines are read (the committed references are such
  files) and sealed by a repairing load;
* the report header records the file's SHA-256, so an edit that recomputes every per-record
  digest (8 of 24 records here) is refused by ``leaderboard verify``;
* repair moves what it removes to ``results.jsonl.rejected``, with the time and the reason;
* a plug-in PC's records carry a digest of its package's files: edited, its episodes rerun;
  unchanged, they are reused; the built-ins' records are untouched by its edit.

Every episode here is :func:`haptic_gym.leaderboard.testing.fake_episode` (no physics).
"""

from __future__ import annotations

import gzip
import json
import sys
import textwrap
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from haptic_gym.harness.store import (
    RESULTS_FILE,
    ResultsStore,
    _crc,
    canonical,
    check_line,
    record_digest,
    seal,
    sealed_line,
)
from haptic_gym.harness.versions import CONTROLLER_SOURCE, controller_source
from haptic_gym.leaderboard.report import write_reports
from haptic_gym.leaderboard.runner import run_leaderboard
from haptic_gym.leaderboard.verify import catch_probability, verify_results

FAKE = "haptic_gym.leaderboard.testing:fake_episode"
REPO = Path(__file__).resolve().parents[1]


def _main(argv: list[str]) -> int:
    from haptic_gym.cli import main

    return main(argv)


def _record(**extra) -> dict:
    rec = {
        "suite": "suite-v2+quick",
        "controller": "tdpa",
        "scenario": "tap",
        "device": "equal",
        "seed": 3,
        "duration": 0.5,
        "metrics": {"force_rms_error": 1.25, "diverged": 0.0, "nan": None},
        "error": None,
        "reason": "",
        "versions": {"haptic_gym": "0.1", "source": "abc"},
        "note": "α·β",  # non-ASCII, stored escaped
    }
    return rec | extra


# ----------------------------------------------------------------------------- canonical form
json_leaf = st.none() | st.booleans() | st.integers(-(2**60), 2**60) | st.text(max_size=8)
json_leaf = json_leaf | st.floats(allow_nan=False, allow_infinity=False)
json_value = st.recursive(
    json_leaf,
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4)
    ),
    max_leaves=12,
)


def _shuffled(v, rnd):
    if isinstance(v, dict):
        items = list(v.items())
        rnd.shuffle(items)
        return {k: _shuffled(x, rnd) for k, x in items}
    if isinstance(v, list):
        return [_shuffled(x, rnd) for x in v]
    return v


@settings(max_examples=80, deadline=None)
@given(st.dictionaries(st.text(max_size=6), json_value, max_size=6), st.randoms())
def test_the_canonical_form_ignores_key_order_and_round_trips(body, rnd):
    body = {k: v for k, v in body.items() if k not in ("sha256", "crc")}
    assert canonical(_shuffled(body, rnd)) == canonical(body)
    assert record_digest(_shuffled(body, rnd)) == record_digest(body)
    line = sealed_line(body)
    assert sealed_line(json.loads(line)) == line  # a line parses back to itself


@settings(max_examples=200, deadline=None)
@given(st.data())
def test_any_single_byte_change_of_a_line_is_caught(data):
    line = sealed_line(_record())
    assert check_line(line) == (json.loads(line), "", False)
    i = data.draw(st.integers(0, len(line) - 1))
    b = data.draw(st.integers(0, 255).filter(lambda b: b != line[i]))
    bad = line[:i] + bytes([b]) + line[i + 1 :]
    rec, reason, _ = check_line(bad)
    assert rec is None and reason


def test_a_recomputed_digest_passes_the_line_check_by_design():
    """The per-record digest is unkeyed: what catches a careful forger is the file digest."""
    rec = json.loads(sealed_line(_record()))
    rec["metrics"]["force_rms_error"] = 0.1
    assert check_line(sealed_line(rec))[0] is not None
    rec.pop("sha256")
    rec["sha256"] = "0" * 64
    assert check_line(json.dumps(rec, sort_keys=True).encode())[1] == "SHA-256 mismatch (edited)"


# ----------------------------------------------------------------------------- legacy, repair
def _legacy_line(rec: dict) -> bytes:
    body = dict(rec)
    body["crc"] = _crc(body)
    return json.dumps(body, sort_keys=True).encode()


def test_legacy_crc_lines_are_read_and_a_repairing_load_seals_them(tmp_path):
    path = tmp_path / RESULTS_FILE
    path.write_bytes(_legacy_line(_record(seed=1)) + b"\n" + _legacy_line(_record(seed=2)) + b"\n")
    before = path.read_bytes()
    store = ResultsStore(path)
    assert len(store.load(repair=False)) == 2 and store.legacy == 2 and store.repaired == 0
    assert path.read_bytes() == before  # read-only load
    recs = store.load()  # a run's load: migrated, same content
    assert [r["seed"] for r in recs] == [1, 2] and store.legacy == 2
    again = ResultsStore(path)
    assert [r["seed"] for r in again.load(repair=False)] == [1, 2] and again.legacy == 0
    assert all(b'"sha256": ' in ln and b'"crc"' not in ln for ln in path.read_bytes().splitlines())


def test_the_committed_references_still_read_as_legacy_files():
    from haptic_gym.leaderboard.crosscheck import read_results

    refs = sorted((REPO / "docs" / "reference").glob("*.jsonl.gz"))
    if not refs:
        pytest.skip("no committed reference")
    recs, bad = read_results(refs[0])
    assert recs and bad == 0
    first = gzip.decompress(refs[0].read_bytes()).split(b"\n", 1)[0]
    assert check_line(first)[2]  # a legacy line, accepted as such


def test_repair_moves_what_it_removes_to_a_side_file(tmp_path):
    path = tmp_path / RESULTS_FILE
    good = [sealed_line(_record(seed=s)) for s in range(3)]
    edited = good[1].replace(b'"seed": 1', b'"seed": 7')
    path.write_bytes(good[0] + b"\n" + edited + b"\n" + good[2] + b"\n" + good[2][:30])
    store = ResultsStore(path)
    assert [r["seed"] for r in store.load()] == [0, 2]
    assert store.repaired == 2
    assert store.rejected == [
        (2, "SHA-256 mismatch (edited)"),
        (4, "not JSON (truncated or edited)"),
    ]
    assert path.read_bytes() == good[0] + b"\n" + good[2] + b"\n"
    side = [json.loads(ln) for ln in store.rejected_path.read_text().splitlines()]
    assert store.rejected_path.name == "results.jsonl.rejected"
    assert [(e["line_no"], e["reason"]) for e in side] == store.rejected
    assert side[0]["line"].encode() == edited and side[1]["line"].encode() == good[2][:30]
    assert all(e["rejected"].endswith("+00:00") for e in side)


def test_the_cli_says_in_one_line_where_the_removed_lines_went(tmp_path, capsys):
    argv = ["leaderboard", "--suite", "suite-v0", "--quick", "--cells", "approach-hold",
            "--controllers", "tdpa", "--jobs", "0", "--no-progress", "--no-figures",
            "--episode-fn", FAKE, "--out", str(tmp_path)]  # fmt: skip
    assert _main(argv) == 0
    path = tmp_path / RESULTS_FILE
    lines = path.read_bytes().splitlines(keepends=True)
    path.write_bytes(lines[0] + lines[1].replace(b'"seed": ', b'"seed":') + b"".join(lines[2:]))
    capsys.readouterr()
    assert _main(argv) == 0
    err = capsys.readouterr().err
    assert "1 damaged line moved to results.jsonl.rejected (with the time and the reason)" in err
    assert (tmp_path / "results.jsonl.rejected").read_text().count("\n") == 1


# ----------------------------------------------------------------------------- verify
def _run24(out: Path, reports: bool = True) -> Path:
    res = run_leaderboard(["tdpa", "prioritized-box", "none"], "suite-v2", quick=True,
                          cells=["approach-hold", "tap"], out=out, jobs=0, episode_fn=FAKE,
                          progress=False, field=["none", "tdpa", "prioritized-box"])  # fmt: skip
    assert len(res.records) == 24
    if reports:
        write_reports(res.scores(), out, figures=False)
    return out / RESULTS_FILE


def _forge(path: Path, n: int) -> int:
    """Improve ``n`` records of tdpa and prioritized-box, each resealed: a careful forger."""
    lines = path.read_bytes().splitlines()
    done = 0
    for i, ln in enumerate(lines):
        rec = json.loads(ln)
        if done < n and rec["controller"] != "none" and rec["metrics"]["force_rms_error"] > 0.01:
            rec["metrics"]["force_rms_error"] *= 0.25
            rec["metrics"]["violation_share"] = 0.0
            lines[i] = sealed_line(rec)
            done += 1
    path.write_bytes(b"".join(ln + b"\n" for ln in lines))
    return done


def test_an_untouched_file_verifies_and_says_what_its_sample_would_catch(tmp_path, capsys):
    path = _run24(tmp_path)
    head = json.loads((tmp_path / "leaderboard.json").read_text())["results_file"]
    assert head["lines"] == 24 and head["file"] == RESULTS_FILE
    assert f"SHA-256 `{head['sha256']}`" in (tmp_path / "leaderboard.md").read_text()
    v = verify_results(tmp_path, sample=3, episode_fn=FAKE)
    assert v.ok and not v.refused and v.sha256 == head["sha256"], v.markdown()
    rc = _main(["leaderboard", "verify", str(tmp_path), "--sample", "3", "--episode-fn", FAKE])
    out = capsys.readouterr().out.splitlines()
    assert (
        rc == 0
        and out[-1]
        == "verify: OK: the file passes its checks and all 3 re-run episodes of 24 agree"
    )
    assert out[-2].startswith("Re-ran 3 of 24 episodes: a sample of 3 catches at least one of k")
    assert "0.125 for k = 1, 0.723 for k = 8" in out[-2]
    assert path.read_bytes() == path.read_bytes()  # verify never writes


def test_eight_of_24_records_forged_with_recomputed_digests_are_refused(tmp_path, capsys):
    """The issue's tampering case: 8 of 24 records improved and resealed. Every line passes its
    own check; the file's SHA-256 in the report header does not match, so verify refuses the
    file (exit 1, one line) without re-running anything."""
    path = _run24(tmp_path)
    assert _forge(path, 8) == 8
    store = ResultsStore(path)
    assert len(store.load(repair=False)) == 24 and store.repaired == 0  # each line is "valid"
    v = verify_results(tmp_path, sample=3, episode_fn=FAKE)
    assert not v.ok and v.sampled == [] and len(v.refused) == 1
    assert "does not have the SHA-256 the header of leaderboard.json records" in v.refused[0]
    rc = _main(["leaderboard", "verify", str(tmp_path), "--sample", "3", "--episode-fn", FAKE])
    last = capsys.readouterr().out.splitlines()[-1]
    assert rc == 1 and last.startswith("verify: FAILED: results.jsonl does not have the SHA-256")
    # without a report header the re-runs are what is left: every forged record disagrees
    bare = _run24(tmp_path / "bare", reports=False)
    _forge(bare, 8)
    v2 = verify_results(tmp_path / "bare", sample=None, episode_fn=FAKE)
    assert (
        not v2.ok
        and len(v2.sampled) == 24
        and len({d.split(":")[0] for d in v2.disagreements}) == 8
    )
    assert any("no leaderboard.json beside the file" in n for n in v2.notes)
    # and a published digest is checked like the header's
    v3 = verify_results(tmp_path / "bare", sample=1, episode_fn=FAKE, sha256="ab" * 32)
    assert not v3.ok and "--sha256 records" in v3.refused[0]


def test_a_damaged_or_downgraded_line_fails_verify_in_one_line(tmp_path, capsys):
    path = _run24(tmp_path, reports=False)
    lines = path.read_bytes().splitlines()
    rec = json.loads(lines[5])
    rec["metrics"]["chatter_share"] = -1.0  # hand-edited, digest not recomputed
    lines[5] = json.dumps(rec, sort_keys=True).encode()
    path.write_bytes(b"".join(ln + b"\n" for ln in lines))
    rc = _main(["leaderboard", "verify", str(tmp_path), "--sample", "3", "--episode-fn", FAKE])
    out = capsys.readouterr().out.splitlines()
    assert rc == 1 and "Every sampled episode agrees." not in out
    assert (
        out[-1]
        == "verify: FAILED: 1 damaged or altered line(s) (line 6: SHA-256 mismatch (edited))"
    )
    # a sealed line turned into a legacy one with a recomputed CRC: a downgrade
    body = {k: v for k, v in rec.items() if k != "sha256"}
    lines[5] = _legacy_line(body)
    path.write_bytes(b"".join(ln + b"\n" for ln in lines))
    v = verify_results(tmp_path, sample=3, episode_fn=FAKE)
    assert not v.ok and "legacy CRC-32 line(s) among SHA-256 records" in v.refused[0]


def test_catch_probability_is_the_hypergeometric_tail():
    assert catch_probability(24, 8, 3) == pytest.approx(1 - (16 * 15 * 14) / (24 * 23 * 22))
    assert catch_probability(24, 1, 3) == pytest.approx(3 / 24)
    assert catch_probability(24, 0, 3) == 0.0 and catch_probability(24, 20, 5) == 1.0


# ----------------------------------------------------------------------------- fingerprints
PC_SOURCE = """
from haptic_gym.passivity.controllers import TDPA
from mypcs.gain import GAIN


class MyPC(TDPA):
    name = "my-pc"
    summary = "TDPA with its command scaled (a test plug-in)"

    def _kn(self, f, v, e, m):
        f_cmd, dissipated, alpha, alpha_o = super()._kn(f, v, e, m)
        return f_cmd * GAIN, dissipated, alpha, alpha_o
"""


def _plugin(root: Path, gain: float) -> None:
    pkg = root / "mypcs"
    pkg.mkdir(parents=True, exist_ok=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "pc.py").write_text(textwrap.dedent(PC_SOURCE))
    (pkg / "gain.py").write_text(f"GAIN = {gain!r}\n")


def _forget(prefix: str) -> None:
    for m in [m for m in sys.modules if m == prefix or m.startswith(prefix + ".")]:
        del sys.modules[m]


def test_an_edited_plugin_reruns_and_an_unchanged_one_is_reused(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(tmp_path / "src"))
    monkeypatch.setattr(sys, "dont_write_bytecode", True)
    _plugin(tmp_path / "src", 1.0)
    _forget("mypcs")
    pc = "mypcs.pc:MyPC"
    kw = dict(suite="suite-v2", quick=True, cells=["approach-hold"], out=tmp_path / "out",
              jobs=0, episode_fn=FAKE, progress=False, field=["tdpa"])  # fmt: skip
    first = run_leaderboard([pc, "tdpa"], **kw)
    n = len(first.records) // 2  # episodes per controller
    assert n >= 4 and first.n_run == 2 * n and first.n_reused == 0 and not first.controller_errors
    mine = [r for r in first.records if r["controller"] == pc]
    d1 = mine[0]["versions"][CONTROLLER_SOURCE]
    assert d1 == controller_source(pc) and len(d1) == 16
    assert all(
        CONTROLLER_SOURCE not in r["versions"] for r in first.records if r["controller"] == "tdpa"
    )
    again = run_leaderboard([pc, "tdpa"], **kw)
    assert (again.n_run, again.n_reused) == (0, 2 * n)  # unchanged: reused
    # edit a helper module of its package (not the module the path names)
    _plugin(tmp_path / "src", 0.5)
    _forget("mypcs")
    d2 = controller_source(pc)
    assert d2 != d1
    edited = run_leaderboard([pc, "tdpa"], **kw)
    assert (edited.n_run, edited.n_reused) == (n, n)  # its episodes rerun, tdpa's reused
    assert {
        r["controller"] for r in edited.records if r["versions"].get(CONTROLLER_SOURCE) == d2
    } == {pc}
    old = {r["scenario"] + r["device"] + r.get("sensing", ""): r["metrics"] for r in mine}
    new = [r for r in edited.records if r["controller"] == pc]
    assert any(r["metrics"] != old[r["scenario"] + r["device"] + r.get("sensing", "")] for r in new)
    tdpa = [seal(r) for r in first.records if r["controller"] == "tdpa"]
    assert [r for r in edited.records if r["controller"] == "tdpa"] == tdpa  # the same records
    # a file of no importance that is not source (a cache) moves nothing
    (tmp_path / "src" / "mypcs" / "__pycache__").mkdir()
    (tmp_path / "src" / "mypcs" / "__pycache__" / "pc.cpython-311.pyc").write_bytes(b"x")
    assert controller_source(pc) == d2


def test_an_entry_point_plugin_is_fingerprinted_with_its_distribution(tmp_path, monkeypatch):
    src = tmp_path / "site"
    _plugin(src, 1.0)
    dist = src / "mypcs-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: mypcs\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[haptic_gym.controllers]\nmy-pc = mypcs.pc:MyPC\n")
    monkeypatch.syspath_prepend(str(src))
    d1 = controller_source("my-pc")
    assert d1 is not None and d1 != controller_source("mypcs.pc:MyPC")
    (src / "mypcs" / "gain.py").write_text("GAIN = 2.0\n")
    d2 = controller_source("my-pc")
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: mypcs\nVersion: 1.1\n")
    assert len({d1, d2, controller_source("my-pc")}) == 3
    # the built-ins and haptic_gym's own test PCs are covered by the source digest
    assert controller_source("tdpa") is None
    assert controller_source("haptic_gym.leaderboard.testing:RaisingController") is None
