"""Registry of the localization methods that ``rgbw eval --method NAME`` knows.

Method modules call :func:`register` at import time. The first time it is asked, the registry
imports the built-in modules listed in ``METHOD_MODULES``, then the plugins: the entry points of
the group ``rgbw.methods`` (``ENTRY_POINT_GROUP``) of the installed distributions, sorted by
entry-point name. An entry point names a module, which calls :func:`register` when imported, or
a callable (``"mypkg.mymodule:setup"``), called with no arguments, which does. So the CLI lists
exactly what is installed.

A plugin that fails to load (its import raises, it registers nothing, or it registers a name
that a built-in method or an earlier plugin already has) is left out whole: what it registered
before the failure is removed, one warning line on stderr names its entry point, its
distribution and the cause, and every other method works. Asking for a method (:func:`get`) that
a failed plugin would have provided, or any name no method has while a plugin failed, is refused
with that plugin's failure.
"""

from __future__ import annotations

import importlib
import sys
from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points
from pathlib import Path
from types import ModuleType

from rgbw_service.errors import InputError
from rgbw_service.methods.base import Localizer, MethodInfo
from rgbw_service.site.model import Site

METHOD_MODULES: tuple[str, ...] = ("rgbw_service.radio.methods", "rgbw_service.localize.methods")
ENTRY_POINT_GROUP = "rgbw.methods"


@dataclass(frozen=True)
class PluginFailure:
    """A plugin left out: its description (entry point, distribution, target), the cause, and
    the methods it had registered before it failed (removed again)."""

    entry_point: str
    plugin: str
    cause: str
    names: tuple[str, ...] = ()


_REGISTRY: dict[str, MethodInfo] = {}
_PLUGIN_OF: dict[str, str] = {}  # method name -> the plugin that registered it
_FAILED: list[PluginFailure] = []
_loading: str | None = None  # the plugin being loaded (its description), while it loads
_loaded = False


class _RefusedError(ValueError):
    """A registration the registry refuses (its message names both sides)."""


def register(info: MethodInfo) -> None:
    """Add ``info`` under ``info.name``. A name another method has raises ValueError naming
    who has it: a plugin cannot take the name of a built-in method or of an earlier plugin."""
    if not isinstance(info, MethodInfo):
        raise _RefusedError(f"register: expected a MethodInfo, got {type(info).__name__}")
    old = _REGISTRY.get(info.name)
    if old is not None and old is not info:
        if _loading is None:
            raise _RefusedError(f"method {info.name!r} registered twice")
        if info.name in _PLUGIN_OF:
            raise _RefusedError(
                f"method {info.name!r} is already registered by {_PLUGIN_OF[info.name]}"
            )
        module = getattr(old.factory, "__module__", None) or "rgbw"
        raise _RefusedError(
            f"method {info.name!r} is a built-in method ({module}); a plugin cannot replace it"
        )
    _REGISTRY[info.name] = info
    if _loading is not None:
        _PLUGIN_OF[info.name] = _loading


def _describe(ep: EntryPoint) -> str:
    dist = ep.dist
    of = f"distribution {dist.name} {dist.version}" if dist is not None else "no distribution"
    return f"plugin {ep.name!r} ({of}, {ep.value})"


def _load_plugin(ep: EntryPoint) -> None:
    """Import (or call) one entry point; on failure, undo what it registered and record why."""
    global _loading
    plugin = _describe(ep)
    before = set(_REGISTRY)
    _loading = plugin
    try:
        if EntryPoint.pattern.match(ep.value) is None:
            raise _RefusedError(f"{ep.value!r} is not a module or a module:callable")
        imported = ep.module in sys.modules  # then importing it again registers nothing new
        target = ep.load()
        if not isinstance(target, ModuleType):
            if not callable(target):
                raise _RefusedError(f"{ep.value} is neither a module nor a callable")
            target()
        if set(_REGISTRY) == before and not (imported and isinstance(target, ModuleType)):
            raise _RefusedError(
                "it registered no method (it must call "
                "rgbw_service.methods.register(MethodInfo(...)) when imported or called)"
            )
    except Exception as exc:  # whatever a third-party import raises: leave that plugin out
        added = tuple(n for n in _REGISTRY if n not in before)
        for name in added:
            del _REGISTRY[name]
            _PLUGIN_OF.pop(name, None)
        cause = str(exc) if isinstance(exc, _RefusedError) else f"{type(exc).__name__}: {exc}"
        _FAILED.append(PluginFailure(ep.name, plugin, cause, added))
        print(f"rgbw: warning: method {plugin} failed to load, left out: {cause}", file=sys.stderr)
    finally:
        _loading = None


def _plugin_order(ep: EntryPoint) -> tuple[str, str, str]:
    return (ep.name, ep.dist.name if ep.dist is not None else "", ep.value)


def _load() -> None:
    global _loaded
    if not _loaded:
        for name in METHOD_MODULES:
            importlib.import_module(name)
        _loaded = True  # the built-ins are in, whatever the plugins do
        for ep in sorted(entry_points(group=ENTRY_POINT_GROUP), key=_plugin_order):
            _load_plugin(ep)


def available() -> dict[str, MethodInfo]:
    """All registered methods by name, in registration order (built-ins, then plugins)."""
    _load()
    return dict(_REGISTRY)


def failed_plugins() -> tuple[PluginFailure, ...]:
    """The plugins of ``rgbw.methods`` that failed to load, in load order."""
    _load()
    return tuple(_FAILED)


def get(name: str, *, flag: str = "--method") -> MethodInfo:
    """The method ``name``; an unknown name raises InputError naming ``flag`` (and the plugin
    that failed to load, when one would have provided it or may have)."""
    methods = available()
    if name in methods:
        return methods[name]
    for f in _FAILED:
        if name == f.entry_point or name in f.names:
            raise InputError(
                f"{flag}: method {name!r} comes from {f.plugin}, which failed to load: {f.cause}"
            )
    known = ", ".join(methods) or "none yet"
    broken = "".join(f"; {f.plugin} failed to load and may provide it: {f.cause}" for f in _FAILED)
    raise InputError(f"{flag}: unknown method {name!r} (known: {known}){broken}")


def build(name: str, site: Site, model: Path | None, *, flag: str = "--method") -> Localizer:
    """Build method ``name`` for ``site``; ``model`` is required when the method needs one.
    ``flag`` is the command-line flag that named the method (for error messages)."""
    info = get(name, flag=flag)
    if info.needs_model and model is None:
        raise InputError(f"--model: method {name!r} needs a fitted model (rgbw calibrate)")
    return info.factory(site, model)
