"""An episode of a study: its key (:class:`Episode`) and what one worker runs (:func:`run_one`).

:func:`run_one` turns one episode into its record and never raises for a failing episode. The
episode function is :func:`haptic_gym.scenarios.run_episode` unless a test or a study passes
another (a callable or a ``"module:function"`` path): the Z-width sweep passes its map point,
whose ``scenario`` field is the point's string.
"""

from __future__ import annotations

import inspect
import math
import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from datetime import datetime, timezone
from typing import Any

from haptic_gym.harness.versions import (
    controller_versions,
    package_versions,
    scenario_versions,
)
from haptic_gym.provenance import environment

EpisodeFn = Callable[..., Mapping[str, float]]


@dataclass(frozen=True, order=True)
class Episode:
    """One episode to run: everything that determines its numbers.

    Attributes:
        suite: The study's name for its records: a leaderboard suite's (with a ``+quick`` or
            ``+seedsN`` suffix for variants), ``zwidth``, ``convergence/<setting>``.
        controller: Registry name or ``"package.module:Class"``.
        scenario: Scenario name.
        device: Device setting.
        seed: Episode seed.
        duration: Episode length (s).
        sensing: Sensing preset of the device (``haptic_gym.device.options.PRESETS``); part of
            the key (a record without it is ``ideal``), so one suite can hold both presets.
    """

    suite: str
    controller: str
    scenario: str
    device: str
    seed: int
    duration: float
    sensing: str = "ideal"

    def key(self) -> tuple[str, str, str, str, int, float, str]:
        """The results-file key: ``(suite, controller, scenario, device, seed, duration,
        sensing)``."""
        return (
            self.suite,
            self.controller,
            self.scenario,
            self.device,
            self.seed,
            self.duration,
            self.sensing,
        )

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


#: Key of an episode function's result that holds why the episode diverged (a string, kept in
#: the record's ``reason``, never among the metrics).
REASON_KEY = "diverged_reason"


def default_episode(**kwargs: Any) -> Mapping[str, Any]:
    """The real episode: :func:`haptic_gym.scenarios.run_episode_with_reason`, imported in the
    worker; its metrics plus :data:`REASON_KEY`."""
    from haptic_gym.scenarios import run_episode_with_reason

    metrics, reason = run_episode_with_reason(**kwargs)
    return {**metrics, REASON_KEY: reason}


def resolve_episode_fn(spec: str | EpisodeFn | None) -> EpisodeFn:
    """An episode function from a callable, a ``"module:function"`` path, or ``None`` (real).

    Raises:
        ValueError: for a path that cannot be imported or does not name a callable (one
            line, from :func:`haptic_gym.validation.load_attr`).
    """
    if spec is None:
        return default_episode
    if callable(spec):
        return spec
    from haptic_gym.validation import load_attr

    return load_attr(
        str(spec),
        "episode function",
        _takes_episode_kwargs,
        "a function taking controller, scenario, seed, device and duration keywords",
    )


def _takes_episode_kwargs(fn: object) -> bool:
    if not callable(fn):
        return False
    try:
        inspect.signature(fn).bind(controller="", scenario="", seed=0, device="", duration=1.0)
    except (TypeError, ValueError):
        return False
    return True


def _clean_metrics(m: Any) -> tuple[dict[str, float | None], str]:
    """The metrics (non-finite as ``None``) and the divergence reason of a result."""
    if not isinstance(m, Mapping):
        raise TypeError(f"episode function must return a dict of floats, got {type(m).__name__}")
    out: dict[str, float | None] = {}
    reason = ""
    for k, v in m.items():
        if k == REASON_KEY:
            reason = str(v or "")
            continue
        x = float(v)
        out[str(k)] = x if math.isfinite(x) else None
    return out, reason


def episode_physics(
    sensing: str = "ideal", physics: Mapping[str, Any] | None = None
) -> dict[str, Any]:
    """The physics a suite episode runs with: the suite's ``physics`` (integrator, substeps)
    or else the env's defaults (those the convergence study chose), the joint port, the
    displacement observer and the sensing preset."""
    from haptic_gym.loop import DEFAULT_INTEGRATOR, DEFAULT_SUBSTEPS

    phys = dict(physics or {})
    return {
        "integrator": phys.get("integrator", DEFAULT_INTEGRATOR),
        "substeps": phys.get("substeps", DEFAULT_SUBSTEPS),
        "sensing": sensing,
        "port": "joint",
        "observer": "displacement",
    }


def _physics_kwargs(physics: Mapping[str, Any] | None) -> dict[str, Any]:
    """The ``integrator`` / ``substeps`` keywords to pass: only those that differ from the env's
    defaults, so an episode function of a suite without a physics block need not take them."""
    from haptic_gym.loop import DEFAULT_INTEGRATOR, DEFAULT_SUBSTEPS

    dflt = {"integrator": DEFAULT_INTEGRATOR, "substeps": DEFAULT_SUBSTEPS}
    return {k: v for k, v in (physics or {}).items() if k in dflt and v != dflt[k]}


def run_one(episode: Mapping[str, Any], episode_fn: str | EpisodeFn | None = None) -> dict:
    """Run one episode and return its record; never raises for a failing episode.

    Args:
        episode: :meth:`Episode.to_dict` fields, optionally with ``physics`` (the suite's).
        episode_fn: See :func:`resolve_episode_fn`.

    Returns:
        The record: the key fields, ``metrics`` (non-finite values as ``None``) or ``None``,
        ``error`` (``"Type: message"``) and ``traceback`` or ``None``, ``reason`` (why it
        diverged, e.g. the PC and its bad value; ``""`` if it did not), ``versions`` (with a
        plug-in PC's source digest, :func:`~.versions.controller_versions`, and an agent
        card file's, :func:`~.versions.scenario_versions`),
        ``environment``, ``wall_time_s`` (s) and ``finished`` (UTC, ISO 8601). An episode
        that needs an optional extra this worker lacks comes back ``skipped`` (the message)
        and ``transient`` (not stored; it is no failure of the controller).
    """
    from haptic_gym.passivity import isolation
    from haptic_gym.validation import MissingExtraError

    ep = Episode.from_dict(episode)
    physics = episode.get("physics") or {}
    plugins = isolation.IsolationSettings.from_dict(episode.get("isolation"))
    t0 = time.perf_counter()
    metrics: dict[str, float | None] | None = None
    error = tb = skipped = None
    reason = ""
    try:
        fn = resolve_episode_fn(episode_fn)
        # sensing and physics only when not the default, so an episode function of a suite
        # without a sensing axis or physics block need not take them
        extra = {} if ep.sensing == "ideal" else {"sensing": ep.sensing}
        extra.update(_physics_kwargs(physics))
        with isolation.using(plugins):
            metrics, reason = _clean_metrics(
                fn(
                    controller=ep.controller,
                    scenario=ep.scenario,
                    seed=ep.seed,
                    device=ep.device,
                    duration=ep.duration,
                    **extra,
                )
            )
    except MissingExtraError as exc:  # not the controller's fault: skip the cell
        skipped = f"skipped: {exc}"
    except isolation.PluginFailure as exc:  # the plug-in's process failed: one line
        error = f"PluginFailure: {exc}"
    except Exception as exc:  # the runner records it and goes on
        error = f"{type(exc).__name__}: {exc}"
        tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__)[-6:])
    rec = {
        **ep.to_dict(),
        "metrics": metrics,
        "error": error,
        "traceback": tb,
        "reason": reason,
        "versions": package_versions(episode_fn)
        | controller_versions(ep.controller)
        | scenario_versions(ep.scenario),
        "environment": environment(physics=episode_physics(ep.sensing, physics)),
        "wall_time_s": time.perf_counter() - t0,
        "finished": datetime.now(timezone.utc).isoformat(timespec="seconds"),
    }
    if not isolation.is_builtin(ep.controller):
        rec["isolation"] = plugins.mode  # in-process rows are marked on every report
    if skipped:
        rec.update(skipped=skipped, transient=True)
    return rec


def crash_record(ep: Mapping[str, Any], msg: str) -> dict[str, Any]:
    """The record of an episode whose worker died: an error, marked ``transient`` (the
    runner does not store it, so the next run tries again).

    Args:
        ep: :meth:`Episode.to_dict` fields.
        msg: What happened (one line).
    """
    return {
        **ep,
        "metrics": None,
        "error": msg,
        "traceback": None,
        "versions": package_versions(),
        "environment": environment(),
        "wall_time_s": 0.0,
        "finished": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "transient": True,  # not stored: the next run tries again
    }
