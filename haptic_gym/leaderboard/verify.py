"""``haptic-gym leaderboard verify DIR``: check a results file, then re-run a seeded random sample
of its episodes and check that every metric agrees with the stored value within the suite's
tolerance.

The file is checked first, whole: every line must pass its SHA-256 (or, in a legacy file, its
CRC-32; :func:`haptic_gym.harness.store.check_line`), and the file must have the SHA-256 that
the report header beside it (``leaderboard.json``'s ``results_file``) or ``--sha256`` names.
Per-record digests are unkeyed, so an edit that recomputes them passes the first check; the file
digest catches it, and where there is no header the re-runs can, with the probability
:func:`catch_probability` gives. A file that fails is refused without re-running anything.

Episodes are deterministic on one machine (an episode's numbers depend only on its key), but
another machine's floating point may differ in the last bits and a contact episode can grow
those; so each metric is compared with the suite's ``tolerances`` block
(:meth:`~haptic_gym.leaderboard.suite.Suite.tolerance`: ``|a - b| <= abs + rel * max(|a|,
|b|)``). A stored episode that raised must raise again; a diverged one must diverge again.

Example:
    >>> from haptic_gym.leaderboard.verify import agrees
    >>> agrees(1.0, 1.0 + 1e-12, (1e-9, 0.0)), agrees(None, None, (0.0, 0.0))
    (True, True)
"""

from __future__ import annotations

import json
import math
import random
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from haptic_gym.harness.episode import EpisodeFn
from haptic_gym.harness.pool import iter_local
from haptic_gym.harness.store import RESULTS_FILE, ResultsStore, file_digest, record_key
from haptic_gym.leaderboard.crosscheck import (
    UNCOMPARED,
    _machine,
    _machine_text,
    agrees,
    episode_moves,
    pair_key,
    read_results,
)
from haptic_gym.leaderboard.suite import Suite, SuiteError, load_suite


@dataclass
class Verification:
    """What ``leaderboard verify`` found.

    Attributes:
        results_path: The results file checked.
        n_records: Valid records in it.
        bad_lines: Lines that fail their checksum or are not records (tampered or truncated).
        sampled: Keys of the episodes re-run, in sample order.
        metrics: ``{metric: {"compared", "agreed", "max_diff", "abs", "rel"}}``.
        disagreements: One line per disagreeing (episode, metric or status).
        versions: ``{package: (stored, here)}`` for recorded versions that differ from these.
        machine: ``{field: (recorded, here)}`` where the records' machine (CPU, glibc, libm
            path) differs from this one (:func:`haptic_gym.provenance.machine_differences`):
            information, not a failure.
        refused: Why the file itself fails (bad lines, a file digest that does not match,
            legacy lines among SHA-256 ones); nothing is re-run then.
        notes: What the file check could not establish (no report header, legacy records).
        legacy: Legacy (CRC-32) records among the valid ones.
        sha256: SHA-256 of the file's bytes.
    """

    results_path: Path
    n_records: int
    bad_lines: int
    sampled: list[tuple] = field(default_factory=list)
    metrics: dict[str, dict[str, float]] = field(default_factory=dict)
    disagreements: list[str] = field(default_factory=list)
    versions: dict[str, tuple[str, str]] = field(default_factory=dict)
    machine: dict[str, tuple[str, str]] = field(default_factory=dict)
    refused: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    legacy: int = 0
    sha256: str = ""

    @property
    def ok(self) -> bool:
        """True when the file passes its checks and every sampled episode agrees."""
        return (
            bool(self.sampled) and not self.disagreements and not self.bad_lines
        ) and not self.refused

    def verdict(self) -> str:
        """One line: ``verify: OK ...`` or ``verify: FAILED ...`` with the first reason."""
        if self.refused:
            more = f" (+{len(self.refused) - 1} more)" if len(self.refused) > 1 else ""
            return f"verify: FAILED: {self.refused[0]}{more}"
        if self.disagreements:
            return (
                f"verify: FAILED: {len(self.disagreements)} disagreement(s) in "
                f"{len(self.sampled)} re-run episodes"
            )
        if not self.sampled:
            return "verify: FAILED: nothing to verify"
        return (
            f"verify: OK: the file passes its checks and all {len(self.sampled)} re-run "
            f"episodes of {self.n_records} agree"
        )

    def coverage(self) -> str:
        """What the re-run sample would catch (:func:`catch_probability`)."""
        n, s = self.n_records, len(self.sampled)
        if not n or not s:
            return f"Re-ran {s} of {n} episodes."
        k3 = max(1, n // 3)
        k95 = next((k for k in range(1, n + 1) if catch_probability(n, k, s) >= 0.95), n)
        return (
            f"Re-ran {s} of {n} episodes: a sample of {s} catches at least one of k altered "
            f"records with probability {catch_probability(n, 1, s):.3f} for k = 1, "
            f"{catch_probability(n, k3, s):.3f} for k = {k3} (a third, as issue 22's 8 of 24), "
            f"0.95 from k = {k95} (hypergeometric; an alteration within the suite's tolerance "
            "is not caught by a re-run)."
        )

    def markdown(self) -> str:
        """The file check, the per-metric agreement table and the disagreements, as Markdown;
        the last line is :meth:`verdict`."""
        out = [
            f"Verified {len(self.sampled)} of {self.n_records} episodes of "
            f"`{self.results_path}` (re-run here; tolerance |a - b| <= abs + rel·max(|a|, |b|)).",
            f"- file SHA-256 `{self.sha256}`",
        ]
        out += [f"- **refused: {r}**" for r in self.refused]
        out += [f"- note: {n}" for n in self.notes]
        for k, (old, new) in self.versions.items():
            out.append(f"- recorded {k} {old}, here {new}")
        if self.machine:
            diffs = "; ".join(f"{k} {old}, here {new}" for k, (old, new) in self.machine.items())
            out.append(f"- recorded on another machine: {diffs} (last bits may differ)")
        out += [
            "",
            "| metric | agreed | max abs diff | abs tol | rel tol |",
            "|:---|---:|---:|---:|---:|",
        ]
        for m, st in sorted(self.metrics.items()):
            out.append(
                f"| `{m}` | {int(st['agreed'])}/{int(st['compared'])} | {st['max_diff']:.3g} | "
                f"{st['abs']:.3g} | {st['rel']:.3g} |"
            )
        if self.disagreements:
            out += ["", f"**{len(self.disagreements)} disagreement(s):**"]
            out += [f"- {d}" for d in self.disagreements]
        elif self.sampled:
            out += ["", "Every sampled episode agrees."]
        out += ["", self.coverage(), self.verdict()]
        return "\n".join(out)


def catch_probability(n: int, k: int, s: int) -> float:
    """The probability that ``s`` episodes drawn without replacement from ``n`` include at least
    one of ``k`` altered ones: ``1 - C(n-k, s) / C(n, s)`` (hypergeometric).

    Example:
        >>> round(catch_probability(24, 8, 3), 3), catch_probability(24, 1, 24)
        (0.723, 1.0)
    """
    if k <= 0 or s <= 0 or n <= 0:
        return 0.0
    s, k = min(s, n), min(k, n)
    return 1.0 - math.comb(n - k, s) / math.comb(n, s)


#: The report beside a results file whose header records the file's digest.
REPORT_FILE = "leaderboard.json"


def check_file(path: Path, store: ResultsStore, res: Verification, sha256: str | None) -> None:
    """The whole-file checks of :func:`verify_results`, into ``res.refused`` and ``res.notes``."""
    res.sha256 = file_digest(path)["sha256"]
    res.legacy = store.legacy
    if store.rejected:
        shown = "; ".join(f"line {no}: {why}" for no, why in store.rejected[:3])
        more = f"; +{len(store.rejected) - 3} more" if len(store.rejected) > 3 else ""
        res.refused.append(f"{len(store.rejected)} damaged or altered line(s) ({shown}{more})")
    if store.legacy and store.legacy < res.n_records:
        res.refused.append(
            f"{store.legacy} legacy CRC-32 line(s) among SHA-256 records (a downgraded edit, or "
            "appended by an old version)"
        )
    elif store.legacy:
        res.notes.append(
            f"{store.legacy} legacy records (CRC-32, written before SHA-256 records): an edit "
            "with a recomputed CRC cannot be told from the original by the records alone"
        )
    expected: list[tuple[str, str]] = []
    if sha256:
        expected.append(("--sha256", sha256.strip().lower()))
    report = path.parent / REPORT_FILE
    if report.is_file():
        try:
            head = json.loads(report.read_text("utf-8")).get("results_file") or {}
        except (ValueError, AttributeError, UnicodeDecodeError):
            head = None
        if head is None:
            res.refused.append(f"{report} is not a readable report")
        elif head.get("file") not in (None, path.name):
            res.notes.append(f"{report} records {head.get('file')!r}, not {path.name}")
        elif head.get("sha256"):
            expected.append((f"the header of {report.name}", str(head["sha256"])))
        else:
            res.notes.append(f"{report} predates file digests (no results_file in its header)")
    elif not sha256:
        res.notes.append(
            f"no {REPORT_FILE} beside the file and no --sha256: a record edited with a "
            "recomputed SHA-256 is caught only by the re-runs"
        )
    for where, want in expected:
        if want != res.sha256:
            res.refused.append(
                f"{path.name} does not have the SHA-256 {where} records ({want[:16]}…, file "
                f"{res.sha256[:16]}…): it was changed after the report was written"
            )


def _suite_for(name: str, override: str | Suite | None) -> Suite:
    """The suite whose tolerances apply: ``override`` or the installed one the record's suite
    name starts with (``suite-v2+quick`` -> ``suite-v2``)."""
    if isinstance(override, Suite):
        return override
    return load_suite(override or name.split("+", 1)[0], check_names=False)


def _episode(rec: Mapping[str, Any]) -> dict[str, Any]:
    """What to re-run: the record's key and the physics it recorded."""
    from haptic_gym.harness.episode import Episode

    ep = Episode.from_dict(rec).to_dict()
    phys = ((rec.get("environment") or {}).get("physics") or {}) if isinstance(rec, dict) else {}
    keep = {k: phys[k] for k in ("integrator", "substeps") if k in phys}
    return ep | ({"physics": keep} if keep else {})


def _where(rec: Mapping[str, Any]) -> str:
    sens = rec.get("sensing", "ideal")
    return (
        f"{rec['controller']} {rec['scenario']}/{rec['device']}/{sens} seed {rec['seed']} "
        f"{rec['duration']:g} s"
    )


def verify_results(
    out: str | Path,
    sample: int | None = 10,
    seed: int = 0,
    suite: str | Suite | None = None,
    episode_fn: str | EpisodeFn | None = None,
    jobs: int = 0,
    sha256: str | None = None,
) -> Verification:
    """Check ``out/results.jsonl`` (:func:`check_file`), then re-run a seeded random sample of
    it and compare; a file that fails its checks is refused without re-running.

    Args:
        out: A leaderboard output folder (or its ``results.jsonl``).
        sample: How many episodes to re-run (all of them if the file holds fewer; ``None``:
            every episode).
        seed: Seed of the sample (``random.Random(seed)`` over the records sorted by key).
        suite: Suite (name, path or object) whose tolerances apply; default: the installed
            suite each record names.
        episode_fn: The episode function (see :func:`~.episode.resolve_episode_fn`); default
            the real one. A record made with another one disagrees on ``episode_fn``.
        jobs: Worker processes (0: in this process).
        sha256: The file's expected SHA-256 (e.g. published with a submission), checked as
            the report header's is.

    Returns:
        The :class:`Verification`; ``.ok`` is the verdict.

    Raises:
        FileNotFoundError: if there is no results file.
        ValueError: for ``sample < 1``.
        SuiteError: if the suite whose tolerances apply cannot be loaded.
    """
    from haptic_gym.harness.versions import package_versions
    from haptic_gym.provenance import machine_differences

    if sample is not None and sample < 1:
        raise ValueError(f"--sample must be >= 1 episode, got {sample}")
    path = Path(out)
    path = path if path.suffix == ".jsonl" else path / RESULTS_FILE
    if not path.is_file():
        raise FileNotFoundError(f"no results file {path}")
    store = ResultsStore(path)
    records = sorted(store.load(repair=False), key=record_key)
    res = Verification(path, len(records), store.repaired)
    check_file(path, store, res, sha256)
    if res.refused:
        return res
    n = len(records) if sample is None else min(sample, len(records))
    picked = random.Random(seed).sample(records, n)
    here = package_versions(episode_fn)
    for k in ("haptic_gym", "source", "mujoco", "numpy", "episode_fn"):
        stored = {str((r.get("versions") or {}).get(k)) for r in picked}
        for old in sorted(stored - {here[k]}):
            res.versions[k] = (old, here[k])
    res.machine = machine_differences(r.get("environment") for r in picked)
    suites: dict[str, Suite] = {}
    for r in picked:
        name = str(r["suite"])
        if name not in suites:
            try:
                suites[name] = _suite_for(name, suite)
            except SuiteError as exc:
                raise SuiteError(f"tolerances for {name}: {exc}") from None
    again = {record_key(r): r for r in iter_local([_episode(r) for r in picked], episode_fn, jobs)}
    for old in picked:
        key = record_key(old)
        res.sampled.append(key)
        new = again[key]
        where = _where(old)
        if bool(old.get("error")) != bool(new.get("error")) or new.get("skipped"):
            was = f"error {old['error']!r}" if old.get("error") else "ran"
            now = new.get("skipped") or new.get("error") or "ran"
            res.disagreements.append(f"{where}: stored {was}, here {now}")
            continue
        if old.get("error"):
            continue
        _compare(old, new, suites[str(old["suite"])], where, res)
    return res


def _compare(
    old: Mapping[str, Any], new: Mapping[str, Any], suite: Suite, where: str, res: Verification
) -> None:
    """Compare one episode's metrics, accumulating into ``res``."""
    a_m: Mapping[str, Any] = old.get("metrics") or {}
    b_m: Mapping[str, Any] = new.get("metrics") or {}
    for m in sorted((set(a_m) | set(b_m)) - UNCOMPARED):
        tol = suite.tolerance(m)
        st = res.metrics.setdefault(
            m, {"compared": 0, "agreed": 0, "max_diff": 0.0, "abs": tol[0], "rel": tol[1]}
        )
        st["compared"] += 1
        if m not in a_m or m not in b_m:
            res.disagreements.append(f"{where}: `{m}` only {'stored' if m in a_m else 'here'}")
            continue
        a, b = a_m[m], b_m[m]
        if isinstance(a, (int, float)) and isinstance(b, (int, float)):
            d = abs(float(a) - float(b))
            if math.isfinite(d):
                st["max_diff"] = max(st["max_diff"], d)
        if agrees(a, b, tol):
            st["agreed"] += 1
        else:
            res.disagreements.append(f"{where}: `{m}` stored {a!r}, here {b!r}")


# ----------------------------------------------------------------------------- --against
#: Two-sided level of the interval a chaotic pair's seed means are compared with.
REPRODUCE_LEVEL = 0.99


def means_agree(
    a: Sequence[float], b: Sequence[float], tol: tuple[float, float], level: float = REPRODUCE_LEVEL
) -> tuple[bool, float]:
    """Whether two seed samples of one cell metric have the same mean, within the episode
    tolerance ``tol = (abs, rel)`` or within the ``level`` Welch confidence interval of the
    difference of their means (scipy's ``ttest_ind(equal_var=False)``).

    Returns:
        ``(agree, bound)``: the verdict and the half-width it was judged against.

    Example:
        >>> means_agree([1.0, 1.2, 0.9], [1.1, 1.0, 1.3], (0.0, 0.0))[0]
        True
        >>> means_agree([1.0, 1.0], [2.0, 2.0], (1e-6, 0.0))[0]
        False
    """
    import numpy as np
    from scipy import stats

    x = np.asarray([v for v in a if v is not None and math.isfinite(v)], float)
    y = np.asarray([v for v in b if v is not None and math.isfinite(v)], float)
    if len(x) != len(a) or len(y) != len(b):  # a non-finite value matches only a non-finite one
        return len(x) == len(y) and len(x) == len(a), 0.0
    if not len(x):
        return True, 0.0
    ma, mb = float(x.mean()), float(y.mean())
    floor = tol[0] + tol[1] * max(abs(ma), abs(mb))
    bound = floor
    if len(x) >= 2 and len(y) >= 2:
        va, vb = float(x.var(ddof=1)) / len(x), float(y.var(ddof=1)) / len(y)
        se = math.sqrt(va + vb)
        if se > 0:
            den = va**2 / (len(x) - 1) + vb**2 / (len(y) - 1)
            # Welch-Satterthwaite; the pooled degrees of freedom where the squares underflow
            df = (va + vb) ** 2 / den if den > 0 else float(len(x) + len(y) - 2)
            bound = max(floor, float(stats.t.ppf(0.5 + level / 2, df)) * se)
    return abs(ma - mb) <= bound, bound


@dataclass
class Reproduction:
    """What ``leaderboard verify --against REFERENCE`` found.

    Attributes:
        reference: The reference results file.
        n_records: Valid records in it.
        bad_lines: Lines that fail their checksum or are not records.
        pairs: One ``{"controller", "cell", "mode", "seeds", "ok", "details"}`` per
            (controller, cell) re-run: ``mode`` ``"episode"`` (deterministic across libm
            paths: every episode within the suite's tolerances) or ``"distribution"`` (chaotic
            or never measured: every judged metric's seed mean within the Welch interval).
        machines: ``(reference, here)`` machine records.
        versions: ``{package: (stored, here)}`` for recorded versions that differ.
    """

    reference: Path
    n_records: int
    bad_lines: int
    pairs: list[dict[str, Any]] = field(default_factory=list)
    machines: tuple[Any, Any] = (None, None)
    versions: dict[str, tuple[str, str]] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """Every re-run pair reproduces and no line of the reference is bad."""
        return bool(self.pairs) and all(p["ok"] for p in self.pairs) and not self.bad_lines

    def markdown(self) -> str:
        """The verdict, per mode, and every pair that did not reproduce."""
        n_ep = sum(p["seeds"] for p in self.pairs)
        out = [
            f"Reproduced {len(self.pairs)} (controller, cell) pairs ({n_ep} episodes) of "
            f"`{self.reference}` ({self.n_records} records) here.",
            f"- reference made on {_machine_text(self.machines[0])}; here "
            f"{_machine_text(self.machines[1])}",
        ]
        for k, (old, new) in self.versions.items():
            out.append(f"- recorded {k} {old}, here {new}")
        if self.bad_lines:
            out.append(f"- **{self.bad_lines} line(s) of the reference fail their checksum**")
        out += ["", "| judged | pairs | reproduced |", "|---|---:|---:|"]
        for mode, what in (
            ("episode", "episode by episode (deterministic across libm paths)"),
            ("distribution", f"by seed mean ({REPRODUCE_LEVEL:.0%} Welch interval; chaotic)"),
        ):
            ps = [p for p in self.pairs if p["mode"] == mode]
            out.append(f"| {what} | {len(ps)} | {sum(p['ok'] for p in ps)} |")
        bad = [p for p in self.pairs if not p["ok"]]
        if bad:
            out += ["", f"**{len(bad)} pair(s) do not reproduce:**"]
            for p in bad:
                out.append(f"- `{p['controller']}` {p['cell']} ({p['mode']}):")
                out += [f"  - {d}" for d in p["details"]]
        else:
            out += ["", "Every re-run pair reproduces the reference."]
        return "\n".join(out)


def _judged_metrics(suite: Suite) -> list[str]:
    """What a chaotic pair is judged on: the gate's and the aggregate score's metrics."""
    from haptic_gym.leaderboard.scoring import FAILURE_SHARE, scoring_params

    p = scoring_params(suite.scoring)
    names = [g["metric"] for g in p["gate"]] + [a["metric"] for a in p["aggregate"]]
    return [m for m in dict.fromkeys(names) if m != FAILURE_SHARE]


def _gate_checks(
    recs: Sequence[Mapping[str, Any]], suite: Suite, refs: Mapping[str, Mapping[str, float]]
) -> set[str]:
    """The gate checks one pair's seeds fail (:func:`.scoring.gate_failures` on their means;
    ``refs``: the cell means of the controllers a relative check is measured against)."""
    from haptic_gym.leaderboard.scoring import FAILURE_SHARE, gate_failures, scoring_params

    gate = [g for g in scoring_params(suite.scoring)["gate"] if g["metric"] != FAILURE_SHARE]
    ok = [r for r in recs if not _failed(r)]
    means: dict[str, float] = {}
    for g in gate:
        vals = [v for v in (_val(r, g["metric"]) for r in ok) if v is not None]
        means[g["metric"]] = sum(vals) / len(vals) if vals else math.nan
    ref_cells = {c: {"cell": dict(v)} for c, v in refs.items()}
    return {f["check"] for f in gate_failures({"cell": means}, gate, ref_cells)}


def judge_pair(
    ref: Sequence[Mapping[str, Any]],
    here: Sequence[Mapping[str, Any]],
    suite: Suite,
    chaotic: bool,
    gate_refs: Mapping[str, Mapping[str, float]] | None = None,
) -> tuple[bool, list[str]]:
    """Judge one (controller, cell): ``ref`` and ``here`` hold its episodes (same seeds).

    A chaotic pair must also keep its gate verdict: every check of the suite's gate (on the
    seed means; a relative check against ``gate_refs``, the reference's cell means of the
    controller it names) fails in both or in neither. The crosscheck found no gate verdict that
    moves between libm paths, so a flipped one says the numbers were changed.

    Returns:
        ``(reproduces, details)``, one detail line per disagreement.
    """
    details: list[str] = []
    if chaotic:
        refs = dict(gate_refs or {})
        was, now = _gate_checks(ref, suite, refs), _gate_checks(here, suite, refs)
        for check in sorted(was ^ now):
            details.append(
                f"gate check `{check}`: {'fails' if check in was else 'passes'} in the reference, "
                f"{'fails' if check in now else 'passes'} here"
            )
    by_seed = {int(r["seed"]): r for r in here}
    failed_ref = sorted(int(r["seed"]) for r in ref if _failed(r))
    failed_here = sorted(s for s, r in by_seed.items() if _failed(r))
    if failed_ref != failed_here:
        details.append(f"failed or diverged seeds: reference {failed_ref}, here {failed_here}")
    if not chaotic:
        for r in ref:
            new = by_seed.get(int(r["seed"]))
            if new is None:
                details.append(f"seed {r['seed']}: not re-run")
                continue
            for m in episode_moves(r, new, suite):
                a = (r.get("metrics") or {}).get(m)
                b = (new.get("metrics") or {}).get(m)
                details.append(f"seed {r['seed']} `{m}`: reference {a!r}, here {b!r}")
        return not details, details
    ok_ref = [r for r in ref if not _failed(r)]
    ok_here = [r for r in here if not _failed(r)]
    for m in _judged_metrics(suite):
        a = [_val(r, m) for r in ok_ref]
        b = [_val(r, m) for r in ok_here]
        agree, bound = means_agree(a, b, suite.tolerance(m))
        if not agree:
            ma = sum(x for x in a if x is not None) / max(len(a), 1)
            mb = sum(x for x in b if x is not None) / max(len(b), 1)
            details.append(
                f"`{m}` seed mean: reference {ma:.6g}, here {mb:.6g} (|difference| "
                f"{abs(ma - mb):.3g} > {bound:.3g}, over {len(a)} and {len(b)} seeds)"
            )
    return not details, details


def _failed(rec: Mapping[str, Any]) -> bool:
    met = rec.get("metrics") or {}
    return bool(rec.get("error")) or bool(met.get("diverged", 0.0))


def _val(rec: Mapping[str, Any], m: str) -> float | None:
    v = (rec.get("metrics") or {}).get(m)
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None


def verify_against(
    reference: str | Path,
    sample: int | None = None,
    seed: int = 0,
    suite: str | Suite | None = None,
    episode_fn: str | EpisodeFn | None = None,
    jobs: int = 0,
    controllers: Sequence[str] | None = None,
    pairs: Sequence[tuple[str, str]] | None = None,
) -> Reproduction:
    """Re-run (controller, cell) pairs of a reference results file here and judge each one:
    episode by episode where the suite measured the pair deterministic across libm paths, by
    seed mean where it is chaotic or was never measured (:meth:`Suite.is_chaotic`).

    Args:
        reference: A results file (``.jsonl`` or ``.jsonl.gz``) or leaderboard folder.
        sample: How many pairs to re-run, a seeded random sample (``None``: every pair).
        seed: Seed of the sample.
        suite: Suite whose tolerances and chaotic pairs apply; default the installed one the
            records name.
        episode_fn: The episode function the reference was made with (default the real one).
        jobs: Worker processes (0: in this process).
        controllers: Only these controllers' pairs.
        pairs: Only these ``(controller, "scenario/device/sensing")`` pairs.

    Returns:
        The :class:`Reproduction`; ``.ok`` is the verdict.

    Raises:
        FileNotFoundError: if there is no reference file.
        ValueError: for ``sample < 1``, a reference holding several suites, or nothing to
            re-run.
        SuiteError: if the suite cannot be loaded.
    """
    from haptic_gym.harness.versions import package_versions
    from haptic_gym.provenance import environment

    if sample is not None and sample < 1:
        raise ValueError(f"--sample must be >= 1 pair, got {sample}")
    path = Path(reference)
    loaded, bad_lines = read_results(path)
    records = sorted(loaded, key=record_key)
    names = {str(r["suite"]) for r in records}
    if len(names) != 1:
        raise ValueError(f"a reference holds one suite's records, got {sorted(names) or 'none'}")
    name = names.pop()
    st = _suite_for(name, suite)
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    wanted = None if pairs is None else {tuple(p) for p in pairs}
    for r in records:
        k = pair_key(r)
        if (controllers is None or r["controller"] in controllers) and (
            wanted is None or k in wanted
        ):
            groups.setdefault(k, []).append(r)
    if not groups:
        raise ValueError(f"nothing to re-run: no pair of {controllers} in {path}")
    keys = sorted(groups)
    if sample is not None:
        keys = sorted(random.Random(seed).sample(keys, min(sample, len(keys))))
    res = Reproduction(path, len(records), bad_lines)
    here_env = environment()
    res.machines = (_machine(records), here_env.get("machine"))
    here = package_versions(episode_fn)
    for k in ("haptic_gym", "source", "mujoco", "numpy", "episode_fn"):
        for old in sorted({str((r.get("versions") or {}).get(k)) for r in records} - {here[k]}):
            res.versions[k] = (old, here[k])
    jobs_list = [_episode(r) for k in keys for r in groups[k]]
    again: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for new in iter_local(jobs_list, episode_fn, jobs):
        again.setdefault(pair_key(new), []).append(new)
    from haptic_gym.leaderboard.scoring import scoring_params

    rel = {g["relative_to"] for g in scoring_params(st.scoring)["gate"] if g.get("relative_to")}
    by_pair: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in records:
        if r["controller"] in rel:
            by_pair.setdefault(pair_key(r), []).append(r)
    for k in keys:
        chaotic = st.is_chaotic(*k)
        gate_refs = {}
        for c in rel:
            ok_r = [r for r in by_pair.get((c, k[1]), []) if not _failed(r)]
            gate_refs[c] = {
                m: sum(v for v in vals) / len(vals)
                for m in _judged_metrics(st)
                if (vals := [x for x in (_val(r, m) for r in ok_r) if x is not None])
            }
        ok, details = judge_pair(groups[k], again.get(k, []), st, chaotic, gate_refs)
        res.pairs.append(
            {
                "controller": k[0],
                "cell": k[1],
                "mode": "distribution" if chaotic else "episode",
                "seeds": len(groups[k]),
                "ok": ok,
                "details": details,
            }
        )
    return res


def verify_against_cli_run(
    reference: str,
    sample: int | None,
    seed: int,
    suite: str | None,
    episode_fn: str | None,
    jobs: int,
    controllers: Sequence[str] | None = None,
) -> tuple[int, str]:
    """The exit status and text of ``leaderboard verify --against`` (0 reproduces, 1 does not,
    2 no file or nothing to re-run)."""
    try:
        v = verify_against(reference, sample, seed, suite, episode_fn, jobs, controllers)
    except (FileNotFoundError, SuiteError, ValueError) as exc:
        return 2, f"haptic-gym leaderboard verify --against: {exc}"
    return (0 if v.ok else 1), v.markdown()


def verify_cli_run(
    out: str,
    sample: int | None,
    seed: int,
    suite: str | None,
    episode_fn: str | None,
    jobs: int,
    sha256: str | None = None,
) -> tuple[int, str]:
    """The exit status and text of ``leaderboard verify`` (0 agrees, 1 refused or disagrees,
    2 no file); the text's last line is the verdict."""
    try:
        v = verify_results(out, sample, seed, suite, episode_fn, jobs, sha256)
    except (FileNotFoundError, SuiteError) as exc:
        return 2, f"haptic-gym leaderboard verify: {exc}"
    return (0 if v.ok else 1), v.markdown()


__all__: Sequence[str] = [
    "REPRODUCE_LEVEL",
    "UNCOMPARED",
    "Reproduction",
    "Verification",
    "agrees",
    "catch_probability",
    "check_file",
    "judge_pair",
    "means_agree",
    "verify_against",
    "verify_results",
]
