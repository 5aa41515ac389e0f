"""Registry of the localization methods that ``rgbw eval --method NAME`` knows.

Method modules call :func:`register` at import time; the registry imports the modules listed in
``METHOD_MODULES`` the first time it is asked, so the CLI lists exactly what is installed.
"""

from __future__ import annotations

import importlib
from pathlib import Path

from rgbw_service.errors import InputError
from rgbw_service.methods.base import Localizer, MethodInfo
from rgbw_service.site.model import Site

METHOD_MODULES: tuple[str, ...] = ("rgbw_service.radio.methods", "rgbw_service.localize.methods")

_REGISTRY: dict[str, MethodInfo] = {}
_loaded = False


def register(info: MethodInfo) -> None:
    if info.name in _REGISTRY and _REGISTRY[info.name] is not info:
        raise ValueError(f"method {info.name!r} registered twice")
    _REGISTRY[info.name] = info


def _load() -> None:
    global _loaded
    if not _loaded:
        for name in METHOD_MODULES:
            importlib.import_module(name)
        _loaded = True


def available() -> dict[str, MethodInfo]:
    """All registered methods by name, in registration order."""
    _load()
    return dict(_REGISTRY)


def get(name: str, *, flag: str = "--method") -> MethodInfo:
    """The method ``name``; an unknown name raises InputError naming ``flag``."""
    methods = available()
    if name not in methods:
        known = ", ".join(methods) or "none yet"
        raise InputError(f"{flag}: unknown method {name!r} (known: {known})")
    return methods[name]


def build(name: str, site: Site, model: Path | None, *, flag: str = "--method") -> Localizer:
    """Build method ``name`` for ``site``; ``model`` is required when the method needs one.
    ``flag`` is the command-line flag that named the method (for error messages)."""
    info = get(name, flag=flag)
    if info.needs_model and model is None:
        raise InputError(f"--model: method {name!r} needs a fitted model (rgbw calibrate)")
    return info.factory(site, model)
