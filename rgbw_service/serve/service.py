"""The live service's core, without Zenoh: ingest → fuser → newest-frame slot → engine → outputs.

Two worker threads, no work in the transport's callbacks:

- the **ingest** thread drains the input queue (which transport callbacks only append to),
  decodes and checks each message (counting every invalid one by reason), feeds the
  :class:`~rgbw_service.stream.fuser.Fuser` and puts released frames in a
  :class:`~rgbw_service.serve.latest.LatestSlot`;
- the **compute** thread takes the newest frame, runs the engine (localization, tracking,
  identity) and publishes occupancy, identity and radio payloads through a
  :class:`~rgbw_service.transport.publisher.Publisher`.

The last outputs are kept, ready-serialised, for the state queryables; :meth:`Service.snapshot`
gives the counters for the status queryable. Everything here runs on an in-memory bus in tests.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections import Counter, deque
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np

from rgbw_service.errors import InputError, PayloadError
from rgbw_service.serve.device_state import LastPerDevice
from rgbw_service.serve.latest import LatestSlot
from rgbw_service.serve.selfcal import SelfCalibration
from rgbw_service.site.model import Site
from rgbw_service.stream.frames import DEFAULT_WINDOW_MS, FrameBundle
from rgbw_service.stream.fuser import DEFAULT_SKEW_MS, DEFAULT_WAIT_MS, Fuser
from rgbw_service.transport.publisher import Publisher
from rgbw_service.wire import codec, keys
from rgbw_service.wire.codec import FgFrame, PersonOut, RadioOut, RssSample

DEFAULT_IDENTITY_TTL_MS = 3_600_000
"""How long the identity state keeps a device after its last update (1 h)."""
HEALTH_WINDOW_MS = 300_000
"""The status says ``"degraded"`` while the last engine, compute or ingest error is at most this
old (by ``clock_ms``), ms: one transient error does not mark the daemon for the rest of its life."""


INVALID_FIELDS = frozenset(
    {"key", "site", "camera", "device", "t", "width", "height", "mask", "rss", "payload"}
)
"""The fields of ``invalid:<field>`` counters (docs/protocol.md): fixed, never from payloads."""


def invalid_field(exc: PayloadError) -> str:
    """The field at fault named by a :class:`PayloadError` (its message starts ``field: ``;
    ``rss.A1`` and ``width, height`` name ``rss`` and ``width``), one of :data:`INVALID_FIELDS`:
    ``payload`` for any other message, so that a sender cannot create counters."""
    head = str(exc).split(":", 1)[0].split(".", 1)[0].split(",", 1)[0].strip()
    return head if head in INVALID_FIELDS else "payload"


log = logging.getLogger(__name__)


def wall_ms() -> int:
    return time.time_ns() // 1_000_000


class Engine(Protocol):
    """Turns a synchronised frame into located people (with track and device when known).

    An engine may also have ``radio_positions() -> list[RadioOut]``, the W-only positions of
    the devices heard anew at the frame it last processed (``TrackingEngine`` has); the service
    publishes them on ``rgbw/<site>/radio/<device>``."""

    def process(self, frame: FrameBundle) -> list[PersonOut]: ...


class Service:
    """The pipeline of ``rgbw-serve`` for one site and one camera.

    Parameters
    ----------
    site : the site (its id, camera and antennas define what is accepted)
    engine : the frame → people engine
    publisher : where occupancy and identity payloads go
    camera : the camera localized (default: the site's first); frames of others are counted
    window_ms, wait_ms : the fuser's RSS window and bounded wait
    adaptive_wait : hold frames only as long as measured RSS delays need, within ``wait_ms``
    skew_ms : the largest clock difference the fuser takes as normal (see ``stream.fuser``)
    clock_ms : wall clock in UNIX ms (injectable for tests)
    on_output : called by the compute thread after each published frame (tests, demo view)
    selfcal : live self-calibration fed with every processed frame (None: off)
    identity_ttl_ms : the identity and radio states (``state/identity/<device>``,
        ``state/radio/<device>``) answer for a device this long after its last update, ms, by
        ``clock_ms`` at the query against the update's ``published`` time; entries older by
        the same clock are also removed (checked every 10 s of frame time) so that memory
        stays bounded when phones change their addresses
    radio : publish the engine's W-only positions (``rgbw/<site>/radio/<device>``; off:
        ``rgbw-serve --no-radio``, where many phones are heard and nobody reads them)
    """

    def __init__(
        self,
        site: Site,
        engine: Engine,
        publisher: Publisher,
        *,
        camera: str | None = None,
        window_ms: int = DEFAULT_WINDOW_MS,
        wait_ms: int = DEFAULT_WAIT_MS,
        adaptive_wait: bool = True,
        skew_ms: int = DEFAULT_SKEW_MS,
        clock_ms: Callable[[], int] = wall_ms,
        on_output: Callable[[FrameBundle, list[PersonOut], int], None] | None = None,
        selfcal: SelfCalibration | None = None,
        identity_ttl_ms: int = DEFAULT_IDENTITY_TTL_MS,
        radio: bool = True,
    ) -> None:
        if identity_ttl_ms <= 0:
            raise InputError(
                f"--identity-ttl-s: expected a positive time, got {identity_ttl_ms / 1000:g} s"
            )
        self.site = site
        self.camera = site.camera(camera)
        self.engine = engine
        self.publisher = publisher
        self.clock_ms = clock_ms
        self.on_output = on_output
        self.selfcal = selfcal
        self.radio = bool(radio)
        self.fuser = Fuser(
            window_ms=window_ms,
            wait_ms=wait_ms,
            camera=self.camera.id,
            adaptive=adaptive_wait,
            skew_ms=skew_ms,
        )
        self.slot: LatestSlot[FrameBundle] = LatestSlot()
        self.inbox: queue.SimpleQueue[tuple[str, bytes, int]] = queue.SimpleQueue()
        self.counters: Counter[str] = Counter()
        self._antennas = frozenset(site.antenna_ids)
        self._lock = threading.Lock()
        self._latency_ms: deque[int] = deque(maxlen=2000)
        self._engine_ms: deque[float] = deque(maxlen=2000)  # wall time per frame
        self._engine_cpu_ms: deque[float] = deque(maxlen=2000)  # the compute thread's CPU
        self._state_occupancy: bytes | None = None
        self._state_identity = LastPerDevice(identity_ttl_ms)
        self._state_radio = LastPerDevice(identity_ttl_ms)
        self.identity_ttl_ms = int(identity_ttl_ms)
        self._swept = 0
        self._last_error_ms: int | None = None  # clock_ms at the last engine/compute/ingest error
        self._threads: list[threading.Thread] = []
        self._stop = threading.Event()
        self._occupancy_key = keys.occupancy(site.site)

    def _inc(self, key: str, n: int = 1) -> None:
        with self._lock:
            self.counters[key] += n

    # -- transport side: must stay trivial (runs in Zenoh callbacks) ----------------------------
    def submit(self, key: str, payload: bytes, arrival_ms: int | None = None) -> None:
        """Hand one received message to the ingest thread (no work done here)."""
        self.inbox.put((key, payload, self.clock_ms() if arrival_ms is None else arrival_ms))

    # -- ingest thread --------------------------------------------------------------------------
    def _decode(self, key: str, payload: bytes) -> codec.Message | None:
        try:
            parsed = keys.parse_input(key)
            if parsed.site != self.site.site:
                raise PayloadError(f"site: expected {self.site.site!r}, got {parsed.site!r}")
            msg = codec.decode(parsed.kind, payload)
            if isinstance(msg, FgFrame):
                if msg.camera != parsed.name:
                    raise PayloadError(
                        f"camera: expected the key's {parsed.name!r}, got {msg.camera!r}"
                    )
                if msg.camera == self.camera.id and msg.mask.shape != (
                    self.camera.height,
                    self.camera.width,
                ):
                    raise PayloadError(
                        f"mask: expected {self.camera.width}×{self.camera.height} for camera "
                        f"{msg.camera!r}, got {msg.width}×{msg.height}"
                    )
            elif msg.device != parsed.name:
                raise PayloadError(
                    f"device: expected the key's {parsed.name!r}, got {msg.device!r}"
                )
        except PayloadError as exc:
            self._inc("invalid", 1)
            self._inc(f"invalid:{invalid_field(exc)}", 1)
            if self.counters["invalid"] <= 20 or self.counters["invalid"] % 1000 == 0:
                log.warning(
                    "invalid message on %s (%d so far): %s", key, self.counters["invalid"], exc
                )
            return None
        if isinstance(msg, RssSample):
            clean, bad = codec.split_rss_values(msg, self._antennas)
            for _, reason in bad:
                self._inc("rejected_readings", 1)
                self._inc(f"rejected_reading:{codec.reading_reason_code(reason)}", 1)
            if clean is None:
                self._inc("invalid", 1)
                self._inc("invalid:rss", 1)  # no usable reading (each counted above)
                return None
            self._inc("rss_received", 1)
            return clean
        self._inc("frames_received", 1)
        return msg

    def ingest_step(self, timeout: float = 0.01) -> int:
        """Process what is in the inbox (waiting up to ``timeout`` s for the first message),
        release the frames whose wait is over; returns the number of messages handled."""
        n = 0
        try:
            item = self.inbox.get(timeout=timeout)
        except queue.Empty:
            item = None
        while item is not None:
            key, payload, arrival = item
            try:
                msg = self._decode(key, payload)
                if msg is not None:
                    for b in self.fuser.push(msg, arrival):
                        self.slot.put(b)
            except Exception as exc:  # a bug met by one message must not stop the ingest thread
                self._inc("ingest_errors", 1)
                self._last_error_ms = self.clock_ms()
                log.exception("ingesting a message on %s failed: %s", key, exc)
            n += 1
            try:
                item = self.inbox.get_nowait()
            except queue.Empty:
                item = None
        for b in self.fuser.poll(self.clock_ms()):
            self.slot.put(b)
        return n

    def drain(self) -> None:
        """Release every frame still held by the fuser (end of a stream)."""
        self.ingest_step(timeout=0)
        for b in self.fuser.flush():
            self.slot.put(b)

    # -- compute thread -------------------------------------------------------------------------
    def compute_step(self, timeout: float = 0.05) -> bool:
        """Localize the newest frame, if any, and publish; returns whether a frame was done."""
        frame = self.slot.get(timeout)
        if frame is None:
            return False
        t0, c0 = time.perf_counter(), time.thread_time()
        try:
            people = self.engine.process(frame)
            radio_of = getattr(self.engine, "radio_positions", None) if self.radio else None
            radio: list[RadioOut] = radio_of() if callable(radio_of) else []
        except Exception as exc:  # one bad frame must not stop the service
            self._inc("engine_errors", 1)
            self._last_error_ms = self.clock_ms()
            log.exception("engine failed on frame t=%d: %s", frame.t, exc)
            return True
        spent = 1e3 * (time.perf_counter() - t0)
        cpu = 1e3 * (time.thread_time() - c0)
        with self._lock:
            self._engine_ms.append(spent)
            self._engine_cpu_ms.append(cpu)
        try:
            self.publish(frame, people, radio)
            if self.selfcal is not None:
                self.selfcal.observe(frame, people)
                self.selfcal.maybe_refit()
        except Exception as exc:  # nor must a failed put or output callback stop the thread
            self._inc("compute_errors", 1)
            self._last_error_ms = self.clock_ms()
            log.exception("publishing frame t=%d failed: %s", frame.t, exc)
        return True

    def publish(
        self, frame: FrameBundle, people: list[PersonOut], radio: Sequence[RadioOut] = ()
    ) -> None:
        """Put the frame's occupancy, an identity payload per assigned device and a radio
        payload per device with a new W-only position; keep them for the state queryables."""
        now = self.clock_ms()
        occ = codec.pack(codec.occupancy_payload(frame.t, now, people))
        self.publisher.put(self._occupancy_key, occ)
        ident: dict[str, bytes] = {}
        for p in people:
            for dev, _ in p.devices:  # every device of the person (a phone and a watch)
                data = codec.pack(codec.identity_payload(frame.t, now, p, dev))
                self.publisher.put(keys.identity(self.site.site, dev), data)
                ident[dev] = data
        wpos: dict[str, bytes] = {}
        for r in radio:
            wpos[r.device] = codec.pack(codec.radio_payload(frame.t, now, r))
            self.publisher.put(keys.radio(self.site.site, r.device), wpos[r.device])
        with self._lock:
            self._state_occupancy = occ
            self._state_identity.update(now, ident.items())
            self._state_radio.update(now, wpos.items())
            self._latency_ms.append(now - frame.t)
            if not 0 <= frame.t - self._swept < 10_000:  # also when the camera's clock went back
                self._swept = frame.t
                # the query's clock (clock_ms at the update), not frame time: in a replay
                # faster than real time frame time runs ahead, and the sweep would forget
                # devices that the query still answers for
                self._state_identity.sweep(now)
                self._state_radio.sweep(now)
        self._inc("frames_published", 1)
        self._inc("people_published", len(people))
        self._inc("identity_published", len(ident))
        if wpos:
            self._inc("radio_published", len(wpos))
        if self.on_output is not None:
            self.on_output(frame, people, now)

    # -- state for queryables (called from Zenoh callbacks: short lock, ready bytes) ------------
    def state_occupancy(self) -> bytes | None:
        with self._lock:
            return self._state_occupancy

    def state_identity(self, device: str = "*") -> list[tuple[str, bytes]]:
        """The last identity payload of ``device`` (``*``: of every device), for the devices
        updated within ``identity_ttl_ms`` of now (``clock_ms``), also when frames stopped."""
        now = self.clock_ms()
        with self._lock:
            items = self._state_identity.answer(now, device)
        return [(keys.state_identity(self.site.site, d), data) for d, data in items]

    def state_radio(self, device: str = "*") -> list[tuple[str, bytes]]:
        """The last radio payload of ``device`` (``*``: of every device), kept as long as the
        identity state (``identity_ttl_ms``)."""
        now = self.clock_ms()
        with self._lock:
            items = self._state_radio.answer(now, device)
        return [(keys.state_radio(self.site.site, d), data) for d, data in items]

    def snapshot(self) -> dict[str, Any]:
        """Counters, health and the camera localized, for the status queryable (cheap; no
        waiting). Every value in ``counters`` only grows while the service runs, except
        ``selfcal:collected`` and ``selfcal:cells``, levels (docs/protocol.md)."""
        with self._lock:
            lat = np.array(self._latency_ms, dtype=float)
            eng = np.array(self._engine_ms, dtype=float)
            eng_cpu = np.array(self._engine_cpu_ms, dtype=float)
            counts = dict(self.counters)
        for _ in range(3):  # the ingest thread may add a key while we copy
            try:
                counts.update({f"fuser:{k}": v for k, v in dict(self.fuser.counters).items()})
                break
            except RuntimeError:
                continue
        counts["frames_skipped"] = self.slot.skipped
        if self.selfcal is not None:
            counts.update(self.selfcal.snapshot())
        out: dict[str, Any] = {"counters": counts, "health": "ok", "camera": self.camera.id}
        out["rss_delay_ms"] = self.fuser.rss_delay_ms
        out["rss_clock_suspects"] = self.fuser.clocks.report(self.clock_ms())
        if lat.size:
            p50, p99 = np.percentile(lat, [50, 99])
            out["latency_ms"] = {"p50": float(p50), "p99": float(p99), "max": float(lat.max())}
        if eng.size:
            p50, p99 = np.percentile(eng, [50, 99])
            out["engine_ms"] = {
                "mean": float(eng.mean()),
                "p50": float(p50),
                "p99": float(p99),
                "max": float(eng.max()),
                "cpu_mean": float(eng_cpu.mean()),
            }
        out["cpu_s"] = time.process_time()
        last = self._last_error_ms
        if last is not None:
            out["last_error"] = last
            if self.clock_ms() - last <= HEALTH_WINDOW_MS:
                out["health"] = "degraded"
        return out

    # -- threads --------------------------------------------------------------------------------
    def start(self) -> None:
        """Start the ingest and compute threads."""
        self._stop.clear()

        def ingest() -> None:
            last_log = time.monotonic()
            while not self._stop.is_set():
                # Wake for the next message or when the next held frame is due.
                due = self.fuser.next_release
                timeout = 0.01 if due is None else min(max((due - self.clock_ms()) / 1e3, 0), 0.01)
                self.ingest_step(timeout=timeout)
                if time.monotonic() - last_log > 30:
                    last_log = time.monotonic()
                    log.info("counters: %s", self.snapshot()["counters"])  # shown with -v

        def compute() -> None:
            while not self._stop.is_set():
                self.compute_step(timeout=0.05)

        self._threads = [
            threading.Thread(target=ingest, name="rgbw-ingest", daemon=True),
            threading.Thread(target=compute, name="rgbw-compute", daemon=True),
        ]
        for th in self._threads:
            th.start()

    def stop(self) -> None:
        self._stop.set()
        for th in self._threads:
            th.join(timeout=5)
        self._threads = []
