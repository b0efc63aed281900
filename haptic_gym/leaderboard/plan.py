"""Planning a leaderboard run: which controllers and suite entries can run, in which order."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from importlib import metadata

from haptic_gym.leaderboard.suite import DEFAULT_SUITE, Episode, Suite, load_suite

#: Relative cost of an episode per simulated second, for longest-first scheduling.
CONTROLLER_COST = {"qp": 8.0}


def resolve_controllers(names: Sequence[str] | None) -> tuple[list[str], dict[str, str]]:
    """The controllers to run and the ones that cannot be run.

    Args:
        names: Registry names or ``"package.module:Class"`` paths; ``None`` for every registered
            controller (plug-ins that fail to load are reported as broken).

    Returns:
        ``(controllers, errors)``: all names, in order, and ``{name: message}`` for the broken.
    """
    from haptic_gym.passivity import ENTRY_POINT_GROUP, controller_class, list_controllers

    if names is None:
        names = list(list_controllers())
        for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
            if ep.name not in names:
                names.append(ep.name)  # a plug-in that failed to load: report it
    out: list[str] = []
    errors: dict[str, str] = {}
    for n in names:
        n = n.strip()
        if not n or n in out:
            continue
        out.append(n)
        try:
            controller_class(n)
        except Exception as exc:
            errors[n] = f"{type(exc).__name__}: {exc}"
    return out, errors


def check_entries(suite: Suite) -> tuple[Suite, dict[str, str]]:
    """Drop the entries that name an unknown scenario or device setting.

    Names are checked by :func:`haptic_gym.scenarios.check_names`.

    Returns:
        ``(suite without them, {"scenario/device": message})``.
    """
    from haptic_gym.scenarios import check_names

    keep, errors = [], {}
    for e in suite.entries:
        try:
            check_names(e.scenario, e.device)
        except ValueError as exc:
            errors[e.label] = str(exc)
        else:
            keep.append(e)
    return replace(suite, entries=tuple(keep)), errors


def prepare_suite(
    suite: str | Suite = DEFAULT_SUITE,
    seeds: int | None = None,
    quick: bool = False,
    sensing: str | None = None,
) -> tuple[Suite, dict[str, str]]:
    """Load a suite, apply ``--sensing`` / ``--quick`` / ``--seeds``, drop (and report) broken
    entries."""
    s = suite if isinstance(suite, Suite) else load_suite(suite, check_names=False)
    if sensing is not None:
        s = s.with_sensing(sensing)
    if quick:
        s = s.quick_variant()
    if seeds is not None:
        s = s.with_seeds(seeds)
    return check_entries(s)


def episode_cost(ep: Episode) -> float:
    """Relative cost of an episode (its length × :data:`CONTROLLER_COST`), for longest-first."""
    return ep.duration * CONTROLLER_COST.get(ep.controller, 1.0)
