"""What a result was produced with: package versions, a digest of the source, the episode function,
and for a plug-in PC a digest of its own source.

A stored record (of the leaderboard, the Z-width sweep, any study on :mod:`haptic_gym.harness`)
is reused only if the :data:`MATCHED_VERSIONS` of the running code match it, and, for a record
of a plug-in PC, its :data:`CONTROLLER_SOURCE` (:func:`controller_source`) matches the plug-in's
files as they are now: an edited plug-in's episodes run again, the built-ins' are unaffected.
A record of an ``agent:<card>.json`` cell likewise carries :data:`AGENT_SOURCE`, the digest of
the card and its weights.
"""

from __future__ import annotations

import functools
import hashlib
import sys
from collections.abc import Callable
from importlib import metadata
from pathlib import Path
from typing import Any

#: Versions that must match for a stored record to be reused.
MATCHED_VERSIONS = ("haptic_gym", "source", "mujoco", "numpy", "episode_fn")
#: The ``versions`` field of a plug-in PC's record that holds :func:`controller_source` (absent
#: for a built-in PC, whose code :func:`source_digest` covers). It must match too.
CONTROLLER_SOURCE = "controller_source"
#: The ``versions`` field of an ``agent:<card>.json`` cell's record that holds
#: :func:`agent_source` (absent for the other scenarios, which :func:`source_digest` covers).
#: It must match too: an agent trained again under the same file name runs again.
AGENT_SOURCE = "agent_source"


#: Files that cannot change what an episode records: the reports, figures and command lines
#: built on top of the results, and the suites (a record is keyed by its own entry). They are
#: left out of :func:`source_digest`, so that re-scoring or re-drawing reuses every stored
#: episode; ``tests/test_leaderboard.py`` checks that running an episode imports none of them.
REPORT_ONLY = (
    "cli/leaderboard.py",
    "leaderboard/aggregate.py",
    "leaderboard/crosscheck.py",
    "leaderboard/figures.py",
    "leaderboard/page.py",
    "leaderboard/report.py",
    "leaderboard/report_text.py",
    "leaderboard/scoring.py",
    "leaderboard/verify.py",
    "tables.py",
    "plots.py",
    # the stress study: its operators are digested by their files (agent_source), its
    # evaluation's episodes are ordinary scenario episodes
    "cli/stress.py",
    "studies/stress/__init__.py",
    "studies/stress/evaluate.py",
    "studies/stress/plan.py",
    "studies/stress/report.py",
    "studies/stress/run.py",
    "studies/stress/train.py",
)
#: Suite files (in the data package ``haptic_gym.assets``): data of the plan, not of an episode.
_SUITE_PREFIX = "suite-"


@functools.cache
def source_digest() -> str:
    """SHA-256 (16 hex digits) of the installed package's code and data files.

    A stored result is reused only when this matches, so editing a controller, the loop or a
    model file re-runs its episodes even though the version number did not change. The
    :data:`REPORT_ONLY` modules and the suite files are left out.
    """
    import haptic_gym

    root = Path(haptic_gym.__file__).resolve().parent
    h = hashlib.sha256()
    from importlib.resources import files as res_files

    # the data packages may live outside root (editable install maps envs/ and agents/)
    bases = [root] + [
        Path(str(res_files(pkg))) for pkg in ("haptic_gym.assets", "haptic_gym.agent_zoo")
    ]
    for base in bases:
        for f in sorted(base.rglob("*")):
            if f.suffix in (".py", ".xml", ".json", ".pth") and "__pycache__" not in f.parts:
                rel = f.relative_to(base).as_posix()
                if rel in REPORT_ONLY or (base != root and rel.startswith(_SUITE_PREFIX)):
                    continue
                h.update(rel.encode())
                h.update(f.read_bytes())
    return h.hexdigest()[:16]


def episode_fn_spec(episode_fn: str | Callable[..., Any] | None) -> str:
    """The ``module:function`` name of an episode function (the real one when ``None``)."""
    if episode_fn is None:
        return "haptic_gym.scenarios:run_episode"
    if isinstance(episode_fn, str):
        return episode_fn
    return f"{episode_fn.__module__}:{episode_fn.__qualname__}"


def package_versions(episode_fn: str | Callable[..., Any] | None = None) -> dict[str, str]:
    """Versions recorded with every result: haptic_gym (and its source digest), mujoco, numpy,
    scipy, python, and the episode function that produced it."""
    import haptic_gym

    out = {"haptic_gym": str(haptic_gym.__version__), "source": source_digest()}
    for dist in ("mujoco", "numpy", "scipy"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "missing"
    out["python"] = ".".join(map(str, sys.version_info[:3]))
    out["episode_fn"] = episode_fn_spec(episode_fn)
    return out


# ----------------------------------------------------------------------------- plug-in source
def _find_spec(fullname: str, path: Any = None) -> Any:
    """The module spec the import system would use, found without importing anything (unlike
    :func:`importlib.util.find_spec`, which imports the parent packages)."""
    for finder in sys.meta_path:
        find = getattr(finder, "find_spec", None)
        if find is None:
            continue
        try:
            spec = find(fullname, path)
        except (ImportError, ValueError, AttributeError):  # pragma: no cover - odd finders
            continue
        if spec is not None:
            return spec
    return None


def _plugin_module(name: str) -> tuple[str, str] | None:
    """``(module, extra)`` of a plug-in PC: the module a ``module:Class`` path or an entry point
    names, and the distribution and version behind an entry point (``""`` for a path);
    ``None`` for a built-in or haptic_gym's own code (covered by :func:`source_digest`)."""
    from haptic_gym.passivity.registry import _REGISTRY, ENTRY_POINT_GROUP

    if not isinstance(name, str) or not name:
        return None
    extra = ""
    if ":" in name:
        module = name.partition(":")[0]
    else:
        eps = list(metadata.entry_points(group=ENTRY_POINT_GROUP, name=name))
        if eps:
            ep = eps[0]
            module = ep.module
            dist = getattr(ep, "dist", None)
            extra = f"{ep.value}|{dist.name if dist else ''}|{dist.version if dist else ''}"
        elif name in _REGISTRY:  # registered at run time by the caller's code
            module = _REGISTRY[name].__module__
        else:
            return None
    if module == "haptic_gym" or module.startswith("haptic_gym."):
        return None
    return module, extra


def _source_roots(module: str) -> list[Path]:
    """The files that make up a plug-in module: its top-level package's folders (every file in
    them) or, for a top-level single-file module, that file."""
    top = module.split(".")[0]
    spec = _find_spec(top)
    if spec is None:
        mod = sys.modules.get(top)
        origin = getattr(mod, "__file__", None)
        locs = list(getattr(mod, "__path__", []) or [])
    else:
        origin = spec.origin
        locs = list(spec.submodule_search_locations or [])
    if locs:
        return [Path(p) for p in locs]
    if origin and Path(origin).is_file():
        return [Path(origin)]
    return []


def _skip(rel: Path) -> bool:
    return any(p == "__pycache__" or p.startswith(".") for p in rel.parts) or rel.suffix in (
        ".pyc",
        ".pyo",
    )


def controller_source(name: str) -> str | None:
    """SHA-256 (16 hex digits) of a plug-in PC's source, ``None`` for a built-in.

    For a ``"package.module:Class"`` path or an entry-point plug-in: every file of the module's
    top-level package (its folders, ``__pycache__``, ``.pyc`` and hidden entries left out), or
    the module's own file when it is a top-level single-file module, with the entry point and
    its distribution's version; found by the import system's finders without running the
    plug-in. A module that cannot be found digests to a fixed value (its episodes fail anyway).
    A PC registered at run time from haptic_gym's own modules, and every built-in, is covered by
    :func:`source_digest` instead.

    Example:
        >>> controller_source("tdpa") is None
        True
    """
    found = _plugin_module(name)
    if found is None:
        return None
    module, extra = found
    h = hashlib.sha256(f"{module}|{extra}".encode())
    roots = _source_roots(module)
    if not roots:
        h.update(b"<not found>")
    for root in roots:
        files = [root] if root.is_file() else sorted(f for f in root.rglob("*") if f.is_file())
        for f in files:
            rel = Path(f.name) if root.is_file() else f.relative_to(root)
            if _skip(rel):
                continue
            h.update(rel.as_posix().encode() + b"\0")
            h.update(hashlib.sha256(f.read_bytes()).digest())
    return h.hexdigest()[:16]


def agent_source(scenario: str) -> str | None:
    """SHA-256 (16 hex digits) of an ``agent:<card>.json`` scenario's card and the weights file
    it names, ``None`` for any other scenario (the shipped agents are in
    :func:`source_digest`). A file that cannot be read digests to a fixed value.

    Example:
        >>> agent_source("approach-hold") is None
        True
    """
    from haptic_gym.scenarios import agent_file

    path = agent_file(scenario)
    if path is None:
        return None
    card = Path(path)
    h = hashlib.sha256()
    try:
        h.update(hashlib.sha256(card.read_bytes()).digest())
        h.update(hashlib.sha256(card.with_suffix(".pth").read_bytes()).digest())
    except OSError as exc:
        h.update(f"<unreadable: {type(exc).__name__}>".encode())
    return h.hexdigest()[:16]


def scenario_versions(scenario: str) -> dict[str, str]:
    """``{AGENT_SOURCE: digest}`` for an agent card file's cell, ``{}`` otherwise: what
    :func:`~haptic_gym.harness.episode.run_one` adds to a record's ``versions``."""
    digest = agent_source(scenario)
    return {} if digest is None else {AGENT_SOURCE: digest}


def controller_versions(name: str) -> dict[str, str]:
    """``{CONTROLLER_SOURCE: digest}`` for a plug-in PC, ``{}`` for a built-in: what
    :func:`~haptic_gym.harness.episode.run_one` adds to a record's ``versions``."""
    try:
        digest = controller_source(name)
    except OSError as exc:  # a file vanished or is unreadable: nothing can match it
        digest = f"unreadable: {type(exc).__name__}"
    return {} if digest is None else {CONTROLLER_SOURCE: digest}
