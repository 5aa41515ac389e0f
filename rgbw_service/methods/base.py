"""The contract of a localization method, as run by ``rgbw eval`` and the live service.

A method is built once per recording or session by its factory, from the site and (for the
methods that need one) the path of a fitted radio model (``rgbw calibrate``), and is then fed
the frames in time order. It may keep state between frames (temporal features, warm starts).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from rgbw_service.site.model import Site
from rgbw_service.stream.frames import FrameBundle


class Localizer(Protocol):
    """Something that turns a frame bundle into ground-plane detections."""

    def localize(self, frame: FrameBundle) -> np.ndarray:
        """Detections of this frame: ndarray of shape (k, 2), metres, in the world frame."""
        ...


Factory = Callable[[Site, Path | None], Localizer]


@dataclass(frozen=True)
class MethodInfo:
    """A registered method: its ``--method`` name, a one-line summary, whether it needs
    ``--model``, and the factory ``(site, model_path) -> Localizer``."""

    name: str
    summary: str
    needs_model: bool
    factory: Factory
    family: str = "other"  # "RGB only", "W only", "RGB-W" (Table 1's groups)
