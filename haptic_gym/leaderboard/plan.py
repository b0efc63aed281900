"""Planning a leaderboard run: which controllers and suite entries can run, in which order."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from importlib import metadata

from haptic_gym.harness.episode import Episode
from haptic_gym.leaderboard.suite import DEFAULT_SUITE, Suite, SuiteError, load_suite

#: Relative cost of an episode per simulated second, for longest-first scheduling (measured on
#: suite-v2 with the compiled tick: ``qp`` about 1.5x the closed-form PCs; it was 8x with the
#: Python tick).
CONTROLLER_COST = {"qp": 1.5}
#: Relative cost of a trained-agent cell (the policy's inference each operator step): about
#: 1.75x a scripted one on suite-v2.
AGENT_COST = 1.75


#: The name in ``--controllers`` that stands for every built-in PC.
ALL = "all"


def reference_field() -> tuple[str, ...]:
    """The leaderboard's reference field: every built-in PC
    (:data:`haptic_gym.passivity.BUILTIN`, ``none`` included). Every run runs (or reuses) its
    episodes, scores every cell against them and counts ranks within them
    (:func:`haptic_gym.leaderboard.scoring.score`)."""
    from haptic_gym.passivity import BUILTIN

    return tuple(BUILTIN)


def resolve_controllers(
    names: Sequence[str] | None, isolate: bool = True
) -> tuple[list[str], dict[str, str]]:
    """The controllers to run and the ones that cannot be run.

    Args:
        names: Registry names or ``"package.module:Class"`` paths (``all``: every built-in,
            :func:`reference_field`); ``None`` for every registered controller (plug-ins that
            fail to load are reported as broken).
        isolate: Check each plug-in by building it in a process of its own
            (:func:`haptic_gym.passivity.isolation.probe`), so that none of its code runs in
            this one; ``False`` imports it here (trusted, in-process plug-ins).

    Returns:
        ``(controllers, errors)``: all names, in order, and ``{name: message}`` for the broken.
    """
    from haptic_gym.passivity import BUILTIN, ENTRY_POINT_GROUP, controller_class, list_controllers
    from haptic_gym.passivity.isolation import PluginFailure, probe

    if names is None:
        # entry points by name only: loading them would run their code here
        names = list(BUILTIN) if isolate else list(list_controllers())
        for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
            if ep.name not in names:
                names.append(ep.name)  # a plug-in that failed to load: report it
    out: list[str] = []
    errors: dict[str, str] = {}
    expanded: list[str] = []
    for n in names:
        expanded += list(reference_field()) if n.strip() == ALL else [n]
    for n in expanded:
        n = n.strip()
        if not n or n in out:
            continue
        out.append(n)
        try:
            if isolate and n not in BUILTIN:
                probe(n)
            else:
                controller_class(n)
        except PluginFailure as exc:
            errors[n] = str(exc)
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


def skip_unavailable(suite: Suite) -> tuple[Suite, dict[str, str]]:
    """Drop the cells that need an optional extra this environment lacks (the ``agent:``
    scenarios need ``rl``: torch and stable-baselines3).

    Such a cell is skipped, not failed: it says nothing about the controllers.

    Returns:
        ``(suite without them, {label: one-line reason})``.
    """
    from haptic_gym.scenarios import AGENT_PREFIX
    from haptic_gym.validation import MissingExtraError, require_extra

    skipped: dict[str, str] = {}
    needs_rl = [e for e in suite.entries if e.scenario.startswith(AGENT_PREFIX)]
    if needs_rl:
        try:
            require_extra("rl", "the trained-agent cells (agent:<name>)")
        except MissingExtraError as exc:
            skipped = {e.label: f"skipped: {exc}" for e in needs_rl}
    return suite.without(skipped), skipped


def prepare_suite(
    suite: str | Suite = DEFAULT_SUITE,
    seeds: int | None = None,
    quick: bool = False,
    sensing: str | None = None,
    duration: float | None = None,
    cells: Sequence[str] | None = None,
    refine: int | None = None,
    agents: Sequence[str] | None = None,
) -> tuple[Suite, dict[str, str], dict[str, str]]:
    """Load a suite, apply ``--refine`` / ``--sensing`` / ``--agents`` / ``--quick`` /
    ``--seeds`` / ``--duration`` / ``--cells`` (in that order), drop (and report) broken
    entries and skip those this environment cannot run.

    Returns:
        ``(suite, entry_errors, skipped)``, the last two ``{label: message}``.

    Raises:
        SuiteError: for a suite that cannot be loaded or a variant it cannot have (a
            ``--cells`` filter that selects nothing, an unknown sensing preset, ...).
    """
    s = suite if isinstance(suite, Suite) else load_suite(suite, check_names=False)
    try:
        if refine is not None:
            s = s.with_refinement(refine)
        if sensing is not None:
            s = s.with_sensing(sensing)
        if agents is not None:
            s = s.with_agents(agents)
        if quick:
            s = s.quick_variant()
        if seeds is not None:
            s = s.with_seeds(seeds)
        if duration is not None:
            s = s.with_duration(duration)
        if cells is not None:
            s = s.with_cells(cells)
    except ValueError as exc:
        raise SuiteError(str(exc)) from None
    s, errors = check_entries(s)
    s, skipped = skip_unavailable(s)
    return s, errors, skipped


def episode_cost(ep: Episode) -> float:
    """Relative cost of an episode (its length × :data:`CONTROLLER_COST`, × :data:`AGENT_COST`
    for an ``agent:`` cell), for longest-first."""
    agent = AGENT_COST if ep.scenario.startswith("agent:") else 1.0
    return ep.duration * CONTROLLER_COST.get(ep.controller, 1.0) * agent
