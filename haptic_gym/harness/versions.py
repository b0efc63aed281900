"""What a result was produced with: package versions, a digest of the source, the episode function.

A stored record (of the leaderboard, the Z-width sweep, any study on :mod:`haptic_gym.harness`)
is reused only if the :data:`MATCHED_VERSIONS` of the running code match it.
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
