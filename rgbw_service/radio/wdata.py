"""The W data the pipeline gives per frame: :class:`DeviceW` per device, :class:`FrameW` per
frame (rings, ring images, W-only positions; paper §3, Eq. 7)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from rgbw_service.radio.rings import Ring

POSITION_RADIUS_M = 2.2
"""The radius around a device's W-only position (``DeviceW.position``) that holds the device
with 95 % probability, metres: published as the radio payload's ``error_m``. Measured on
simulated indoor scenes: 95th percentile of the error at the devices' new samples 2.20 m on
the tuning seeds 500–503 (2 and 12 people, 7 473 samples); on the held-out seeds 1000–1002 at
2, 6 and 12 people 95.2 % of 8 376 samples lie within it (per scene 88.6–100 %, lower at
12 people), outdoors 98.1 %. The intersection's own size (``error_m`` below) does not
predict the error (correlation −0.06), so the radius is one number (docs/radio.md, "The W-only
position")."""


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
