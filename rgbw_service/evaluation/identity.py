"""Device-assignment accuracy (paper Table 3).

At each anchor point a method assigns some devices to people (tracklets). A (device, anchor)
pair is correct when the assigned person is the device's true carrier at that time.

    accuracy = #correct (device, anchor) pairs / #(device, anchor) pairs

A device left unassigned at an anchor counts as a wrong pair: the metric is over every device
heard at the anchor, not only over the ones a method chose to assign.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass


@dataclass(frozen=True)
class AnchorAssignment:
    """One anchor point: ``t`` (UNIX ms), the devices heard, and a method's assignment
    device → person id (a device may be missing from ``assigned`` or map to None)."""

    t: int
    devices: tuple[str, ...]
    assigned: Mapping[str, int | None]


def assignment_accuracy(
    anchors: Iterable[AnchorAssignment],
    carrier: Mapping[str, int],
    *,
    first_heard: Mapping[str, int] | None = None,
    after_ms: int = 0,
) -> tuple[float, int]:
    """Share of correct (device, anchor) pairs and the number of pairs counted.

    Parameters
    ----------
    anchors : the anchor points with each method assignment
    carrier : device → the person id that truly carries it
    first_heard : device → UNIX ms it was first heard; with ``after_ms`` only the pairs at
        least ``after_ms`` after that moment count (``accuracy_after_10s`` uses 10 000)
    """
    good = total = 0
    for a in anchors:
        for dev in a.devices:
            if dev not in carrier:
                continue
            if first_heard is not None and a.t - first_heard.get(dev, a.t) < after_ms:
                continue
            total += 1
            good += int(a.assigned.get(dev) == carrier[dev])
    return (good / total if total else float("nan")), total
