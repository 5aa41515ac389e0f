"""Device-assignment accuracy (paper Table 3).

At each anchor point a method assigns some devices to people (tracklets). A (device, anchor)
pair is correct when the assigned person is the device's true carrier at that time.

    accuracy = #correct (device, anchor) pairs / #(device, anchor) pairs

A device left unassigned at an anchor counts as a wrong pair: the metric is over every device
heard at the anchor, not only over the ones a method chose to assign.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class AnchorAssignment:
    """One anchor point: ``t`` (UNIX ms), the devices heard, and a method's assignment
    device → person id (a device may be missing from ``assigned`` or map to None), with the
    confidence the method gave each answer (``confidence``, when it reports one) and, for the
    devices whose carrier is in view, how far the answer's position is from the carrier
    (``distance_m``, metres; inf for a device left unassigned)."""

    t: int
    devices: tuple[str, ...]
    assigned: Mapping[str, int | None]
    confidence: Mapping[str, float] = field(default_factory=dict)
    distance_m: Mapping[str, float] = field(default_factory=dict)


def assignment_accuracy(
    anchors: Iterable[AnchorAssignment],
    carrier: Mapping[str, int],
    *,
    first_heard: Mapping[str, int] | None = None,
    after_ms: int = 0,
    assigned_only: bool = False,
) -> tuple[float, int]:
    """Share of correct (device, anchor) pairs and the number of pairs counted.

    Parameters
    ----------
    anchors : the anchor points with each method assignment
    carrier : device → the person id that truly carries it
    first_heard : device → UNIX ms it was first heard; with ``after_ms`` only the pairs at
        least ``after_ms`` after that moment count (``accuracy_after_10s`` uses 10 000)
    assigned_only : only the pairs where the device was put on a person (:func:`scored_pairs`)
    """
    good = total = 0
    pairs = scored_pairs(
        anchors, carrier, first_heard=first_heard, after_ms=after_ms, assigned_only=assigned_only
    )
    for a, dev in pairs:
        total += 1
        good += int(a.assigned.get(dev) == carrier[dev])
    return (good / total if total else float("nan")), total


def share_within(
    anchors: Iterable[AnchorAssignment],
    carrier: Mapping[str, int],
    *,
    radius_m: float = 1.0,
    first_heard: Mapping[str, int] | None = None,
    after_ms: int = 0,
) -> tuple[float, int]:
    """Share of the scored (device, anchor) pairs with a ``distance_m`` (the carrier in view)
    whose answer lies within ``radius_m`` of the carrier, and the number of such pairs: where
    an LBS consumer would place the phone, right person or not (a neighbour's track may be
    near). An unassigned device is never within."""
    near = total = 0
    for a, dev in scored_pairs(anchors, carrier, first_heard=first_heard, after_ms=after_ms):
        d = a.distance_m.get(dev)
        if d is None:
            continue
        total += 1
        near += int(d <= radius_m)
    return (near / total if total else float("nan")), total


def uncarried_on_person(
    anchors: Iterable[AnchorAssignment], carrier: Mapping[str, int]
) -> tuple[float, int]:
    """Share of the (anchor, device) pairs of devices that nobody in the area carries (a phone
    heard from outside, ``rgbw simulate --outsiders``) at which the method put the device on a
    person: a phantom identity an LBS consumer would take for that person's. The number of such
    pairs too (share NaN without any)."""
    bad = total = 0
    for a in anchors:
        for dev in a.devices:
            if dev in carrier:
                continue
            total += 1
            bad += int(a.assigned.get(dev) is not None)
    return (bad / total if total else float("nan")), total


def scored_pairs(
    anchors: Iterable[AnchorAssignment],
    carrier: Mapping[str, int],
    *,
    first_heard: Mapping[str, int] | None = None,
    after_ms: int = 0,
    assigned_only: bool = False,
) -> Iterator[tuple[AnchorAssignment, str]]:
    """The (anchor, device) pairs the metrics count: devices with a known carrier, heard at
    least ``after_ms`` before the anchor (when ``first_heard`` is given). ``assigned_only``:
    only those where the device was put on a person, the answers an identity payload
    publishes."""
    for a in anchors:
        for dev in a.devices:
            if dev not in carrier:
                continue
            if first_heard is not None and a.t - first_heard.get(dev, a.t) < after_ms:
                continue
            if assigned_only and a.assigned.get(dev) is None:
                continue
            yield a, dev


def confidence_calibration(
    anchors: Iterable[AnchorAssignment],
    carrier: Mapping[str, int],
    *,
    first_heard: Mapping[str, int] | None = None,
    after_ms: int = 0,
    bins: int = 10,
    assigned_only: bool = False,
) -> tuple[float, float, int]:
    """How well the reported confidences match how often the answers are right.

    Over the scored (device, anchor) pairs that have a confidence: the mean confidence, the
    expected calibration error ECE = Σ_b (n_b / n) |accuracy_b − mean confidence_b| over
    ``bins`` equal bins of [0, 1], and the number of pairs (nan, nan, 0 without any).
    ``assigned_only``: only the pairs where the device was put on a person, the answers an
    identity payload publishes (an unassigned device's confidence is P(∅), and counts as wrong).
    """
    conf: list[float] = []
    right: list[bool] = []
    pairs = scored_pairs(
        anchors, carrier, first_heard=first_heard, after_ms=after_ms, assigned_only=assigned_only
    )
    for a, dev in pairs:
        if dev in a.confidence:
            conf.append(a.confidence[dev])
            right.append(a.assigned.get(dev) == carrier[dev])
    if not conf:
        return float("nan"), float("nan"), 0
    c, r = np.asarray(conf, dtype=float), np.asarray(right, dtype=float)
    which = np.minimum((c * bins).astype(int), bins - 1)
    ece = 0.0
    for b in np.unique(which):
        m = which == b
        ece += m.sum() / len(c) * abs(r[m].mean() - c[m].mean())
    return float(c.mean()), float(ece), len(c)
