"""Controllers by name: ``make``, ``available``, ``register``, ``register_lazy``.

Three ways in:

- ``@register("name")`` on a class or factory (any callable taking keyword overrides and
  returning a :class:`pam_gym.controllers.base.Controller`);
- ``register_lazy("name", "module:attr")``: imported only when first made, so that e.g.
  the RL baselines can be listed without importing torch at ``import controllers``;
- third-party packages: an entry point in the group ``pam_gym.controllers``
  (``name = "package.module:factory"`` in their pyproject's
  ``[project.entry-points."pam_gym.controllers"]``), discovered on the first
  :func:`make` or :func:`available` and loaded, like ``register_lazy``, only when made.

A name registered in code wins over an entry point of the same name.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import inspect
import re
import threading
import warnings
from collections.abc import Callable
from typing import Any, TypeVar

__all__ = ["ENTRY_POINT_GROUP", "available", "make", "register", "register_lazy", "unregister"]

ENTRY_POINT_GROUP = "pam_gym.controllers"

F = TypeVar("F", bound=Callable[..., Any])

_NAME_RE = re.compile(r"^[a-z0-9][a-z0-9_.+\-]*$")
_SPEC_RE = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_][\w.]*$")
_registry: dict[str, Callable[..., Any] | str] = {}
_entry_points_loaded = False
_lock = threading.Lock()


def _check_name(name: str) -> str:
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise ValueError(
            f"controller name {name!r} must be a non-empty lower-case string of letters, "
            "digits, '_', '.', '+', '-' (e.g. 'my_pid', 'pismc+ppo')"
        )
    return name


def _add(name: str, target: Callable[..., Any] | str, override: bool) -> None:
    existing = _registry.get(name)
    if existing is not None and existing != target and not override:
        raise ValueError(
            f"controller name {name!r} is already registered (to {existing!r}); choose "
            "another name or pass override=True"
        )
    _registry[name] = target


def register(name: str, *, override: bool = False) -> Callable[[F], F]:
    """Decorator: register a controller class or factory under ``name``.

    :param name: lower-case name for :func:`make`.
    :param override: replace an existing registration of that name.
    :raises ValueError: a bad or already-taken name.
    """
    _check_name(name)

    def decorator(factory: F) -> F:
        if not callable(factory):
            raise ValueError(f"register({name!r}) needs a class or callable, got {factory!r}")
        _add(name, factory, override)
        return factory

    return decorator


def register_lazy(name: str, spec: str, *, override: bool = False) -> None:
    """Register ``"package.module:attr"`` under ``name``; imported on the first make.

    :raises ValueError: a bad name or spec, or a name already taken.
    """
    _check_name(name)
    if not isinstance(spec, str) or not _SPEC_RE.match(spec):
        raise ValueError(
            f"lazy controller spec {spec!r} must read 'package.module:attr', "
            "e.g. 'pam_gym.baselines.policy:make_sac'"
        )
    _add(name, spec, override)


def unregister(name: str) -> None:
    """Remove a registration (mainly for tests). Unknown names are ignored."""
    _registry.pop(name, None)


def _load_entry_points() -> None:
    global _entry_points_loaded
    with _lock:
        if _entry_points_loaded:
            return
        _entry_points_loaded = True
        for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
            if ep.name in _registry:
                continue  # code registration wins
            try:
                register_lazy(ep.name, ep.value)
            except ValueError as err:
                warnings.warn(
                    f"ignoring entry point {ep.name!r} = {ep.value!r} in group "
                    f"{ENTRY_POINT_GROUP!r}: {err}",
                    stacklevel=3,
                )


def available() -> list[str]:
    """Sorted names of every registered controller (built-in, lazy and entry points)."""
    _load_entry_points()
    return sorted(_registry)


def _resolve(name: str) -> Callable[..., Any]:
    target = _registry[name]
    if isinstance(target, str):
        module_name, attr = target.split(":")
        try:
            obj: Any = importlib.import_module(module_name)
            for part in attr.split("."):
                obj = getattr(obj, part)
        except (ImportError, AttributeError) as err:
            raise ImportError(
                f"controller {name!r} is registered as {target!r}, which cannot be "
                f"imported: {err}. Install the package that provides it."
            ) from err
        if not callable(obj):
            raise ValueError(f"controller {name!r}: {target!r} is not callable")
        _registry[name] = obj
        return obj
    return target


def make(name: str, **overrides: Any) -> Any:
    """Build the controller registered as ``name``, with gain overrides.

    ``controllers.make("pismc", kp=1.0)``. The result satisfies
    :class:`pam_gym.controllers.base.Controller`; call its ``reset`` before the episode.

    :raises ValueError: an unknown name (the message lists the valid names) or bad
        overrides (the message lists the valid gains).
    """
    _load_entry_points()
    if name not in _registry:
        raise ValueError(
            f"unknown controller {name!r}; valid names: {', '.join(sorted(_registry))}"
        )
    factory = _resolve(name)
    try:
        ctrl = factory(**overrides)
    except TypeError as err:
        if overrides and "argument" in str(err):
            try:
                params = ", ".join(inspect.signature(factory).parameters)
            except (TypeError, ValueError):
                params = "(unknown)"
            raise ValueError(
                f"bad override(s) {', '.join(sorted(overrides))} for controller {name!r}: "
                f"{err}; valid gains: {params}"
            ) from err
        raise
    for attr in ("reset", "act"):
        if not callable(getattr(ctrl, attr, None)):
            raise TypeError(
                f"controller {name!r} built an object without {attr}(): {ctrl!r}; it must "
                "follow controllers.base.Controller"
            )
    if not isinstance(getattr(ctrl, "name", None), str):
        ctrl.name = name
    return ctrl
