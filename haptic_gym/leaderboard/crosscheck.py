"""Two runs of one suite on two libm paths (or machines): which cells are chaotic, and does
anything the ranking uses move?

glibc's libm picks CPU-specific code paths for ``sin``/``cos``/``exp``/``atan2`` when a process
starts (FMA or not); ``GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA`` makes one machine take the
other path. A (controller, cell) is **deterministic across libm paths** when every episode of it
gives the same metrics under both, within the suite's ``tolerances`` (those of ``leaderboard
verify``); otherwise it is **chaotic**: a last bit grew into a different trajectory, and only
the cell's seed mean, with its interval, is a property of the controller. :func:`compare_runs`
measures that, and says whether the two runs give the same ranking and the same gate verdict in
every cell; ``haptic-gym leaderboard crosscheck A B`` prints it (``--write-suite`` records the
chaotic pairs in the suite file, where :mod:`.verify` and the results page read them).

Example:
    >>> from haptic_gym.leaderboard.crosscheck import shift_in_halfwidths
    >>> round(shift_in_halfwidths(1.0, 0.5, 1.5, 1.2, 0.9, 1.5), 3)
    0.343
"""

from __future__ import annotations

import gzip
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from haptic_gym.harness.store import RESULTS_FILE, ResultsStore
from haptic_gym.leaderboard.suite import Suite, load_suite

#: Metrics whose cell means the crosscheck reports for chaotic pairs: what the gate and the
#: aggregate score read (suite-v2's scoring block), and the table's transparency column.
SCORED_METRICS = (
    "violation_share",
    "inversion_share",
    "energy_true_min",
    "force_rms_error",
    "chatter_share",
)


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


def load_records(path: str | Path) -> list[dict[str, Any]]:
    """The valid records of a results file (:func:`read_results` without the bad-line count)."""
    return read_results(path)[0]


def read_results(path: str | Path) -> tuple[list[dict[str, Any]], int]:
    """The valid records of a results file: a leaderboard folder, a ``.jsonl`` or a
    ``.jsonl.gz`` (the committed reference), and how many lines were left out (not records, or
    failing their checksum). The file is read once and never rewritten.

    Raises:
        FileNotFoundError: if there is no such file.
    """
    p = Path(path)
    if p.is_dir():
        p = p / RESULTS_FILE
    if not p.is_file():
        raise FileNotFoundError(f"no results file {p}")
    if p.suffix == ".gz":
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            plain = Path(tmp) / RESULTS_FILE
            plain.write_bytes(gzip.decompress(p.read_bytes()))
            store = ResultsStore(plain)
            return store.load(repair=False), store.repaired
    store = ResultsStore(p)
    return store.load(repair=False), store.repaired


def pair_key(rec: Mapping[str, Any]) -> tuple[str, str]:
    """``(controller, "scenario/device/sensing")`` of a record: the unit a verdict is about."""
    cell = f"{rec['scenario']}/{rec['device']}/{rec.get('sensing', 'ideal')}"
    return str(rec["controller"]), cell


def episode_moves(
    a: Mapping[str, Any], b: Mapping[str, Any], suite: Suite, ignore: Iterable[str] = ()
) -> list[str]:
    """The metrics on which two runs of one episode disagree beyond the suite's tolerance
    (``"error"`` if one raised and the other did not)."""
    if bool(a.get("error")) != bool(b.get("error")):
        return ["error"]
    am, bm = a.get("metrics") or {}, b.get("metrics") or {}
    skip = set(UNCOMPARED) | set(ignore)
    return [
        m
        for m in sorted((set(am) | set(bm)) - skip)
        if m not in am or m not in bm or not agrees(am[m], bm[m], suite.tolerance(m))
    ]


def shift_in_halfwidths(
    mean_a: float, low_a: float, high_a: float, mean_b: float, low_b: float, high_b: float
) -> float:
    """How far two cell means lie apart, in units of the two intervals' combined half-width
    ``sqrt(h_a² + h_b²)`` (``h`` half of ``high - low``); 0 when they are equal, ``inf`` when
    they differ and both intervals are empty."""
    d = abs(mean_a - mean_b)
    h = math.hypot(0.5 * (high_a - low_a), 0.5 * (high_b - low_b))
    if not math.isfinite(d):
        return math.nan
    if d == 0.0:
        return 0.0
    return d / h if h > 0 and math.isfinite(h) else math.inf


@dataclass
class CrossCheck:
    """What two runs of one suite showed.

    Attributes:
        suite: The suite compared.
        machines: ``(a, b)``: the recorded machine of each run (CPU, libm path), if any.
        pairs: ``{(controller, cell): {"seeds", "moved_seeds", "metrics"}}`` for every pair
            both runs hold: how many seeds moved, and on which metrics.
        shifts: ``{(controller, cell): {metric: (mean_a, mean_b, shift)}}`` for the chaotic
            pairs, ``shift`` in combined CI half-widths (:func:`shift_in_halfwidths`).
        ranking: ``(a, b)``: controllers with their rank, best first.
        gate: ``(a, b)``: the set of ``(controller, cell, check)`` gate failures.
        missing: Episodes in one run only.
    """

    suite: Suite
    machines: tuple[Any, Any]
    pairs: dict[tuple[str, str], dict[str, Any]] = field(default_factory=dict)
    shifts: dict[tuple[str, str], dict[str, tuple[float, float, float]]] = field(
        default_factory=dict
    )
    ranking: tuple[list[tuple[str, str]], list[tuple[str, str]]] = ([], [])
    gate: tuple[set[tuple[str, str, str]], set[tuple[str, str, str]]] = (set(), set())
    missing: int = 0

    @property
    def chaotic(self) -> dict[str, list[str]]:
        """``{controller: [cell, ...]}`` of the pairs where any seed moved."""
        out: dict[str, list[str]] = {}
        for (c, cell), p in sorted(self.pairs.items()):
            if p["moved_seeds"]:
                out.setdefault(c, []).append(cell)
        return out

    @property
    def same_ranking(self) -> bool:
        """Both runs rank the same controllers in the same order with the same ranks."""
        return self.ranking[0] == self.ranking[1]

    @property
    def gate_flips(self) -> set[tuple[str, str, str]]:
        """Gate failures in one run only."""
        return self.gate[0] ^ self.gate[1]

    @property
    def ok(self) -> bool:
        """Same ranking, same gate verdict in every cell, no episode missing from either."""
        return self.same_ranking and not self.gate_flips and not self.missing

    def to_json(self) -> dict[str, Any]:
        """The ``libm_chaotic`` block a suite file records (see ``--write-suite``)."""
        n_pairs = len(self.pairs)
        return {
            "note": (
                "(controller, cell) pairs whose episodes moved beyond the suite's tolerances "
                "between two runs on different libm paths (haptic-gym leaderboard crosscheck); "
                "leaderboard verify judges these by their seed means, every other pair episode "
                "by episode"
            ),
            "machines": [self.machines[0], self.machines[1]],
            "pairs_compared": n_pairs,
            "controllers": sorted({c for c, _ in self.pairs}),
            "chaotic": self.chaotic,
        }

    def markdown(self, top: int = 25) -> str:
        """The report: verdict, per-controller counts, the largest shifts, gate flips."""
        n_ch = sum(len(v) for v in self.chaotic.values())
        ma, mb = (_machine_text(m) for m in self.machines)
        out = [
            f"Crosscheck of `{self.suite.name}`: run A ({ma}) against run B ({mb}).",
            "",
            f"- {len(self.pairs)} (controller, cell) pairs compared; **{n_ch} chaotic** (an "
            "episode moved beyond the suite's verify tolerances), the others deterministic "
            "across the two libm paths.",
            f"- Ranking: {'**the same**' if self.same_ranking else '**differs**'}"
            f" (A: {_ranks(self.ranking[0])}; B: {_ranks(self.ranking[1])}).",
            f"- Gate verdicts: {len(self.gate[0])} failures in A, {len(self.gate[1])} in B, "
            f"**{len(self.gate_flips)} flipped**.",
        ]
        if self.missing:
            out.append(f"- {self.missing} episode(s) in one run only.")
        out += [
            "",
            "| controller | chaotic cells | moved episodes | worst shift (CI half-widths) |",
            "|---|---:|---:|---:|",
        ]
        ctrls = sorted({c for c, _ in self.pairs})
        for c in ctrls:
            ps = {k: v for k, v in self.pairs.items() if k[0] == c}
            chaotic = [k for k, v in ps.items() if v["moved_seeds"]]
            moved = sum(v["moved_seeds"] for v in ps.values())
            seeds = sum(v["seeds"] for v in ps.values())
            worst = max(
                (s[2] for k in chaotic for s in self.shifts.get(k, {}).values()),
                default=0.0,
            )
            out.append(f"| `{c}` | {len(chaotic)}/{len(ps)} | {moved}/{seeds} | {worst:.2f} |")
        rows = [
            (s[2], c, cell, m, s[0], s[1])
            for (c, cell), ms in self.shifts.items()
            for m, s in ms.items()
            if s[2] > 0
        ]
        rows.sort(key=lambda r: (-r[0] if math.isfinite(r[0]) else -1e300, r[1], r[2], r[3]))
        if rows:
            out += [
                "",
                f"Largest moves of a chaotic pair's cell mean ({min(top, len(rows))} of "
                f"{len(rows)}), in combined 95 % CI half-widths:",
                "",
                "| controller | cell | metric | mean A | mean B | shift |",
                "|---|---|---|---:|---:|---:|",
            ]
            out += [
                f"| `{c}` | {cell} | `{m}` | {a:.6g} | {b:.6g} | {s:.2f} |"
                for s, c, cell, m, a, b in rows[:top]
            ]
        if self.gate_flips:
            out += ["", "Gate verdicts that differ:"]
            for c, cell, check in sorted(self.gate_flips):
                run = "A" if (c, cell, check) in self.gate[0] else "B"
                out.append(f"- `{c}` {cell} {check}: fails in {run} only")
        return "\n".join(out)


def _machine_text(m: Any) -> str:
    if not isinstance(m, Mapping):
        return "machine not recorded"
    return f"{m.get('cpu', '?')}, libm {m.get('libm_path', '?')}"


def _ranks(rows: Sequence[tuple[str, str]]) -> str:
    return ", ".join(f"{r} {c}" for c, r in rows)


def _machine(records: Sequence[Mapping[str, Any]]) -> Any:
    for r in records:
        m = (r.get("environment") or {}).get("machine")
        if m:
            return dict(m)
    return None


def _ranking(scores: Any) -> list[tuple[str, str]]:
    out = []
    for r in scores.ranking:
        rank = str(r["rank"]) + ("=" if r.get("tied") else "")
        out.append((str(r["controller"]), rank))
    return out


def _gate(scores: Any, cell_ids: Mapping[str, str]) -> set[tuple[str, str, str]]:
    return {
        (str(r["controller"]), cell_ids.get(g["cell"], g["cell"]), str(g["check"]))
        for r in scores.ranking
        for g in r["gate"]
    }


def compare_runs(
    a: str | Path | Sequence[Mapping[str, Any]],
    b: str | Path | Sequence[Mapping[str, Any]],
    suite: str | Suite | None = None,
) -> CrossCheck:
    """Compare two runs of one suite, episode by episode and as scored.

    Args:
        a: Run A: a leaderboard folder, a results file, or its records.
        b: Run B, likewise (typically the same command under the other libm path).
        suite: The suite (name, path or object); default: the one the records name.

    Returns:
        The :class:`CrossCheck`.

    Raises:
        ValueError: if the runs share no episode, or name more than one suite.
    """
    from haptic_gym.harness.store import record_key
    from haptic_gym.leaderboard.scoring import score

    ra = list(a) if not isinstance(a, (str, Path)) else load_records(a)
    rb = list(b) if not isinstance(b, (str, Path)) else load_records(b)
    names = {str(r["suite"]) for r in [*ra, *rb]}
    if len(names) != 1:
        raise ValueError(f"the two runs must hold one suite's records, got {sorted(names)}")
    if suite is None or isinstance(suite, str):
        suite = load_suite(suite or names.pop().split("+", 1)[0], check_names=False)
    ia = {record_key(r): r for r in ra}
    ib = {record_key(r): r for r in rb}
    common = sorted(set(ia) & set(ib))
    if not common:
        raise ValueError("the two runs share no episode")
    res = CrossCheck(suite, (_machine(ra), _machine(rb)))
    res.missing = len(set(ia) ^ set(ib))
    for k in common:
        p = res.pairs.setdefault(pair_key(ia[k]), {"seeds": 0, "moved_seeds": 0, "metrics": []})
        moved = episode_moves(ia[k], ib[k], suite)
        p["seeds"] += 1
        if moved:
            p["moved_seeds"] += 1
            p["metrics"] = sorted(set(p["metrics"]) | set(moved))
    controllers = sorted({c for c, _ in res.pairs})
    # 'none' is the passivity gate's reference: keep it in both scorings, listed as in a run
    order = [c for c in controllers if c != "none"] + (["none"] if "none" in controllers else [])
    sa = score([ia[k] for k in common], suite, order)
    sb = score([ib[k] for k in common], suite, order)
    cell_ids = {e.label: e.cell_id for e in suite.entries}
    res.ranking = (_ranking(sa), _ranking(sb))
    res.gate = (_gate(sa, cell_ids), _gate(sb, cell_ids))
    labels = {e.cell_id: e.label for e in suite.entries}
    for (c, cell), p in res.pairs.items():
        if not p["moved_seeds"]:
            continue
        ca = sa.cells.get(c, {}).get(labels.get(cell, cell), {})
        cb = sb.cells.get(c, {}).get(labels.get(cell, cell), {})
        res.shifts[(c, cell)] = {
            m: (
                ca[m].mean,
                cb[m].mean,
                shift_in_halfwidths(ca[m].mean, ca[m].low, ca[m].high, cb[m].mean, cb[m].low,
                                    cb[m].high),
            )
            for m in SCORED_METRICS
            if m in ca and m in cb
        }  # fmt: skip
    return res


def write_suite_block(check: CrossCheck, path: str | Path) -> None:
    """Record ``check``'s chaotic pairs in the suite file at ``path`` (key ``libm_chaotic``),
    keeping the rest of the file as it is."""
    p = Path(path)
    data = json.loads(p.read_text(encoding="utf-8"))
    data["libm_chaotic"] = check.to_json()
    p.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")


__all__ = [
    "SCORED_METRICS",
    "UNCOMPARED",
    "CrossCheck",
    "agrees",
    "compare_runs",
    "episode_moves",
    "load_records",
    "pair_key",
    "read_results",
    "shift_in_halfwidths",
    "write_suite_block",
]
