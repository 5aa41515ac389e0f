"""Offline frame synchronisation: each foreground frame with the RSS samples of its window.

This is the core the live fuser shares (the live one adds waiting for late samples). A frame
captured at ``t`` is bundled with every RSS sample whose capture time lies in the window
``(t − window_ms, t]``: causal, so that offline results equal what a live service can know.

A window holds one sample per (device, t), with one reading per antenna: samples of the same
device and capture time (one advertisement heard by several gateways, each publishing its own
reading) are merged into one, and a reading — a (device, t, antenna) — seen again (a retried
publish) is left out, its first value kept; as the live :class:`~rgbw_service.stream.fuser.Fuser`
does.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field

import numpy as np

from rgbw_service.wire.codec import FgFrame, Message, RssSample

DEFAULT_WINDOW_MS = 1000


@dataclass(frozen=True)
class FrameBundle:
    """One camera frame and the W data of its window.

    Attributes
    ----------
    t : capture time of the frame, UNIX ms
    camera : camera id
    mask : bool ndarray of shape (height, width), the foreground F
    rss : the RSS samples with capture time in (t − window_ms, t], in time order
    window_ms : the window length used
    """

    t: int
    camera: str
    mask: np.ndarray
    rss: tuple[RssSample, ...] = field(default=())
    window_ms: int = DEFAULT_WINDOW_MS

    @property
    def devices(self) -> tuple[str, ...]:
        """Device ids heard in the window, sorted (N of Algorithm 1 is their number)."""
        return tuple(sorted({s.device for s in self.rss}))


def bundle_frames(
    messages: Iterable[Message],
    *,
    window_ms: int = DEFAULT_WINDOW_MS,
    camera: str | None = None,
) -> Iterator[FrameBundle]:
    """Bundle a time-ordered message stream into frames.

    Parameters
    ----------
    messages : FgFrame and RssSample objects in non-decreasing capture time (samples of one
        device and time are merged, repeated readings left out; see the module docstring)
    window_ms : length of the RSS window before each frame, ms (> 0)
    camera : only frames of this camera (None: frames of every camera)
    """
    if window_ms <= 0:
        raise ValueError(f"window_ms: expected a positive number of ms, got {window_ms}")
    recent: deque[RssSample] = deque()
    # A frame is held until a message later than it arrives (or the stream ends), so that
    # samples stamped with exactly the frame's time are in its window whatever their order.
    held: deque[FgFrame] = deque()
    # The samples of the latest capture time, one per device, merged until a message of
    # another time arrives (input is in time order, so no sample of that time comes after).
    group: dict[str, dict[str, float]] = {}
    group_t = 0

    def commit() -> None:
        recent.extend(RssSample(t=group_t, device=d, rss=r) for d, r in group.items())
        group.clear()

    def flush(upto: float) -> Iterator[FrameBundle]:
        while held and held[0].t < upto:
            f = held.popleft()
            while recent and recent[0].t <= f.t - window_ms:
                recent.popleft()
            in_window = tuple(s for s in recent if s.t <= f.t)
            yield FrameBundle(
                t=f.t, camera=f.camera, mask=f.mask, rss=in_window, window_ms=window_ms
            )

    for msg in messages:
        if group and msg.t != group_t:
            commit()
        yield from flush(msg.t)
        if isinstance(msg, RssSample):
            group_t = msg.t
            readings = group.setdefault(msg.device, {})
            for a, v in msg.rss.items():
                readings.setdefault(a, v)
        elif isinstance(msg, FgFrame) and (camera is None or msg.camera == camera):
            held.append(msg)
    commit()
    yield from flush(float("inf"))
