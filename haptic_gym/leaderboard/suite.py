"""Versioned scenario suites: load, validate and expand into episodes.

A suite is data (``envs/<name>.json``, installed as ``haptic_gym.assets``): a name such as
``suite-v0``, an integer version, a list of entries (scenario, device setting, duration in s,
seeds), the ``--quick`` variant, and the scoring parameters (ranking tolerances, composite
scales). Changing what a suite contains, or how it is scored, means a new suite name; results
name the suite they were produced with.

Example:
    >>> from haptic_gym.leaderboard.suite import load_suite
    >>> s = load_suite("suite-v0")
    >>> s.name, len(s.entries) > 0
    ('suite-v0', True)
"""

from __future__ import annotations

import fnmatch
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

from haptic_gym.harness.episode import Episode
from haptic_gym.validation import MAX_RECORDED_SECONDS

#: The suite ``haptic-gym leaderboard`` runs unless told otherwise: suite-v3, suite-v2 with four
#: seeds a cell, so that its ranking and gate verdicts hold on both of glibc's libm paths
#: (docs/leaderboard.md, "Numbers on another machine" and "Time budget").
DEFAULT_SUITE = "suite-v3"

_ENTRY_KEYS = {"scenario", "device", "duration_s", "seeds"}
_ENTRY_OPTIONAL = {"note", "sensing"}

#: Operator step of every shipped scenario (250 Hz, the agents' cards included) (s): an
#: episode length must be a whole number of them, so ``--duration`` is checked against it.
DURATION_STEP_S = 0.004
#: Longest episode a suite or a suite variant may ask for (s): every leaderboard episode
#: records its trace, which the loop preallocates (``validation.MAX_RECORDED_SECONDS``).
MAX_DURATION_S = MAX_RECORDED_SECONDS
#: Most seeds an entry may list (``leaderboard --seeds`` has the same cap).
MAX_SEEDS = 1000
#: Most entries a suite file may list, and most cells (entries × sensing presets) it may expand
#: to (suite-v2 has 22 entries, 44 cells).
MAX_ENTRIES = 500
MAX_CELLS = 500
#: Most episodes a suite may plan per controller (cells × seeds).
MAX_EPISODES = 100_000
#: Most bootstrap resamples ``scoring.n_resamples`` may ask for: the bootstrap holds
#: ``n_resamples × seeds`` floats at once (800 MB at this cap with 1000 seeds).
MAX_RESAMPLES = 100_000
#: Largest ``--refine`` factor (RK4×8 per tick is about 8× the default's cost).
MAX_REFINE = 8

#: Verification tolerance of a metric the suite names no tolerance for: ``|a - b| <= abs +
#: rel * max(|a|, |b|)``.
DEFAULT_TOLERANCE = {"abs": 1e-9, "rel": 1e-6}


class SuiteError(ValueError):
    """A suite file that cannot be used: missing, malformed or naming unknown things."""


@dataclass(frozen=True)
class SuiteEntry:
    """One (scenario, device setting) cell of a suite.

    Attributes:
        scenario: Scenario name (:func:`haptic_gym.scenarios.scenario_names`).
        device: Device setting (:data:`haptic_gym.device.settings.DEVICE_SETTINGS`).
        duration: Episode length (s).
        seeds: Episode seeds, one episode per seed.
        sensing: The device's sensing preset (``haptic_gym.device.options.PRESETS``).
    """

    scenario: str
    device: str
    duration: float
    seeds: tuple[int, ...]
    sensing: str = "ideal"

    @property
    def label(self) -> str:
        """``scenario/device`` (ideal sensing) or ``scenario/device/sensing``: the cell's name
        in reports."""
        base = f"{self.scenario}/{self.device}"
        return base if self.sensing == "ideal" else f"{base}/{self.sensing}"

    @property
    def cell_id(self) -> str:
        """``scenario/device/sensing``, always with the sensing (what ``--cells`` matches)."""
        return f"{self.scenario}/{self.device}/{self.sensing}"

    def matches(self, pattern: str) -> bool:
        """Whether a ``--cells`` pattern selects this cell.

        A pattern without ``/`` is a name or glob matched against the scenario, the device
        setting and the sensing preset (any of them); one with ``/`` is matched against
        ``scenario/device/sensing``, missing trailing parts meaning ``*``
        (``approach-hold/equal`` selects both sensings).
        """
        if "/" not in pattern:
            return any(
                fnmatch.fnmatchcase(x, pattern) for x in (self.scenario, self.device, self.sensing)
            )
        parts = pattern.split("/")
        parts += ["*"] * (3 - len(parts))
        return fnmatch.fnmatchcase(self.cell_id, "/".join(parts))


@dataclass(frozen=True)
class Suite:
    """A versioned scenario suite.

    Attributes:
        name: Suite name, e.g. ``suite-v0`` (plus ``+quick`` / ``+seedsN`` / ``+<D>s`` /
            ``+cells`` / ``+<sensing>`` for variants).
        version: Integer suite version.
        description: What it measures.
        entries: The cells (scenario, device setting, sensing) with their durations and seeds.
        scoring: Ranking and composite-score parameters (see :mod:`.scoring`).
        quick: The ``--quick`` variant's ``duration_s`` and ``seeds``.
        source: Where the suite was loaded from.
        physics: ``integrator`` and ``substeps`` every episode runs with (empty: the env's
            defaults, which suites before v2 relied on).
        tolerances: Per-metric ``{"abs", "rel"}`` agreement tolerances for ``leaderboard
            verify`` (``"default"`` for the metrics not named); see :meth:`tolerance`.
        records_as: The suite name results are stored under (:attr:`record_name`); a variant
            keeps its suite's, so every variant reuses the episodes any other one ran.
        libm_chaotic: What ``haptic-gym leaderboard crosscheck --write-suite`` measured: the
            (controller, cell) pairs whose episodes move between libm paths (``"chaotic"``:
            ``{controller: [cell_id, ...]}``) among the controllers compared; empty if never
            measured. See :meth:`is_chaotic`.
    """

    name: str
    version: int
    description: str
    entries: tuple[SuiteEntry, ...]
    scoring: Mapping[str, Any] = field(default_factory=dict)
    quick: Mapping[str, Any] = field(default_factory=dict)
    source: str = ""
    physics: Mapping[str, Any] = field(default_factory=dict)
    tolerances: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    records_as: str = ""
    libm_chaotic: Mapping[str, Any] = field(default_factory=dict)

    @property
    def record_name(self) -> str:
        """The suite name in every record's key: the suite's own name, without the variant
        suffixes (an episode's numbers depend only on its controller, cell, seed, duration and
        sensing, all in the key)."""
        return self.records_as or self.name

    @property
    def sensings(self) -> tuple[str, ...]:
        """The sensing presets of the cells, in suite order, each once."""
        return tuple(dict.fromkeys(e.sensing for e in self.entries))

    @property
    def sensing(self) -> str:
        """The sensing presets as one string (``"ideal"``, ``"ideal, realistic"``)."""
        return ", ".join(self.sensings) or "ideal"

    def episodes(self, controllers: Iterable[str]) -> list[Episode]:
        """Every (controller, entry, seed) episode, controllers outermost, in suite order,
        named :attr:`record_name`."""
        return [
            Episode(self.record_name, c, e.scenario, e.device, s, e.duration, e.sensing)
            for c in controllers
            for e in self.entries
            for s in e.seeds
        ]

    def tolerance(self, metric: str) -> tuple[float, float]:
        """``(abs, rel)`` tolerance of ``metric`` for :mod:`.verify`: two values agree when
        ``|a - b| <= abs + rel * max(|a|, |b|)`` (in the metric's unit)."""
        t = self.tolerances.get(metric) or self.tolerances.get("default") or DEFAULT_TOLERANCE
        return float(t["abs"]), float(t["rel"])

    def is_chaotic(self, controller: str, cell_id: str) -> bool:
        """Whether a (controller, ``scenario/device/sensing``) pair is judged by its seed mean
        rather than episode by episode: it was measured chaotic across libm paths, or it was
        never measured (a controller the crosscheck did not run, such as a plug-in)."""
        block = self.libm_chaotic or {}
        chaotic = block.get("chaotic") or {}
        measured = set(block.get("controllers") or chaotic)
        if controller not in measured:
            return True
        return cell_id in chaotic.get(controller, ())

    @property
    def n_seeds(self) -> int:
        """The largest number of seeds of any entry."""
        return max(len(e.seeds) for e in self.entries)

    def _variant(self, suffix: str, entries: tuple[SuiteEntry, ...]) -> Suite:
        """This suite named ``<name>+<suffix>`` with ``entries``, its records still stored
        under :attr:`record_name`."""
        return replace(
            self, name=f"{self.name}+{suffix}", records_as=self.record_name, entries=entries
        )

    def with_seeds(self, n: int) -> Suite:
        """This suite with ``n`` seeds per entry: the first ``n`` of each entry's seeds, extended
        by consecutive integers after the entry's largest seed when ``n`` is larger.

        The result is named ``<name>+seeds<n>`` unless ``n`` equals every entry's seed count.

        Raises:
            ValueError: for ``n < 1``.
        """
        if n < 1:
            raise ValueError(f"need at least one seed, got {n}")
        if all(len(e.seeds) == n for e in self.entries):
            return self
        entries = []
        for e in self.entries:
            seeds = list(e.seeds[:n])
            nxt = max(e.seeds) + 1
            while len(seeds) < n:
                seeds.append(nxt)
                nxt += 1
            entries.append(replace(e, seeds=tuple(seeds)))
        return self._variant(f"seeds{n}", tuple(entries))

    def with_agents(self, cards: Sequence[str], seeds: Sequence[int] | None = None) -> Suite:
        """This suite with a cell ``agent:<card>`` for each trained operator's card file, on
        the card's motor preset and episode length, under each of the suite's sensing presets,
        named ``<name>+agents`` (records still stored under :attr:`record_name`).

        Args:
            cards: Paths of agent cards (``<name>.json`` with its ``.pth`` beside it: the safe
                format ``haptic-gym stress`` and ``train-operator`` write).
            seeds: Seeds of the new cells (default: the suite's first entry's).

        Raises:
            ValueError: for no card, a missing or invalid card (named), or a card already a
                cell of the suite.
        """
        from haptic_gym.scenarios import AGENT_PREFIX, get_scenario

        if not cards:
            raise ValueError("--agents needs at least one agent card file, got none")
        use = tuple(int(x) for x in (seeds if seeds is not None else self.entries[0].seeds))
        have = {e.cell_id for e in self.entries}
        new = []
        for card in cards:
            name = AGENT_PREFIX + str(card)
            if not str(card).endswith(".json"):
                raise ValueError(f"--agents takes agent card files (.json), got {card!r}")
            sc = get_scenario(name)  # refuses a missing or bad card, naming it
            for sn in self.sensings:
                cell = SuiteEntry(name, sc.device, sc.duration, use, sn)
                if cell.cell_id in have:
                    raise ValueError(f"--agents: {card!r} is already a cell of {self.name}")
                have.add(cell.cell_id)
                new.append(cell)
        return self._variant("agents", (*self.entries, *new))

    def with_duration(self, seconds: float) -> Suite:
        """This suite with every episode ``seconds`` long, named ``<name>+<seconds>s`` (the
        suite itself when every entry already has that length).

        Raises:
            ValueError: for a duration that is not a number in (0, :data:`MAX_DURATION_S`] s,
                or not a whole number of :data:`DURATION_STEP_S` operator steps.
        """
        if not (isinstance(seconds, (int, float)) and math.isfinite(seconds) and seconds > 0):
            raise ValueError(f"duration must be a finite number of seconds > 0, got {seconds!r}")
        if seconds > MAX_DURATION_S:
            raise ValueError(f"duration must be <= {MAX_DURATION_S:g} s, got {seconds!r} s")
        steps = seconds / DURATION_STEP_S
        if steps < 1 or abs(steps - round(steps)) > 1e-6:
            raise ValueError(
                f"duration must be a whole number of {DURATION_STEP_S * 1e3:g} ms operator "
                f"steps (e.g. 0.5, 1, 2 s), got {seconds!r} s"
            )
        if all(e.duration == float(seconds) for e in self.entries):
            return self
        entries = tuple(replace(e, duration=float(seconds)) for e in self.entries)
        return self._variant(f"{seconds:g}s", entries)

    def with_refinement(self, factor: int) -> Suite:
        """This suite on its physics refined ``factor``× (``substeps`` × ``factor`` per 0.2 ms
        tick, same integrator): the check that a published number holds when the physics is
        refined (``docs/env.md``, "Converged physics"). Named ``<name>+refine<factor>`` and, unlike
        the other variants, stored under its own name (a refined episode is another episode).

        Raises:
            ValueError: for a factor that is not an integer in 1..:data:`MAX_REFINE`.
        """
        if isinstance(factor, bool) or not isinstance(factor, int) or not 1 <= factor <= MAX_REFINE:
            raise ValueError(f"refine must be an integer from 1 to {MAX_REFINE}, got {factor!r}")
        if factor == 1:
            return self
        from haptic_gym.loop import DEFAULT_INTEGRATOR, DEFAULT_SUBSTEPS

        phys = dict(self.physics)
        phys.setdefault("integrator", DEFAULT_INTEGRATOR)
        phys["substeps"] = int(phys.get("substeps", DEFAULT_SUBSTEPS)) * factor
        suffix = f"refine{factor}"
        return replace(
            self,
            name=f"{self.name}+{suffix}",
            records_as=f"{self.record_name}+{suffix}",
            physics=phys,
        )

    def with_cells(self, patterns: Sequence[str]) -> Suite:
        """The cells that any of ``patterns`` selects (:meth:`SuiteEntry.matches`), named
        ``<name>+cells`` (the suite itself when every cell is selected).

        Raises:
            ValueError: for an empty pattern list, or when no cell matches (listing the cells).
        """
        pats = [p.strip() for p in patterns if p.strip()]
        if not pats:
            raise ValueError("--cells needs at least one name or glob, got none")
        keep = tuple(e for e in self.entries if any(e.matches(p) for p in pats))
        if not keep:
            raise ValueError(
                f"--cells {','.join(pats)!r} selects no cell of {self.name}; its cells: "
                + ", ".join(e.cell_id for e in self.entries)
            )
        if len(keep) == len(self.entries):
            return self
        return self._variant("cells", keep)

    def with_sensing(self, sensing: str) -> Suite:
        """This suite under the sensing preset ``sensing``, named ``<name>+<sensing>`` (the
        suite itself when every cell already has it).

        A suite with one preset (suite-v0, v1) gets every cell switched to ``sensing``; a suite
        with sensing as an axis (suite-v2) keeps the cells that have it.

        Raises:
            ValueError: for an unknown preset (listing the known ones), or one that a suite
                with a sensing axis does not hold.
        """
        from haptic_gym.device.options import PRESETS

        if sensing not in PRESETS:
            raise ValueError(
                f"unknown sensing preset {sensing!r}; known presets: {', '.join(PRESETS)}"
            )
        if self.sensings == (sensing,):
            return self
        if len(self.sensings) > 1:
            if sensing not in self.sensings:
                raise ValueError(
                    f"{self.name} has no {sensing!r} cells; its presets: {self.sensing}"
                )
            keep = tuple(e for e in self.entries if e.sensing == sensing)
        else:
            keep = tuple(replace(e, sensing=sensing) for e in self.entries)
        return self._variant(sensing, keep)

    def without(self, labels: Iterable[str]) -> Suite:
        """This suite without the cells labelled ``labels`` (same name: the cells left are
        the same episodes)."""
        drop = set(labels)
        return replace(self, entries=tuple(e for e in self.entries if e.label not in drop))

    def quick_variant(self) -> Suite:
        """The ``--quick`` smoke-test variant, named ``<name>+quick``.

        Every entry is shortened to ``quick.duration_s`` (if shorter) and keeps the first
        ``len(quick.seeds)`` seeds. Its numbers are not comparable with the full suite's.
        """
        dur = float(self.quick.get("duration_s", 0.5))
        n = len(self.quick.get("seeds", [0]))
        entries = tuple(
            replace(e, duration=min(e.duration, dur), seeds=e.seeds[:n]) for e in self.entries
        )
        return self._variant("quick", entries)

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form, as stored in reports (each entry with its ``label``)."""
        return {
            "suite": self.name,
            "records_as": self.record_name,
            "version": self.version,
            "description": self.description,
            "sensing": self.sensing,
            "physics": dict(self.physics),
            "entries": [
                {
                    "scenario": e.scenario,
                    "device": e.device,
                    "sensing": e.sensing,
                    "label": e.label,
                    "duration_s": e.duration,
                    "seeds": list(e.seeds),
                }
                for e in self.entries
            ],
            "scoring": dict(self.scoring),
            "quick": dict(self.quick),
            "tolerances": {k: dict(v) for k, v in self.tolerances.items()},
            "libm_chaotic": dict(self.libm_chaotic),
        }


def _known_names() -> tuple[Sequence[str], Sequence[str]]:
    """Scenario and device-setting names (:func:`haptic_gym.scenarios.scenario_names`,
    :data:`haptic_gym.device.settings.DEVICE_SETTINGS`)."""
    from haptic_gym.device.settings import DEVICE_SETTINGS
    from haptic_gym.scenarios import scenario_names

    return scenario_names(), list(DEVICE_SETTINGS)


def validate_suite(
    data: Mapping[str, Any],
    scenarios: Sequence[str] | None = None,
    devices: Sequence[str] | None = None,
    source: str = "<dict>",
    check_names: bool = True,
) -> Suite:
    """Check a suite's data and build the :class:`Suite`.

    Args:
        data: The parsed JSON.
        scenarios: Known scenario names; taken from :mod:`haptic_gym.scenarios` when omitted.
        devices: Known device settings, likewise.
        source: Where the data came from, for error messages.
        check_names: Refuse unknown scenario and device names (the runner passes ``False``
            and reports such entries as broken instead of refusing the whole suite).

    Raises:
        SuiteError: naming the first problem found.
    """

    def bad(msg: str) -> SuiteError:
        return SuiteError(f"{source}: {msg}")

    if not isinstance(data, Mapping):
        raise bad(f"a suite must be a JSON object, got {type(data).__name__}")
    name = data.get("suite")
    if not isinstance(name, str) or not name or "+" in name:
        raise bad(f"'suite' must be a non-empty name without '+', got {name!r}")
    version = data.get("version")
    if not isinstance(version, int) or isinstance(version, bool) or version < 0:
        raise bad(f"'version' must be a non-negative integer, got {version!r}")
    raw = data.get("entries")
    if not isinstance(raw, list) or not raw:
        raise bad("'entries' must be a non-empty list")
    if len(raw) > MAX_ENTRIES:
        raise bad(f"'entries' must list at most {MAX_ENTRIES} entries, got {len(raw)}")
    if check_names and scenarios is None and devices is None:
        scenarios, devices = _known_names()
    axis = _sensing_list(data.get("sensing", ["ideal"]), "'sensing'", bad)
    entries: list[SuiteEntry] = []
    seen: set[tuple[str, str, str]] = set()
    for i, e in enumerate(raw):
        where = f"entries[{i}]"
        if not isinstance(e, Mapping):
            raise bad(f"{where} must be an object")
        missing = _ENTRY_KEYS - set(e)
        extra = set(e) - _ENTRY_KEYS - _ENTRY_OPTIONAL
        if missing or extra:
            raise bad(f"{where}: missing keys {sorted(missing)}, unknown keys {sorted(extra)}")
        sc, dev, dur, seeds = e["scenario"], e["device"], e["duration_s"], e["seeds"]
        if not isinstance(sc, str) or not isinstance(dev, str):
            raise bad(f"{where}: scenario and device must be strings")
        if check_names and scenarios is not None and sc not in scenarios:
            from haptic_gym.scenarios import agent_file, get_scenario

            if agent_file(sc) is None:
                raise bad(f"{where}: unknown scenario {sc!r}; known: {', '.join(scenarios)}")
            try:  # a trained operator's card file: it must be there and be a valid card
                get_scenario(sc)
            except ValueError as exc:
                raise bad(f"{where}: {exc}") from None
        if check_names and devices is not None and dev not in devices:
            raise bad(f"{where}: unknown device setting {dev!r}; known: {', '.join(devices)}")
        if isinstance(dur, bool) or not isinstance(dur, (int, float)) or not math.isfinite(dur):
            raise bad(f"{where}: duration_s must be a finite number of seconds, got {dur!r}")
        if not 0 < dur <= MAX_DURATION_S:
            raise bad(
                f"{where}: duration_s must be > 0 and <= {MAX_DURATION_S:g} s (the trace is "
                f"preallocated), got {dur!r}"
            )
        if isinstance(seeds, list) and len(seeds) > MAX_SEEDS:
            raise bad(f"{where}: seeds must list at most {MAX_SEEDS} seeds, got {len(seeds)}")
        if (
            not isinstance(seeds, list)
            or not seeds
            or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds)
            or len(set(seeds)) != len(seeds)
        ):
            raise bad(f"{where}: seeds must be a non-empty list of distinct ints >= 0")
        sens = _sensing_list(e["sensing"], f"{where}: sensing", bad) if "sensing" in e else axis
        for sn in sens:
            if (sc, dev, sn) in seen:
                raise bad(f"{where}: duplicate entry {sc}/{dev}/{sn}")
            seen.add((sc, dev, sn))
            entries.append(SuiteEntry(sc, dev, float(dur), tuple(seeds), sn))
        if len(entries) > MAX_CELLS:
            raise bad(f"the entries expand to more than {MAX_CELLS} cells (entries × sensing)")
    n_eps = sum(len(x.seeds) for x in entries)
    if n_eps > MAX_EPISODES:
        raise bad(
            f"the suite plans {n_eps} episodes per controller (cells × seeds), at most "
            f"{MAX_EPISODES}"
        )
    # the sensing axis is the outer loop: every ideal cell, then every realistic one
    order = {sn: i for i, sn in enumerate(dict.fromkeys([*axis, *(x.sensing for x in entries)]))}
    entries.sort(key=lambda x: order[x.sensing])
    physics = _physics(data.get("physics", {}), bad)
    tolerances = _tolerances(data.get("tolerances", {}), bad)
    scoring = data.get("scoring", {})
    if not isinstance(scoring, Mapping):
        raise bad("'scoring' must be an object")
    from haptic_gym.leaderboard.scoring import check_scoring

    try:
        check_scoring(scoring)
    except ValueError as exc:
        raise bad(f"scoring: {exc}") from None
    _check_scoring_limits(scoring, bad)
    quick = data.get("quick", {"duration_s": 0.5, "seeds": [0]})
    if not isinstance(quick, Mapping):
        raise bad("'quick' must be an object")
    chaotic = data.get("libm_chaotic", {})
    if not isinstance(chaotic, Mapping) or not isinstance(chaotic.get("chaotic", {}), Mapping):
        raise bad("'libm_chaotic' must be an object with a 'chaotic' object {controller: [cell]}")
    for c, cells_ in (chaotic.get("chaotic") or {}).items():
        if not isinstance(cells_, list) or not all(isinstance(x, str) for x in cells_):
            raise bad(f"libm_chaotic.chaotic[{c!r}] must be a list of scenario/device/sensing")
    return Suite(
        name=name,
        version=version,
        description=str(data.get("description", "")),
        entries=tuple(entries),
        scoring=dict(scoring),
        quick=dict(quick),
        source=source,
        physics=physics,
        tolerances=tolerances,
        libm_chaotic=dict(chaotic),
    )


def known_metrics() -> tuple[str, ...]:
    """The metric names a suite's scoring may name: an episode's metrics
    (:data:`haptic_gym.metrics.METRIC_NAMES`, :data:`~haptic_gym.metrics.EPISODE_FIELDS`) and
    the scoring's ``failure_share``."""
    from haptic_gym.leaderboard.scoring import FAILURE_SHARE
    from haptic_gym.metrics import EPISODE_FIELDS, METRIC_NAMES

    return (FAILURE_SHARE, *METRIC_NAMES, *EPISODE_FIELDS)


def _check_scoring_limits(scoring: Mapping[str, Any], bad: Any) -> None:
    """What :func:`~haptic_gym.leaderboard.scoring.check_scoring` leaves open: the size of the
    bootstrap and the metric names (``gate``, ``aggregate``, ``ranking``, ``composite``)."""
    nr = scoring.get("n_resamples", 9999)
    if isinstance(nr, (int, float)) and not isinstance(nr, bool) and nr > MAX_RESAMPLES:
        raise bad(f"scoring: n_resamples must be an int in [100, {MAX_RESAMPLES}], got {nr!r}")
    known = known_metrics()
    for block in ("gate", "aggregate", "ranking"):
        items = scoring.get(block, [])
        for i, g in enumerate(items if isinstance(items, list) else []):
            m = g.get("metric") if isinstance(g, Mapping) else None
            if isinstance(m, str) and m not in known:
                raise bad(
                    f"scoring: {block}[{i}].metric: unknown metric {m!r}; known: "
                    + ", ".join(known)
                )
    comp = scoring.get("composite", {})
    for m in comp if isinstance(comp, Mapping) else ():
        if m not in known:
            raise bad(f"scoring: composite: unknown metric {m!r}; known: " + ", ".join(known))


def _sensing_list(x: Any, where: str, bad: Any) -> list[str]:
    """A sensing preset or list of presets, checked against ``PRESETS``."""
    from haptic_gym.device.options import PRESETS

    items = [x] if isinstance(x, str) else x
    ok = isinstance(items, list) and items and all(isinstance(i, str) for i in items)
    if not ok or len(set(items)) != len(items):
        raise bad(f"{where} must be a preset name or a list of distinct ones, got {x!r}")
    for sn in items:
        if sn not in PRESETS:
            raise bad(f"{where}: unknown sensing preset {sn!r}; known: {', '.join(PRESETS)}")
    return list(items)


def _physics(x: Any, bad: Any) -> dict[str, Any]:
    """The suite's ``physics`` block: ``integrator`` (a MuJoCo integrator name) and
    ``substeps`` (int >= 1) per 0.2 ms tick; both optional."""
    if not isinstance(x, Mapping) or set(x) - {"integrator", "substeps", "note"}:
        raise bad(f"'physics' must be an object with integrator and substeps, got {x!r}")
    out: dict[str, Any] = {}
    if "integrator" in x:
        from haptic_gym.device.model import INTEGRATORS

        if not isinstance(x["integrator"], str) or x["integrator"] not in INTEGRATORS:
            raise bad(
                f"physics.integrator must be one of {', '.join(INTEGRATORS)}, "
                f"got {x['integrator']!r}"
            )
        out["integrator"] = x["integrator"]
    if "substeps" in x:
        n = x["substeps"]
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise bad(f"physics.substeps must be an integer >= 1, got {n!r}")
        out["substeps"] = n
    return out


def _tolerances(x: Any, bad: Any) -> dict[str, dict[str, float]]:
    """The suite's ``tolerances`` block: ``{metric or "default": {"abs": a, "rel": r}}`` with
    finite ``a, r >= 0`` (``a`` in the metric's unit, ``r`` a fraction)."""
    if not isinstance(x, Mapping):
        raise bad(f"'tolerances' must be an object, got {type(x).__name__}")
    out: dict[str, dict[str, float]] = {}
    for m, t in x.items():
        if m == "note":
            continue
        ok = isinstance(t, Mapping) and set(t) == {"abs", "rel"}
        ok = ok and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= 0
            for v in t.values()
        )
        if not ok:
            raise bad(f"tolerances.{m} must be {{'abs': a, 'rel': r}} with a, r >= 0, got {t!r}")
        out[str(m)] = {"abs": float(t["abs"]), "rel": float(t["rel"])}
    return out


def suite_path(name: str) -> Path:
    """The file behind a suite name (``envs/<name>.json`` in the installed assets) or path.

    Raises:
        SuiteError: if there is no such suite.
    """
    p = Path(name)
    if name.endswith(".json") or p.exists():
        if not p.is_file():
            raise SuiteError(f"no suite file {name!r}")
        return p
    res = resources.files("haptic_gym.assets") / f"{name}.json"
    if not res.is_file():
        avail = list_suites()
        raise SuiteError(f"unknown suite {name!r}; available: {', '.join(avail) or 'none'}")
    return Path(str(res))


def list_suites() -> list[str]:
    """Names of the installed suites (``suite-*.json`` in ``haptic_gym.assets``), sorted."""
    return sorted(
        f.name[: -len(".json")]
        for f in resources.files("haptic_gym.assets").iterdir()
        if f.name.startswith("suite-") and f.name.endswith(".json")
    )


def load_suite(name: str = DEFAULT_SUITE, check_names: bool = True) -> Suite:
    """Load and validate a suite by name (``suite-v0``) or by path to a ``.json`` file.

    Args:
        name: Suite name or path.
        check_names: See :func:`validate_suite`.

    Raises:
        SuiteError: if the suite is missing, not JSON, or fails :func:`validate_suite`.
    """
    path = suite_path(name)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise SuiteError(f"{path}: not valid JSON: {exc}") from None
    suite = validate_suite(data, source=str(path), check_names=check_names)
    if path.suffix == ".json" and path.stem.startswith("suite-") and path.stem != suite.name:
        raise SuiteError(f"{path}: file name does not match suite name {suite.name!r}")
    return suite
