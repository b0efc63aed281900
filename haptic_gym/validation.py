"""Checkers for values that cross a boundary: keyword arguments, reset options, CLI options.

Every checker returns the value in its canonical type or raises :class:`ConfigError` with one
line that names the parameter, repeats the value and says what was expected, before any work
starts. The env (``HapticWall-v0``), the controller registry, the loaders and the command line
all call these, so a bad value gives the same message everywhere.

Needs the standard library and numpy only (``haptic_gym.passivity`` imports it).
"""

from __future__ import annotations

import argparse
import importlib
import math
import re
import socket
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "AGENT_NAME_RE",
    "EXTRAS",
    "MAX_RECORDED_SECONDS",
    "MAX_TRACE_TICKS",
    "ConfigError",
    "PluginError",
    "arg_choice_list",
    "arg_float",
    "arg_int",
    "arg_name",
    "arg_out_dir",
    "arg_out_file",
    "arg_seeds",
    "check_bool",
    "check_choice",
    "check_float",
    "check_int",
    "check_name",
    "check_vector",
    "load_attr",
    "os_error_line",
    "probe_address",
    "require_extra",
]

#: Longest recorded episode (s): ``--duration``, ``--seconds`` and ``episode_seconds`` with a
#: trace are refused above it.
MAX_RECORDED_SECONDS = 120.0
#: Longest per-tick trace an episode may preallocate (ticks): 120 s at the 5 kHz loop rate.
#: The loop allocates the trace up front (58 float64 columns, 464 bytes a tick: about 280 MB
#: at the limit), so longer recorded episodes are refused rather than attempted.
MAX_TRACE_TICKS = int(MAX_RECORDED_SECONDS * 5000)

#: Agent and file-stem names: letters, digits, ``-`` and ``_`` (no path separators, no dots).
AGENT_NAME_RE = re.compile(r"[A-Za-z0-9_-]{1,128}")

#: Optional extras and the modules each provides (``pip install 'haptic-gym[<extra>]'``).
EXTRAS: dict[str, tuple[str, ...]] = {
    "rl": ("torch", "stable_baselines3"),
    "ray": ("ray",),
    "video": ("imageio", "imageio_ffmpeg"),
}


class ConfigError(ValueError):
    """A value given to haptic_gym that it cannot use; the message is one line."""


class MissingExtraError(ConfigError):
    """An optional extra (``rl``, ``ray``, ...) that is not installed: what needs it cannot
    run here. The leaderboard skips such a cell (with this message) instead of failing it."""


class PluginError(ConfigError, TypeError):
    """A ``module:attr`` path that resolved to the wrong kind of object.

    Also a :class:`TypeError`, which is what a wrong-kind plug-in raised before this class.
    """


def _show(value: object) -> str:
    """``repr`` of a value, cut to one short line."""
    s = repr(value)
    s = s.replace("\n", " ")
    return s if len(s) <= 80 else s[:77] + "..."


# ----------------------------------------------------------------------------- scalars
def check_float(
    name: str,
    value: object,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    unit: str = "",
) -> float:
    """A finite real number in ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``), as a float.

    Booleans and strings are refused (``ts=True`` is a mistake, not 1 s).

    Raises:
        ConfigError: naming ``name``, the value and the expected range.
    """
    u = f" {unit}" if unit else ""
    if lo is not None and hi is not None:
        want = f"a finite number in {'(' if lo_open else '['}{lo:g}, {hi:g}]{u}"
    elif lo is not None:
        want = f"a finite number {'>' if lo_open else '>='} {lo:g}{u}"
    elif hi is not None:
        want = f"a finite number <= {hi:g}{u}"
    else:
        want = f"a finite number{u}"
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise ConfigError(f"{name} must be {want}, got {_show(value)}")
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError, OverflowError):
        raise ConfigError(f"{name} must be {want}, got {_show(value)}") from None
    ok = math.isfinite(x)
    if ok and lo is not None:
        ok = x > lo if lo_open else x >= lo
    if ok and hi is not None:
        ok = x <= hi
    if not ok:
        raise ConfigError(f"{name} must be {want}, got {_show(value)}")
    return x


def check_int(name: str, value: object, *, lo: int | None = None, hi: int | None = None) -> int:
    """An integer in ``[lo, hi]`` (a float with an integral value is accepted).

    Raises:
        ConfigError: for booleans, strings, fractions, non-finite values or out of range.
    """
    if lo is not None and hi is not None:
        want = f"an integer in [{lo}, {hi}]"
    elif lo is not None:
        want = f"an integer >= {lo}"
    elif hi is not None:
        want = f"an integer <= {hi}"
    else:
        want = "an integer"
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise ConfigError(f"{name} must be {want}, got {_show(value)}")
    if isinstance(value, (int, np.integer)):
        n = int(value)
    else:
        try:
            x = float(value)  # type: ignore[arg-type]
        except (TypeError, ValueError, OverflowError):
            raise ConfigError(f"{name} must be {want}, got {_show(value)}") from None
        if not (math.isfinite(x) and x == int(x)):
            raise ConfigError(f"{name} must be {want}, got {_show(value)}")
        n = int(x)
    if (lo is not None and n < lo) or (hi is not None and n > hi):
        raise ConfigError(f"{name} must be {want}, got {_show(value)}")
    return n


def check_bool(name: str, value: object) -> bool:
    """``True`` or ``False`` (numpy booleans too); anything else is refused.

    Raises:
        ConfigError: for a non-boolean (``"no"`` would otherwise be true).
    """
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise ConfigError(f"{name} must be True or False, got {_show(value)}")


def check_choice(name: str, value: object, choices: Sequence[str]) -> str:
    """One of ``choices``.

    Raises:
        ConfigError: listing the choices.
    """
    if isinstance(value, str) and value in choices:
        return value
    raise ConfigError(f"{name} must be one of {', '.join(choices)}; got {_show(value)}")


def check_vector(name: str, value: object, n: int = 3, *, unit: str = "") -> np.ndarray:
    """``n`` finite numbers as a float64 array of shape ``(n,)``.

    Raises:
        ConfigError: for a wrong shape, a non-number or a non-finite entry.
    """
    u = f" ({unit})" if unit else ""
    want = f"{n} finite numbers{u}"
    if isinstance(value, (str, bytes)) or value is None:
        raise ConfigError(f"{name} must be {want}, got {_show(value)}")
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise ConfigError(f"{name} must be {want}, got {_show(value)}") from None
    if a.shape != (n,):
        raise ConfigError(f"{name} must be {want}, got shape {a.shape}: {_show(value)}")
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"{name} must be {want}, got {_show(a.tolist())}")
    if any(isinstance(v, (bool, np.bool_)) for v in np.asarray(value, dtype=object).ravel()):
        raise ConfigError(f"{name} must be {want}, got booleans: {_show(value)}")
    return a


def check_name(name: str, value: object) -> str:
    """A file-stem name: 1-128 letters, digits, ``-`` or ``_`` (no ``/``, ``..`` or dots).

    Raises:
        ConfigError: for anything else (a path would leave the folder it is meant for).
    """
    if isinstance(value, str) and AGENT_NAME_RE.fullmatch(value):
        return value
    raise ConfigError(
        f"{name} must be 1-128 letters, digits, '-' or '_' (no paths), got {_show(value)}"
    )


# ----------------------------------------------------------------------------- plug-ins
def load_attr(spec: str, what: str, accept: Callable[[Any], bool], expected: str) -> Any:
    """Import ``"package.module:attr"`` (``attr`` may be dotted) and check what it names.

    This is the one ``module:attr`` parser of haptic_gym (controllers, episode functions).

    Args:
        spec: ``"package.module:attr"``.
        what: What the path should name, for messages (``"controller"``).
        accept: Predicate the loaded object must satisfy.
        expected: What ``accept`` wants, for messages (``"a PassivityController class"``).

    Returns:
        The object.

    Raises:
        ConfigError: if the spec is malformed, the module cannot be imported or has no such
            attribute.
        PluginError: if the object is not what ``accept`` wants (says what it is instead).
    """
    if not isinstance(spec, str):
        raise ConfigError(f"{what} path must be a 'package.module:attr' string, got {_show(spec)}")
    mod_name, sep, attr = spec.partition(":")
    parts = attr.split(".")
    if (
        not sep
        or not all(p.isidentifier() for p in mod_name.split("."))
        or not all(p.isidentifier() for p in parts)
    ):
        raise ConfigError(f"{what} path must be 'package.module:attr', got {_show(spec)}")
    try:
        obj: Any = importlib.import_module(mod_name)
    except ImportError as exc:
        raise ConfigError(f"cannot import {what} module {mod_name!r}: {exc}") from None
    for p in parts:
        try:
            obj = getattr(obj, p)
        except AttributeError:
            raise ConfigError(f"module {mod_name!r} has no attribute {attr!r}") from None
    if not accept(obj):
        kind = (
            f"class {obj.__module__}.{obj.__qualname__}"
            if isinstance(obj, type)
            else f"{type(obj).__name__} {_show(obj)}"
        )
        raise PluginError(f"{what} {spec!r} must be {expected}, found a {kind}")
    return obj


# ----------------------------------------------------------------------------- extras
def require_extra(extra: str, purpose: str) -> None:
    """Check that the modules of an optional extra import.

    Args:
        extra: Name of the extra (``"rl"``, ``"ray"``; see :data:`EXTRAS`).
        purpose: What needs it, for the message (``"eval-operator"``).

    Raises:
        MissingExtraError: ``<purpose> needs the <extra> extra: pip install
            'haptic-gym[<extra>]'`` (a :class:`ConfigError`).
    """
    for mod in EXTRAS[extra]:
        try:
            importlib.import_module(mod)
        except ImportError as exc:
            raise MissingExtraError(
                f"{purpose} needs the {extra} extra: pip install 'haptic-gym[{extra}]' "
                f"({type(exc).__name__}: {exc})"
            ) from None


# ----------------------------------------------------------------------------- network
#: Seconds :func:`probe_address` waits for a Ray cluster's port before giving up.
RAY_CONNECT_TIMEOUT_S = 10.0


def probe_address(address: str, timeout: float = RAY_CONNECT_TIMEOUT_S) -> None:
    """Check that a Ray address (``ray://host:port`` or ``host:port``) accepts a TCP connection.

    ``"auto"`` and ``"local"`` are not probed (Ray resolves them on this machine).

    Raises:
        ConfigError: for a malformed address or one that does not answer within ``timeout`` s.
    """
    if address in ("auto", "local"):
        return
    rest = address[len("ray://") :] if address.startswith("ray://") else address
    host, sep, port_s = rest.rpartition(":")
    if not sep or not host or not port_s.isdigit() or not 0 < int(port_s) < 65536:
        raise ConfigError(
            f"--address must be 'auto', 'host:port' or 'ray://host:port', got {_show(address)}"
        )
    try:
        with socket.create_connection((host.strip("[]"), int(port_s)), timeout=timeout):
            pass
    except OSError as exc:
        raise ConfigError(
            f"cannot reach the Ray cluster at {address!r} within {timeout:g} s: {exc}"
        ) from None


# ----------------------------------------------------------------------------- paths
def os_error_line(exc: OSError, path: object = None) -> str:
    """One line for an :class:`OSError` on a path: the path (cut to 80 characters) and the
    system's reason, e.g. ``cannot use path '/tmp/aaa...': File name too long``."""
    where = exc.filename if exc.filename is not None else path
    if where is None:
        return " ".join(str(exc).split()) or type(exc).__name__
    reason = exc.strerror or " ".join(str(exc).split()) or type(exc).__name__
    return f"cannot use path {_show(str(where))}: {reason}"


# ----------------------------------------------------------------------------- argparse
def _argtype(fn: Callable[[str], Any], label: str) -> Callable[[str], Any]:
    def conv(s: str) -> Any:
        try:
            return fn(s)
        except ConfigError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
        except OSError as exc:  # a path the system refuses to look at (ENAMETOOLONG, EACCES)
            raise argparse.ArgumentTypeError(os_error_line(exc, s)) from None

    conv.__name__ = label
    return conv


def _number(s: str) -> float | str:
    try:
        return float(s)
    except ValueError:
        return s  # the checker names the bad text


def arg_int(lo: int | None = None, hi: int | None = None) -> Callable[[str], int]:
    """An argparse ``type=`` for an integer in ``[lo, hi]``."""
    return _argtype(lambda s: check_int("value", _int_text(s), lo=lo, hi=hi), "int")


def _int_text(s: str) -> int | str:
    try:
        return int(s.strip())
    except ValueError:
        return s


def arg_float(
    lo: float | None = None, hi: float | None = None, lo_open: bool = False, unit: str = ""
) -> Callable[[str], float]:
    """An argparse ``type=`` for a finite number in ``[lo, hi]`` (``(lo, hi]`` if ``lo_open``)."""
    return _argtype(
        lambda s: check_float("value", _number(s), lo=lo, hi=hi, lo_open=lo_open, unit=unit),
        "float",
    )


def _seeds(s: str) -> list[int]:
    items = [x.strip() for x in s.split(",")]
    if not s.strip() or any(not x for x in items):
        raise ConfigError(f"seeds must be comma-separated integers >= 0, e.g. 0,1,2; got {s!r}")
    return [check_int("seed", _int_text(x), lo=0, hi=2**63 - 1) for x in items]


#: argparse ``type=`` for ``--seeds 0,1,2``: a non-empty list of integers >= 0.
arg_seeds = _argtype(_seeds, "seeds")

#: argparse ``type=`` for an agent / file-stem name (:func:`check_name`).
arg_name = _argtype(lambda s: check_name("name", s), "name")


def arg_choice_list(choices: Sequence[str] | None = None) -> Callable[[str], list[str]]:
    """An argparse ``type=`` for ``A,B,...``: a non-empty list (of ``choices`` if given)."""

    def conv(s: str) -> list[str]:
        items = [x.strip() for x in s.split(",")]
        if not s.strip() or any(not x for x in items):
            raise ConfigError(f"expected a comma-separated list of names, got {s!r}")
        if choices is not None:
            for x in items:
                check_choice("name", x, choices)
        return items

    return _argtype(conv, "list")


def _out_dir(s: str) -> str:
    if not s.strip():
        raise ConfigError("output folder must be a path, got ''")
    p = Path(s)
    if p.exists() and not p.is_dir():
        raise ConfigError(f"output folder {s!r} is an existing file; give a folder")
    for parent in p.parents:
        if parent.exists() and not parent.is_dir():
            raise ConfigError(f"output folder {s!r} is inside a file ({str(parent)!r})")
    return s


#: argparse ``type=`` for an output folder (returned as given): refused if it names an
#: existing file or lies inside one.
arg_out_dir = _argtype(_out_dir, "folder")


def arg_out_file(
    suffixes: Sequence[str], *, new: bool = False, parents: bool = True
) -> Callable[[str], str]:
    """An argparse ``type=`` for a file to write: one of ``suffixes``, not a folder, not
    inside a file.

    Args:
        suffixes: Accepted endings, lower case with the dot (``(".png", ".pdf")``).
        new: Refuse a file that already exists (nothing is overwritten).
        parents: Missing parent folders are created when the file is written; ``False``
            refuses a path whose folder does not exist.
    """

    def conv(s: str) -> str:
        p = Path(s)
        if p.suffix.lower() not in suffixes:
            raise ConfigError(f"file must end in {', '.join(suffixes)}, got {s!r}")
        if p.is_dir():
            raise ConfigError(f"{s!r} is an existing folder; give a file name")
        for parent in p.parents:
            if parent.exists() and not parent.is_dir():
                raise ConfigError(f"{s!r} is inside a file ({str(parent)!r})")
        if new and p.exists():
            raise ConfigError(f"{s!r} already exists; give a new file (nothing is overwritten)")
        if not parents and not p.parent.is_dir():
            raise ConfigError(f"folder {str(p.parent)!r} of {s!r} does not exist; create it first")
        return s

    return _argtype(conv, "file")
