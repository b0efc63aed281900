"""Controller registry: names to classes, third-party controllers by entry point or import path."""

from __future__ import annotations

import inspect
from collections.abc import Callable
from importlib import metadata
from typing import Any

from haptic_gym.passivity.base import PassivityController
from haptic_gym.validation import ConfigError, PluginError, load_attr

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


#: What a ``module:attr`` controller path must name, for messages.
EXPECTED_PLUGIN = (
    "a class with dissipate(), step() and reset() (subclass "
    "haptic_gym.passivity.PassivityController) or a function marked @controller_factory"
)


def is_controller_class(c: object) -> bool:
    """Whether ``c`` is a class with callable ``dissipate``, ``step`` and ``reset``."""
    return isinstance(c, type) and all(
        callable(getattr(c, attr, None)) for attr in ("dissipate", "step", "reset")
    )


def controller_factory(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Mark a function as a controller factory that a ``"module:attr"`` path may name.

    The factory is called with :func:`make_controller`'s keyword arguments (``ts``,
    ``observer``, ...) and must return a controller instance (checked). Any other function is
    refused by the path loader, so that a path cannot make haptic_gym call arbitrary code.

    Example:
        >>> @controller_factory
        ... def soft_tdpa(ts=2e-4, observer="displacement"):
        ...     return TDPA(ts=ts, observer=observer)  # doctest: +SKIP
    """
    fn.__haptic_gym_factory__ = True  # type: ignore[attr-defined]
    return fn


def _is_factory(c: object) -> bool:
    return callable(c) and not isinstance(c, type) and getattr(c, "__haptic_gym_factory__", False)


def _check_class(c: object, label: str) -> None:
    if not is_controller_class(c):
        raise PluginError(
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

    A path may also name a function marked :func:`controller_factory` (returned as is).

    Raises:
        ValueError: for an unknown name (the message lists the known ones) or a bad path.
        PluginError: (a ``ValueError`` and a ``TypeError``) for a path naming anything else,
            saying what it found.
    """
    if not isinstance(name, str):
        raise ConfigError(f"controller must be a registry name or a path string, got {name!r}")
    if ":" in name:
        return load_attr(
            name, "controller", lambda c: is_controller_class(c) or _is_factory(c), EXPECTED_PLUGIN
        )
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
        ValueError: for an unknown name, listing the known ones, or keyword arguments the
            class does not take (``ConfigError``); the class's own checks (``ts=True``,
            ``ts=nan``, an unknown observer form) raise ``ValueError`` too.
    """
    if not isinstance(name, str):
        if kwargs:
            raise ConfigError("keyword arguments cannot be applied to a controller instance")
        _check_class(type(name), repr(name))
        return name
    cls: Callable[..., PassivityController] = controller_class(name)
    try:
        inspect.signature(cls).bind(**kwargs)
    except TypeError as exc:
        params = ", ".join(inspect.signature(cls).parameters) or "no arguments"
        raise ConfigError(f"controller {name!r} takes {params}; {exc}") from None
    except ValueError:  # no signature (a builtin): let the call decide
        pass
    pc = cls(**kwargs)
    if not is_controller_class(type(pc)):
        raise PluginError(
            f"controller factory {name!r} must return a controller instance, got {pc!r}"
        )
    return pc
