"""The live service ``rgbw-serve``: fuser, localizer worker, publishers, queryables."""

from rgbw_service.serve.engine import LocalizerEngine
from rgbw_service.serve.latest import LatestSlot
from rgbw_service.serve.service import Engine, Service

__all__ = ["Engine", "LatestSlot", "LocalizerEngine", "Service"]
