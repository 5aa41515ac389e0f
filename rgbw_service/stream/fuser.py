"""Live frame synchronisation: the offline bundling of :mod:`.frames` plus a bounded wait.

Messages arrive over the network out of order and late. The fuser holds each foreground frame
for ``wait_ms`` of arrival time so that RSS samples of its window ``(t − window_ms, t]`` that
are still in flight can join it, then releases it. Nothing is dropped silently; every message
that is not used as it should be is counted by reason:

- ``duplicate_rss`` / ``duplicate_frames``: an RSS sample all of whose readings — a reading
  is a (device, t, antenna) — or a frame whose (camera, t) were seen among the last 50 000
  readings and frames (:class:`~rgbw_service.stream.recent.RecentKeys`: fixed memory), e.g. a
  retried publish; dropped. ``duplicate_readings``: the readings seen before of a sample that
  brings new ones too; those left out, the new ones kept.
- ``merged_rss``: a sample of a (device, t) already held, with other antennas (the gateway
  case: one advertisement heard by several gateways, each publishing its own reading); its
  readings are added to the held sample, so that a window holds one sample per (device, t)
  with one reading per antenna, as :func:`~rgbw_service.stream.frames.bundle_frames` does.
  Counted in ``rss`` too.
- ``late_rss``: a sample that would have belonged to the window of a frame already released;
  it is kept for the frames still to come, and counted.
- ``late_frames``: a frame older than one already released (the worker is always given the
  newest frames); dropped.
- ``expired_rss``: a sample too old for any frame still to come (older than the newest
  released frame's window, or, while no frame comes, more than ``window_ms + skew_ms`` older
  than the camera's timeline, see below); dropped. A sample taken in (and counted in ``rss``)
  that no frame came for before it became that old (a camera down) is forgotten, and counted
  here too.
- ``future_rss``: a sample stamped more than ``skew_ms`` after the camera's timeline (a phone
  or gateway whose clock is ahead); dropped, as no frame could use it before its time.
- ``clock_steps``: a frame more than ``skew_ms`` older than its camera's newest released frame
  (the camera's clock was stepped back, e.g. by NTP): the frames still held of the old time are
  released at once and the camera's time starts again at this frame, instead of every frame
  being late until the clock is back where it was; or a frame whose capture time jumped more
  than ``skew_ms`` ahead of the arrival clock (the camera's clock stepped forward).

The devices of the samples counted as late, expired on arrival or future are noted in
``clocks`` (:class:`~rgbw_service.stream.clocks.ClockWatch`), with how far their capture time
was from the camera's timeline: the status names a gateway whose clock is off.

**The camera's timeline.** Arrival minus capture time of each camera's newest frame is its
offset; the capture time a frame arriving now would carry is the arrival clock minus that
offset (before the first frame: minus the median delay of the recent RSS samples). Samples more
than ``skew_ms`` ahead of it or more than ``window_ms + skew_ms`` behind it can join no frame
to come; so the buffer stays bounded while a camera is down for minutes, and a phone whose
clock is hours ahead does not fill it. (A replay at ``--speed`` X runs capture time X times as
fast as the arrival clock: during a pause of the camera longer than about ``skew_ms / X``, a
fast replay drops samples as future, a slow one as expired.)

**Adaptive wait** (on by default). ``wait_ms`` is a bound, not a delay every frame pays: the
fuser measures how late RSS samples arrive (arrival − capture time, over the last
``delay_history`` samples whose clock is plausible: within ``skew_ms`` ahead and ``window_ms +
skew_ms`` behind the camera's timeline) and holds a frame only until a sample captured at the
frame's time would have arrived with that delay's ``delay_quantile`` (plus ``margin_ms``), never
longer than ``wait_ms``. The frame's own transport delay is subtracted (a frame that arrived
late has already waited), so device and camera clock offsets cancel when phones and cameras are
synchronised, as the paper's were (§6.1). Until ``min_history`` samples were seen, frames wait
the full ``wait_ms``. A sample later than the estimate is counted as ``late_rss`` and used for
the next frames, exactly as with a fixed wait.

The fuser is pure: no threads, no clock of its own (arrival times are passed in), so it is
tested deterministically and shared by the live service and replay tests.
"""

from __future__ import annotations

import bisect
from collections import Counter, deque
from dataclasses import dataclass

import numpy as np

from rgbw_service.errors import InputError
from rgbw_service.stream.clocks import ClockWatch
from rgbw_service.stream.frames import DEFAULT_WINDOW_MS, FrameBundle
from rgbw_service.stream.recent import RecentKeys
from rgbw_service.wire.codec import FgFrame, Message, RssSample

DEFAULT_WAIT_MS = 150
DEFAULT_SKEW_MS = 10_000
"""Clock differences beyond this between a camera and the phones, or a camera and itself, are
clock faults (see the module docstring), ms."""
_DEDUP_MEMORY = 50_000


@dataclass
class _Held:
    frame: FgFrame
    release_at: int


class Fuser:
    """Align frames with the RSS samples of their window, waiting at most ``wait_ms``.

    Parameters
    ----------
    window_ms : length of the RSS window before each frame, ms
    wait_ms : how long (arrival time) a frame waits for late samples, ms (≥ 0)
    camera : only frames of this camera are bundled (None: all cameras, each on its own)
    adaptive : hold frames only as long as measured RSS delays require (see the module
        docstring); False: every frame waits ``wait_ms``
    delay_quantile, margin_ms, delay_history, min_history : the adaptive wait's estimate
    skew_ms : the largest clock difference taken as normal, ms (> 0; see the module docstring)
    """

    def __init__(
        self,
        *,
        window_ms: int = DEFAULT_WINDOW_MS,
        wait_ms: int = DEFAULT_WAIT_MS,
        camera: str | None = None,
        adaptive: bool = True,
        delay_quantile: float = 0.999,
        margin_ms: int = 5,
        delay_history: int = 4000,
        min_history: int = 50,
        skew_ms: int = DEFAULT_SKEW_MS,
    ) -> None:
        if window_ms <= 0:
            raise InputError(f"window_ms: expected a positive number of ms, got {window_ms}")
        if wait_ms < 0:
            raise InputError(f"wait_ms: expected 0 or more ms, got {wait_ms}")
        if not 0.5 <= delay_quantile <= 1.0:
            raise InputError(f"delay_quantile: expected a value in [0.5, 1], got {delay_quantile}")
        if skew_ms <= 0:
            raise InputError(f"skew_ms: expected a positive number of ms, got {skew_ms}")
        self.window_ms = window_ms
        self.wait_ms = wait_ms
        self.camera = camera
        self.adaptive = adaptive
        self.delay_quantile = delay_quantile
        self.margin_ms = margin_ms
        self.min_history = min_history
        self.skew_ms = skew_ms
        self._delays: deque[int] = deque(maxlen=delay_history)  # arrival − t, may be < 0
        self._delay_estimate: int | None = None
        self._rss_offset: int | None = None  # median of ``_delays``
        self._offset: dict[str, int] = {}  # camera → arrival − t of its newest frame taken in
        self._now: int | None = None  # the last arrival time given
        self._delays_since_estimate = 0
        self.counters: Counter[str] = Counter()
        self.clocks = ClockWatch()  # whose samples were late, expired or future (the status)
        self._rss: list[tuple[int, int, RssSample]] = []  # sorted by (t, arrival seq)
        self._seq = 0
        self._held: list[_Held] = []  # sorted by frame t
        self._released_t: dict[str, int] = {}  # camera → t of the newest released frame
        # the last _DEDUP_MEMORY frame and reading keys, in memory allocated here once (a dict
        # used as a FIFO would rebuild its table every few minutes, see .recent)
        self._seen = RecentKeys(_DEDUP_MEMORY)

    # -- input ----------------------------------------------------------------------------------
    def _duplicate(self, *key: str | int) -> bool:
        return not self._seen.add(key)

    def push(self, msg: Message, arrival_ms: int) -> list[FrameBundle]:
        """Add a message that arrived at ``arrival_ms``; return the frames now ready."""
        self._now = arrival_ms
        out: list[FrameBundle] = []
        if isinstance(msg, RssSample):
            timeline = self._timeline(arrival_ms)  # once per sample: both uses below
            if self._plausible(msg.t, timeline):  # a phone's wrong clock is not a delay
                self._note_delay(arrival_ms - msg.t)
            self._push_rss(msg, arrival_ms, timeline)
        elif self.camera is None or msg.camera == self.camera:
            out = self._push_frame(msg, arrival_ms)
        else:
            self.counters["other_camera_frames"] += 1
        return out + self.poll(arrival_ms)

    def _push_rss(self, s: RssSample, arrival_ms: int, timeline: tuple[int, int] | None) -> None:
        # One key per reading (the time last: see .recent on why keys of one name never collide)
        new = {a: v for a, v in s.rss.items() if ("rss", s.device, a, s.t) not in self._seen}
        floor = self._floor(arrival_ms)
        # how far the sample's clock is from the camera's (negative: behind), for the status
        offset = None if timeline is None else s.t - timeline[1]
        if new and floor is not None and s.t <= floor:
            self.counters["expired_rss"] += 1
            self.clocks.note(s.device, "expired", offset, arrival_ms)
            return
        if new and timeline is not None and s.t > timeline[1] + self.skew_ms:
            self.counters["future_rss"] += 1
            self.clocks.note(s.device, "future", offset, arrival_ms)
            return
        # remembered only once taken: a sample dropped above and sent again is no duplicate
        for a in new:
            self._seen.add(("rss", s.device, a, s.t))
        held = self._held_sample(s.device, s.t)
        if held is not None:  # readings still held whose keys the filter has forgotten
            new = {a: v for a, v in new.items() if a not in self._rss[held][2].rss}
        if not new:
            self.counters["duplicate_rss"] += 1
            return
        if len(new) < len(s.rss):
            self.counters["duplicate_readings"] += len(s.rss) - len(new)
        if any(s.t <= t for t in self._released_t.values()):
            # Frames after it were already released without it; later frames still get it.
            self.counters["late_rss"] += 1
            self.clocks.note(s.device, "late", offset, arrival_ms)
        self.counters["rss"] += 1
        if held is not None:
            # A new sample object: bundles already released keep the one they were given.
            t, seq, old = self._rss[held]
            self._rss[held] = (t, seq, RssSample(t=t, device=old.device, rss={**old.rss, **new}))
            self.counters["merged_rss"] += 1
            return
        if len(new) < len(s.rss):
            s = RssSample(t=s.t, device=s.device, rss=new)
        self._seq += 1
        bisect.insort(self._rss, (s.t, self._seq, s), key=lambda e: (e[0], e[1]))

    def _plausible(self, t: int, timeline: tuple[int, int] | None) -> bool:
        """Whether a sample at ``t`` is within the clock range the camera's ``timeline``
        (:meth:`_timeline`) allows (``skew_ms`` ahead, ``window_ms + skew_ms`` behind): only
        those delays feed the adaptive wait, so one phone whose clock is minutes slow does not
        make every frame wait the whole ``wait_ms`` (its samples are dropped and counted as
        expired)."""
        if timeline is None:
            return True
        lo, hi = timeline
        return lo - self.window_ms - self.skew_ms <= t <= hi + self.skew_ms

    def _held_sample(self, device: str, t: int) -> int | None:
        """The index in the buffer of the sample of ``device`` at ``t`` (None: none is held)."""
        i = bisect.bisect_left(self._rss, t, key=lambda e: e[0])
        while i < len(self._rss) and self._rss[i][0] == t:
            if self._rss[i][2].device == device:
                return i
            i += 1
        return None

    def _note_delay(self, delay_ms: int) -> None:
        # kept signed for the median (the timeline before the first frame); clipped at 0 for
        # the quantile (a phone whose clock is ahead has no negative delay)
        self._delays.append(min(max(int(delay_ms), -(2**62)), 2**62))
        self._delays_since_estimate += 1
        due = self._delays_since_estimate >= 50 or self._delay_estimate is None
        if due and len(self._delays) >= self.min_history:
            arr = np.fromiter(self._delays, dtype=np.int64)
            self._rss_offset = int(np.median(arr))
            q = np.quantile(np.maximum(arr, 0), self.delay_quantile)
            self._delay_estimate = int(np.ceil(q))
            self._delays_since_estimate = 0

    @property
    def rss_delay_ms(self) -> int | None:
        """The current estimate of the RSS delay quantile, ms (None before enough samples)."""
        return self._delay_estimate

    def hold_ms(self, frame_delay_ms: int) -> int:
        """How long a frame that arrived ``frame_delay_ms`` after its capture is held, ms."""
        if not self.adaptive or self._delay_estimate is None:
            return self.wait_ms
        need = self._delay_estimate - max(frame_delay_ms, 0) + self.margin_ms
        return int(min(self.wait_ms, max(need, 0)))

    @property
    def next_release(self) -> int | None:
        """Arrival-clock time at which the next held frame is due (None when none is held)."""
        return min((h.release_at for h in self._held), default=None)

    def _push_frame(self, f: FgFrame, arrival_ms: int) -> list[FrameBundle]:
        """Take a frame in; returns the frames of its camera's old time if its clock stepped
        back (see ``clock_steps`` in the module docstring)."""
        out: list[FrameBundle] = []
        if self._duplicate("fg", f.camera, f.t):
            self.counters["duplicate_frames"] += 1
            return out
        last = self._released_t.get(f.camera)
        offset = self._offset.get(f.camera)
        if last is not None and f.t <= last:
            if last - f.t <= self.skew_ms:
                self.counters["late_frames"] += 1
                return out
            self.counters["clock_steps"] += 1
            held = [h for h in self._held if h.frame.camera == f.camera]
            self._held = [h for h in self._held if h.frame.camera != f.camera]
            out = [self._bundle(h.frame) for h in held]
            del self._released_t[f.camera]
        elif offset is not None and arrival_ms - f.t < offset - self.skew_ms:
            self.counters["clock_steps"] += 1
        self._offset[f.camera] = arrival_ms - f.t
        self.counters["frames"] += 1
        hold = self.hold_ms(arrival_ms - f.t)
        bisect.insort(self._held, _Held(f, arrival_ms + hold), key=lambda h: h.frame.t)
        return out

    # -- output ---------------------------------------------------------------------------------
    def poll(self, now_ms: int) -> list[FrameBundle]:
        """Release the frames whose wait is over at ``now_ms`` (in capture-time order)."""
        self._now = now_ms
        out: list[FrameBundle] = []
        # A frame is released once its wait is over; frames before it (in capture time) go
        # with it, so output stays in time order.
        ready = [i for i, h in enumerate(self._held) if h.release_at <= now_ms]
        if ready:
            cut = ready[-1] + 1
            for h in self._held[:cut]:
                out.append(self._bundle(h.frame))
            del self._held[:cut]
        self._prune(now_ms)  # also while no frame comes (a camera down)
        return out

    def flush(self) -> list[FrameBundle]:
        """Release every held frame (end of stream)."""
        out = [self._bundle(h.frame) for h in self._held]
        self._held.clear()
        self._prune(self._now)
        return out

    def _bundle(self, f: FgFrame) -> FrameBundle:
        self._released_t[f.camera] = max(f.t, self._released_t.get(f.camera, f.t))
        lo = bisect.bisect_right(self._rss, f.t - self.window_ms, key=lambda e: e[0])
        hi = bisect.bisect_right(self._rss, f.t, key=lambda e: e[0])
        rss = tuple(e[2] for e in self._rss[lo:hi])
        self.counters["released_frames"] += 1
        return FrameBundle(t=f.t, camera=f.camera, mask=f.mask, rss=rss, window_ms=self.window_ms)

    def _timeline(self, now_ms: int | None) -> tuple[int, int] | None:
        """The lowest and highest capture time a frame arriving at ``now_ms`` would carry, over
        the cameras (the arrival clock minus each camera's offset; before the first frame,
        minus the RSS samples' median delay); None while neither is known."""
        offsets = list(self._offset.values())
        if not offsets and self._rss_offset is not None:
            offsets = [self._rss_offset]
        if now_ms is None or not offsets:
            return None
        return now_ms - max(offsets), now_ms - min(offsets)

    def _floor(self, now_ms: int | None) -> int | None:
        """Samples at or before this time can join no frame still to come (None: all can).

        A frame still to come is either held (t ≥ the oldest held) or not yet arrived, and then
        newer than its camera's last released frame (older ones are dropped as late) and not
        more than ``skew_ms`` older than its camera's timeline (the camera's clock stepped).
        """
        candidates = [h.frame.t for h in self._held[:1]]
        if now_ms is None:
            candidates += [t + 1 for t in self._released_t.values()]
        else:  # every camera released has an offset (set when its frames were taken in)
            offsets = self._offset or ({} if self._rss_offset is None else {"": self._rss_offset})
            for cam, offset in offsets.items():
                soonest = now_ms - offset - self.skew_ms
                if cam in self._released_t:
                    soonest = max(soonest, self._released_t[cam] + 1)
                candidates.append(soonest)
        if not candidates:
            return None
        return min(candidates) - self.window_ms

    def _prune(self, now_ms: int | None) -> None:
        """Forget samples no frame still to come can use; those newer than every frame released
        were in no frame's window (no frame came for them: a camera down) and count as
        ``expired_rss``."""
        floor = self._floor(now_ms)
        if floor is None or not self._rss or self._rss[0][0] > floor:
            return
        cut = bisect.bisect_right(self._rss, floor, key=lambda e: e[0])
        newest = max(self._released_t.values(), default=None)
        used = (
            0
            if newest is None
            else bisect.bisect_right(self._rss, newest, 0, cut, key=lambda e: e[0])
        )
        if cut > used:
            self.counters["expired_rss"] += cut - used
        del self._rss[:cut]

    @property
    def pending(self) -> int:
        """Frames held, waiting."""
        return len(self._held)

    @property
    def held_rss(self) -> int:
        """RSS samples held for the frames to come."""
        return len(self._rss)
