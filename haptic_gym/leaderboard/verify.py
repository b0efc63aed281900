"""``haptic-gym leaderboard verify DIR``: re-run a seeded random sample of a results file's
episodes and check that every metric agrees with the stored value within the suite's tolerance.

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

import math
import random
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from haptic_gym.leaderboard.episode import EpisodeFn
from haptic_gym.leaderboard.pool import iter_local
from haptic_gym.leaderboard.store import RESULTS_FILE, ResultsStore, record_key
from haptic_gym.leaderboard.suite import Suite, SuiteError, load_suite

#: Metrics that are not compared (they measure the machine, not the episode).
UNCOMPARED = frozenset({"wall_time_s"})


def agrees(a: float | None, b: float | None, tol: tuple[float, float]) -> bool:
    """Whether a stored value ``a`` and a re-run value ``b`` agree within ``tol = (abs, rel)``.

    ``None`` (a non-finite value in the results file) agrees only with ``None``.
    """
    if a is None or b is None:
        return a is None and b is None
    if not (math.isfinite(a) and math.isfinite(b)):
        return a == b
    return abs(a - b) <= tol[0] + tol[1] * max(abs(a), abs(b))


@dataclass
class Verification:
    """What ``leaderboard verify`` found.

    Attributes:
        results_path: The results file checked.
        n_records: Valid records in it.
        bad_lines: Lines that fail their CRC or are not records (tampered or truncated).
        sampled: Keys of the episodes re-run, in sample order.
        metrics: ``{metric: {"compared", "agreed", "max_diff", "abs", "rel"}}``.
        disagreements: One line per disagreeing (episode, metric or status).
        versions: ``{package: (stored, here)}`` for recorded versions that differ from these.
        machine: ``{field: (recorded, here)}`` where the records' machine (CPU, glibc, libm
            path) differs from this one (:func:`haptic_gym.provenance.machine_differences`):
            information, not a failure.
    """

    results_path: Path
    n_records: int
    bad_lines: int
    sampled: list[tuple] = field(default_factory=list)
    metrics: dict[str, dict[str, float]] = field(default_factory=dict)
    disagreements: list[str] = field(default_factory=list)
    versions: dict[str, tuple[str, str]] = field(default_factory=dict)
    machine: dict[str, tuple[str, str]] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """True when every sampled episode agrees and no line of the file is bad."""
        return bool(self.sampled) and not self.disagreements and not self.bad_lines

    def markdown(self) -> str:
        """The per-metric agreement table and the disagreements, as Markdown."""
        out = [
            f"Verified {len(self.sampled)} of {self.n_records} episodes of "
            f"`{self.results_path}` (re-run here; tolerance |a - b| <= abs + rel·max(|a|, |b|)).",
        ]
        if self.bad_lines:
            out.append(
                f"**{self.bad_lines} line(s) fail their CRC or are not records** "
                "(edited or truncated)."
            )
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
        else:
            out += ["", "Every sampled episode agrees." if self.sampled else "Nothing to verify."]
        return "\n".join(out)


def _suite_for(name: str, override: str | Suite | None) -> Suite:
    """The suite whose tolerances apply: ``override`` or the installed one the record's suite
    name starts with (``suite-v2+quick`` -> ``suite-v2``)."""
    if isinstance(override, Suite):
        return override
    return load_suite(override or name.split("+", 1)[0], check_names=False)


def _episode(rec: Mapping[str, Any]) -> dict[str, Any]:
    """What to re-run: the record's key and the physics it recorded."""
    from haptic_gym.leaderboard.suite import Episode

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
    sample: int = 10,
    seed: int = 0,
    suite: str | Suite | None = None,
    episode_fn: str | EpisodeFn | None = None,
    jobs: int = 0,
) -> Verification:
    """Re-run a seeded random sample of ``out/results.jsonl`` and compare.

    Args:
        out: A leaderboard output folder (or its ``results.jsonl``).
        sample: How many episodes to re-run (all of them if the file holds fewer).
        seed: Seed of the sample (``random.Random(seed)`` over the records sorted by key).
        suite: Suite (name, path or object) whose tolerances apply; default: the installed
            suite each record names.
        episode_fn: The episode function (see :func:`~.episode.resolve_episode_fn`); default
            the real one. A record made with another one disagrees on ``episode_fn``.
        jobs: Worker processes (0: in this process).

    Returns:
        The :class:`Verification`; ``.ok`` is the verdict.

    Raises:
        FileNotFoundError: if there is no results file.
        ValueError: for ``sample < 1``.
        SuiteError: if the suite whose tolerances apply cannot be loaded.
    """
    from haptic_gym.leaderboard.versions import package_versions
    from haptic_gym.provenance import machine_differences

    if sample < 1:
        raise ValueError(f"--sample must be >= 1 episode, got {sample}")
    path = Path(out)
    path = path if path.suffix == ".jsonl" else path / RESULTS_FILE
    if not path.is_file():
        raise FileNotFoundError(f"no results file {path}")
    store = ResultsStore(path)
    records = sorted(store.load(repair=False), key=record_key)
    res = Verification(path, len(records), store.repaired)
    picked = random.Random(seed).sample(records, min(sample, len(records)))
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


def verify_cli_run(
    out: str, sample: int, seed: int, suite: str | None, episode_fn: str | None, jobs: int
) -> tuple[int, str]:
    """The exit status and text of ``leaderboard verify`` (0 agrees, 1 disagrees, 2 no file)."""
    try:
        v = verify_results(out, sample, seed, suite, episode_fn, jobs)
    except (FileNotFoundError, SuiteError) as exc:
        return 2, f"haptic-gym leaderboard verify: {exc}"
    return (0 if v.ok else 1), v.markdown()


__all__: Sequence[str] = ["UNCOMPARED", "Verification", "agrees", "verify_results"]
