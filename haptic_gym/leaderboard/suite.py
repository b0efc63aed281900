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

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

#: The suite ``haptic-gym leaderboard`` runs unless told otherwise.
DEFAULT_SUITE = "suite-v0"

_ENTRY_KEYS = {"scenario", "device", "duration_s", "seeds"}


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
    """

    scenario: str
    device: str
    duration: float
    seeds: tuple[int, ...]

    @property
    def label(self) -> str:
        """``scenario/device``, the column name reports use."""
        return f"{self.scenario}/{self.device}"


@dataclass(frozen=True, order=True)
class Episode:
    """One episode to run: everything that determines its numbers.

    Attributes:
        suite: Suite name (with a ``+quick`` or ``+seedsN`` suffix for variants).
        controller: Registry name or ``"package.module:Class"``.
        scenario: Scenario name.
        device: Device setting.
        seed: Episode seed.
        duration: Episode length (s).
        sensing: Sensing preset of the device (``haptic_gym.device.options.PRESETS``); a suite
            with another preset than ``ideal`` carries it in its name (``+realistic``), so the
            results-file key stays the six fields above.
    """

    suite: str
    controller: str
    scenario: str
    device: str
    seed: int
    duration: float
    sensing: str = "ideal"

    def key(self) -> tuple[str, str, str, str, int, float]:
        """The results-file key: ``(suite, controller, scenario, device, seed, duration)``."""
        return (self.suite, self.controller, self.scenario, self.device, self.seed, self.duration)

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form (the key fields of a results record, and ``sensing`` unless ideal)."""
        out: dict[str, Any] = {
            "suite": self.suite,
            "controller": self.controller,
            "scenario": self.scenario,
            "device": self.device,
            "seed": self.seed,
            "duration": self.duration,
        }
        if self.sensing != "ideal":
            out["sensing"] = self.sensing
        return out

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Episode:
        """Inverse of :meth:`to_dict`.

        Raises:
            KeyError, TypeError, ValueError: for a record without the key fields.
        """
        return cls(
            suite=str(d["suite"]),
            controller=str(d["controller"]),
            scenario=str(d["scenario"]),
            device=str(d["device"]),
            seed=int(d["seed"]),
            duration=float(d["duration"]),
            sensing=str(d.get("sensing", "ideal")),
        )


@dataclass(frozen=True)
class Suite:
    """A versioned scenario suite.

    Attributes:
        name: Suite name, e.g. ``suite-v0`` (plus ``+quick`` / ``+seedsN`` for variants).
        version: Integer suite version.
        description: What it measures.
        entries: The (scenario, device) cells with their durations and seeds.
        scoring: Ranking and composite-score parameters (see :mod:`.scoring`).
        quick: The ``--quick`` variant's ``duration_s`` and ``seeds``.
        source: Where the suite was loaded from.
        sensing: The device's sensing preset in every episode (``ideal`` unless the suite was
            made with :meth:`with_sensing`).
    """

    name: str
    version: int
    description: str
    entries: tuple[SuiteEntry, ...]
    scoring: Mapping[str, Any] = field(default_factory=dict)
    quick: Mapping[str, Any] = field(default_factory=dict)
    source: str = ""
    sensing: str = "ideal"

    def episodes(self, controllers: Iterable[str]) -> list[Episode]:
        """Every (controller, entry, seed) episode, controllers outermost, in suite order."""
        return [
            Episode(self.name, c, e.scenario, e.device, s, e.duration, self.sensing)
            for c in controllers
            for e in self.entries
            for s in e.seeds
        ]

    @property
    def n_seeds(self) -> int:
        """The largest number of seeds of any entry."""
        return max(len(e.seeds) for e in self.entries)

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
        return replace(self, name=f"{self.name}+seeds{n}", entries=tuple(entries))

    def with_sensing(self, sensing: str) -> Suite:
        """This suite with the device's sensing preset ``sensing``, named ``<name>+<sensing>``
        (the suite itself for ``ideal``).

        Raises:
            ValueError: for an unknown preset (listing the known ones).
        """
        from haptic_gym.device.options import PRESETS

        if sensing not in PRESETS:
            raise ValueError(
                f"unknown sensing preset {sensing!r}; known presets: {', '.join(PRESETS)}"
            )
        if sensing == self.sensing:
            return self
        return replace(self, name=f"{self.name}+{sensing}", sensing=sensing)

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
        return replace(self, name=f"{self.name}+quick", entries=entries)

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form, as stored in reports."""
        return {
            "suite": self.name,
            "version": self.version,
            "description": self.description,
            "sensing": self.sensing,
            "entries": [
                {
                    "scenario": e.scenario,
                    "device": e.device,
                    "duration_s": e.duration,
                    "seeds": list(e.seeds),
                }
                for e in self.entries
            ],
            "scoring": dict(self.scoring),
            "quick": dict(self.quick),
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
    if check_names and scenarios is None and devices is None:
        scenarios, devices = _known_names()
    entries: list[SuiteEntry] = []
    seen: set[tuple[str, str]] = set()
    for i, e in enumerate(raw):
        where = f"entries[{i}]"
        if not isinstance(e, Mapping):
            raise bad(f"{where} must be an object")
        missing = _ENTRY_KEYS - set(e)
        extra = set(e) - _ENTRY_KEYS - {"note"}
        if missing or extra:
            raise bad(f"{where}: missing keys {sorted(missing)}, unknown keys {sorted(extra)}")
        sc, dev, dur, seeds = e["scenario"], e["device"], e["duration_s"], e["seeds"]
        if not isinstance(sc, str) or not isinstance(dev, str):
            raise bad(f"{where}: scenario and device must be strings")
        if check_names and scenarios is not None and sc not in scenarios:
            raise bad(f"{where}: unknown scenario {sc!r}; known: {', '.join(scenarios)}")
        if check_names and devices is not None and dev not in devices:
            raise bad(f"{where}: unknown device setting {dev!r}; known: {', '.join(devices)}")
        if (sc, dev) in seen:
            raise bad(f"{where}: duplicate entry {sc}/{dev}")
        seen.add((sc, dev))
        if isinstance(dur, bool) or not isinstance(dur, (int, float)) or not math.isfinite(dur):
            raise bad(f"{where}: duration_s must be a finite number of seconds, got {dur!r}")
        if dur <= 0:
            raise bad(f"{where}: duration_s must be > 0 s, got {dur!r}")
        if (
            not isinstance(seeds, list)
            or not seeds
            or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds)
            or len(set(seeds)) != len(seeds)
        ):
            raise bad(f"{where}: seeds must be a non-empty list of distinct ints >= 0")
        entries.append(SuiteEntry(sc, dev, float(dur), tuple(seeds)))
    scoring = data.get("scoring", {})
    if not isinstance(scoring, Mapping):
        raise bad("'scoring' must be an object")
    from haptic_gym.leaderboard.scoring import check_scoring

    try:
        check_scoring(scoring)
    except ValueError as exc:
        raise bad(f"scoring: {exc}") from None
    quick = data.get("quick", {"duration_s": 0.5, "seeds": [0]})
    if not isinstance(quick, Mapping):
        raise bad("'quick' must be an object")
    return Suite(
        name=name,
        version=version,
        description=str(data.get("description", "")),
        entries=tuple(entries),
        scoring=dict(scoring),
        quick=dict(quick),
        source=source,
    )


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
