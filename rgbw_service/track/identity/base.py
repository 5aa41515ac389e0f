"""What the identity models read: a device's W observation at one frame.

:class:`WObservation` is structural, so that the radio pipeline's ``DeviceW`` (device id, the
clean antennas' rings, the ring-intersection centre of mass) is accepted as it is, and tests can
pass small stand-ins.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol

from rgbw_service.radio.rings import Ring


class WObservation(Protocol):
    """One device's W data at a frame."""

    @property
    def device(self) -> str: ...

    @property
    def rings(self) -> tuple[Ring, ...]:
        """Rings of the clean antennas (paper §3)."""
        ...

    @property
    def position(self) -> tuple[float, float] | None:
        """Centre of mass of the intersecting rings, metres (None: fewer than 2 rings)."""
        ...


@dataclass(frozen=True)
class Observation:
    """A plain :class:`WObservation` (tests, replay)."""

    device: str
    rings: tuple[Ring, ...]
    position: tuple[float, float] | None = None


@dataclass(frozen=True)
class DeviceAssignment:
    """A method's answer for one device at one frame: its ``track`` (None: unassigned) and the
    posterior probability of that answer (``confidence``, 1.0 for the anchor methods)."""

    track: int | None
    confidence: float


Assignments = Mapping[str, DeviceAssignment]
