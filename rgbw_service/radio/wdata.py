"""The W data the pipeline gives per frame: :class:`DeviceW` per device, :class:`FrameW` per
frame (rings, ring images, W-only positions; paper §3, Eq. 7)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from rgbw_service.radio.rings import Ring


@dataclass(frozen=True)
class DeviceW:
    """The W data of one device at one frame.

    Attributes
    ----------
    device : device id
    rings : the rings of its clean antennas (may be empty)
    image : uint8 ndarray of shape (ny, nx), the pixel-wise sum of ``rings``
    position : W-only position (x, y), metres: centre of mass of the ring intersection, or
        None with fewer than two rings
    error_m : weighted RMS size of that intersection, metres (None without a position)
    radii : antenna → the radius the ring is drawn around (r̂, or r when uncorrected)
    """

    device: str
    rings: tuple[Ring, ...]
    image: np.ndarray
    position: tuple[float, float] | None
    error_m: float | None
    radii: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class FrameW:
    """The W data of a frame: every device heard in the window and W of Eq. 7.

    ``image`` is a float32 ndarray of shape (ny, nx), the sum of the devices' images.
    """

    t: int
    devices: tuple[DeviceW, ...]
    image: np.ndarray
