"""Localization methods behind one contract (:mod:`.base`) and a registry (:mod:`.registry`)."""

from rgbw_service.methods.base import Localizer, MethodInfo
from rgbw_service.methods.registry import available, build, get, register

__all__ = ["Localizer", "MethodInfo", "available", "build", "get", "register"]
