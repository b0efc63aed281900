"""Controller registry: names to classes, third-party controllers by entry point or import path."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from importlib import metadata
from typing import Any

from haptic_gym.passivity.base import PassivityController

ENTRY_POINT_GROUP = "haptic_gym.controllers"

_REGISTRY: dict[str, type] = {}
_entry_points_loaded = False


def register_controller(name: str, cls: type | None = None) -> Any:
    """Register a controller class under ``name``; usable as a decorator.

    Args:
        name: Registry name (lower-case, hyphenated by convention).
        cls: A class with ``dissipate`` and ``step`` (normally a
            :class:`~haptic_gym.passivity.PassivityController` subclass). Omit it to decorate.

    Raises:
        ValueError: if ``name`` is taken or empty.
        TypeError: if ``cls`` does not look like a passivity controller.
    """

    def _register(c: type) -> type:
        if not isinstance(name, str) or not name:
            raise ValueError(f"controller name must be a non-empty string, got {name!r}")
        if name in _REGISTRY:
            raise ValueError(
                f"controller name {name!r} is already registered to {_REGISTRY[name].__qualname__}"
            )
        _check_class(c, name)
        _REGISTRY[name] = c
        return c

    return _register if cls is None else _register(cls)


def _check_class(c: object, label: str) -> None:
    if not isinstance(c, type) or not all(
        callable(getattr(c, attr, None)) for attr in ("dissipate", "step", "reset")
    ):
        raise TypeError(
            f"{label!r} must be a class with dissipate(), step() and reset() "
            f"(subclass haptic_gym.passivity.PassivityController), got {c!r}"
        )


def _load_entry_points() -> None:
    global _entry_points_loaded
    if _entry_points_loaded:
        return
    _entry_points_loaded = True
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        if ep.name in _REGISTRY:
            continue
        try:
            register_controller(ep.name, ep.load())
        except Exception as exc:  # a broken plug-in must not break the library
            _BROKEN[ep.name] = f"{type(exc).__name__}: {exc}"


_BROKEN: dict[str, str] = {}


def list_controllers() -> list[str]:
    """Registered controller names in registration order: built-in first, then plug-ins."""
    _load_entry_points()
    return list(_REGISTRY)


def controller_class(name: str) -> type:
    """The class behind a registry name or a ``"package.module:Class"`` path.

    Raises:
        ValueError: for an unknown name (the message lists the known ones) or a bad path.
    """
    if ":" in name:
        mod_name, _, attr = name.partition(":")
        try:
            mod = importlib.import_module(mod_name)
        except ImportError as exc:
            raise ValueError(f"cannot import controller module {mod_name!r}: {exc}") from exc
        try:
            cls = getattr(mod, attr)
        except AttributeError as exc:
            raise ValueError(f"module {mod_name!r} has no attribute {attr!r}") from exc
        _check_class(cls, name)
        return cls
    _load_entry_points()
    try:
        return _REGISTRY[name]
    except KeyError:
        known = ", ".join(_REGISTRY)
        hint = f" (plug-in failed to load: {_BROKEN[name]})" if name in _BROKEN else ""
        raise ValueError(
            f"unknown controller {name!r}{hint}; known controllers: {known}; "
            "or give a 'package.module:Class' path"
        ) from None


def make_controller(name: str | PassivityController, **kwargs: Any) -> PassivityController:
    """Build a controller by registry name or ``"package.module:Class"`` path.

    Args:
        name: Registry name (see :func:`list_controllers`), import path, or an existing
            controller instance (returned as is; no keyword arguments allowed then).
        **kwargs: Passed to the class, e.g. ``ts=2e-4``, ``observer="power"``.

    Raises:
        ValueError: for an unknown name, listing the known ones.
    """
    if not isinstance(name, str):
        if kwargs:
            raise ValueError("keyword arguments cannot be applied to a controller instance")
        _check_class(type(name), repr(name))
        return name
    cls: Callable[..., PassivityController] = controller_class(name)
    return cls(**kwargs)
