"""A monitoring engineer's exporter, written from docs/protocol.md, docs/serve.md and
docs/camera.md only: a plain zenoh + msgpack client that gets ``rgbw/<site>/status/**`` of an
in-process rgbw-serve (``Service`` + ``ServeNode``) and of a camera agent (``CameraAgent`` with
its ``Presence``), over real Zenoh sessions on loopback with multicast scouting off, and checks
every documented field against what is sent: presence, type, unit, health values, counters that
never go down, and that the situations an operator alerts on can be told from the fields.
"""

from __future__ import annotations

import itertools
import re
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import msgpack
import numpy as np
import pytest
import zenoh
from test_lbs_consumer_contract import _until

from rgbw_service.camera.agent import CameraAgent
from rgbw_service.camera.subtract import ForegroundExtractor
from rgbw_service.serve.node import ServeNode
from rgbw_service.serve.selfcal import SelfCalibration
from rgbw_service.serve.service import HEALTH_WINDOW_MS, Service
from rgbw_service.site.default import default_site
from rgbw_service.stream.frames import FrameBundle
from rgbw_service.transport import ZenohPublisher, build_config, free_port, loopback_settings
from rgbw_service.transport.presence import Presence
from rgbw_service.transport.publisher import MemoryPublisher
from rgbw_service.wire import FgFrame, codec, keys
from rgbw_service.wire.codec import PersonOut

DOCS = Path(__file__).parent.parent / "docs"
PROTOCOL = (DOCS / "protocol.md").read_text(encoding="utf-8")
SITE = default_site()
T0 = 1_750_000_000_000
SERVE_DOC = (DOCS / "serve.md").read_text(encoding="utf-8")


def _status_row_fields(role: str) -> set[str]:
    """The top-level fields protocol.md's state-queryable table gives for a role's status."""
    [row] = [x for x in PROTOCOL.splitlines() if x.startswith(f"| `rgbw/<site>/status/{role}/")]
    cell = row.split("|")[2]
    top = re.sub(r"\{[^{}]*\}", "", cell[cell.index("{") + 1 :])  # not the nested maps' keys
    return set(re.findall(r'"(\w+)"', re.sub(r':\s*"\w+"', "", top)))


def _documented_counters() -> tuple[set[str], set[str], set[str]]:
    """The counter names of the serve status in protocol.md: plain names, the fields of
    ``invalid:<field>`` and the reasons of ``rejected_reading:<reason>``."""
    start = PROTOCOL.index("Every value of `counters`")
    end = PROTOCOL.index("Nothing is dropped without being counted.")
    text = PROTOCOL[start:end]
    names = set(re.findall(r"`([a-z_]+(?::[a-z_]+)?)`", text))
    tail = text.partition("`invalid:<field>`")[2]
    fields = set(re.findall(r"`([a-z]+)`", tail.split("never text of the message")[0]))
    reasons = set(re.findall(r"`([a-z_]+)`", text.split("`rejected_reading:<reason>`")[1][:80]))
    return names, fields, reasons


def _is_documented_counter(name: str) -> bool:
    names, fields, reasons = _documented_counters()
    if name.startswith("invalid:"):
        return name.removeprefix("invalid:") in fields
    if name.startswith("rejected_reading:"):
        return name.removeprefix("rejected_reading:") in reasons
    return name in names


# -- an in-process rgbw-serve ---------------------------------------------------------------------
class OnePerson:
    """One person with the heard device on every frame; fails once, on the first frame at or
    after ``bad_t`` (an engine error; frames before it may be skipped)."""

    def __init__(self) -> None:
        self.bad_t: int | None = None

    def process(self, frame: FrameBundle) -> list[PersonOut]:
        if self.bad_t is not None and frame.t >= self.bad_t:
            self.bad_t = None
            raise RuntimeError("test: the engine fails on this frame")
        dev = frame.devices[0] if frame.devices else None
        x = 2.0 + (frame.t - T0) / 1000
        return [PersonOut(x=x, y=3.0, track=1, device=dev, confidence=0.9, error_m=0.5)]


def _fg(t: int, camera: str = "cam0", size: tuple[int, int] = (120, 160)) -> bytes:
    mask = np.zeros(size, dtype=bool)
    mask[40:80, 20:30] = True
    return codec.encode(FgFrame(t=t, camera=camera, mask=mask))


def _rss(t: int, device: str, rss: dict[str, float]) -> bytes:
    return codec.pack({"t": t, "device": device, "rss": rss})  # unknown antennas too


class Monitor:
    """The exporter's side: a session that only gets status replies."""

    def __init__(self, session: zenoh.Session) -> None:
        self.session = session

    def statuses(self) -> dict[str, dict[str, Any]]:
        out: dict[str, dict[str, Any]] = {}
        for r in self.session.get("rgbw/lab/status/**", timeout=3.0):
            assert r.ok is not None, r.err
            assert str(r.ok.encoding) == "application/msgpack"
            out[str(r.ok.key_expr)] = msgpack.unpackb(r.ok.payload.to_bytes(), raw=False)
        return out


@pytest.fixture
def bus() -> Iterator[tuple[zenoh.Session, Monitor]]:
    port = free_port()
    with (
        zenoh.open(build_config(loopback_settings(listen=port))) as daemon,
        zenoh.open(build_config(loopback_settings(connect=[port]))) as mon,
    ):
        yield daemon, Monitor(mon)


def _serve(
    session: zenoh.Session, engine: OnePerson, clock: Callable[[], int] | None = None
) -> Service:
    selfcal = SelfCalibration(SITE, lambda model: None, fit=lambda site, samples: None)
    kw: dict[str, Any] = {} if clock is None else {"clock_ms": clock}
    return Service(SITE, engine, ZenohPublisher(session), wait_ms=20, selfcal=selfcal, **kw)


SERVE_KEY = keys.status("lab", "serve", "mon1")


def test_serve_status_fields_types_units_and_counters(
    bus: tuple[zenoh.Session, Monitor],
) -> None:
    session, mon = bus
    engine = OnePerson()
    svc = _serve(session, engine)
    with ServeNode(session, svc, ident="mon1"):
        first = _until("the serve status", lambda: mon.statuses().get(SERVE_KEY))
        # before the first frame: no window is filled, so those fields are left out
        assert "latency_ms" not in first and "engine_ms" not in first
        assert first["rss_delay_ms"] is None and first["health"] == "ok"
        svc.start()
        try:
            seen = [first]
            now = int(time.time() * 1000)
            base = now - 40 * 66  # a live-looking stream (latencies of some seconds at most)
            msgs: list[tuple[str, bytes]] = []
            for k in range(40):
                t = base + 66 * k
                msgs.append((keys.fg("lab", "cam0"), _fg(t)))
                msgs.append((keys.rss("lab", "ph1"), _rss(t - 5, "ph1", {"A1": -60.0})))
            engine.bad_t = base + 66 * 5
            msgs += [
                (keys.fg("lab", "cam0"), _fg(base)),  # duplicate frame
                (keys.fg("lab", "cam1"), _fg(base + 10, "cam1")),  # another camera
                (keys.fg("lab", "cam0"), _fg(base + 11, size=(60, 80))),  # invalid:mask
                (keys.rss("lab", "ph2"), b"\xc1"),  # invalid:payload
                (keys.rss("lab", "ph3"), _rss(base + 66 * 39, "ph3", {"A1": -61.0, "Z9": -50.0})),
                (keys.rss("lab", "ph4"), _rss(base + 3_600_000, "ph4", {"A1": -60.0})),  # future
            ]
            for i, (key, data) in enumerate(msgs):
                svc.submit(key, data)
                if i % 20 == 0:
                    seen.append(mon.statuses()[SERVE_KEY])
            _until(
                "every frame dealt with",
                lambda: (
                    svc.snapshot()["counters"].get("frames_published", 0)
                    + svc.snapshot()["counters"]["frames_skipped"]
                    + svc.snapshot()["counters"].get("engine_errors", 0)
                    >= 40
                ),
            )
            time.sleep(0.1)
            st = mon.statuses()[SERVE_KEY]
            seen.append(st)
        finally:
            svc.stop()

    # every field sent is documented, every documented one sent (last_error: after an error)
    documented = _status_row_fields("serve")
    assert set(st) == documented, (set(st) - documented, documented - set(st))
    assert (st["site"], st["role"], st["id"]) == ("lab", "serve", "mon1")
    assert st["camera"] == "cam0"  # the camera it localizes: pairs it with that camera agent
    assert type(st["t"]) is int and abs(st["t"] - time.time() * 1000) < 5000  # UNIX ms
    assert type(st["uptime_s"]) is float and 0 < st["uptime_s"] < 60  # seconds
    assert type(st["cpu_s"]) is float and 0 < st["cpu_s"] < 3600
    assert set(st["latency_ms"]) == {"p50", "p99", "max"}
    assert all(type(v) is float for v in st["latency_ms"].values())
    # ms, not s: published − t of a frame captured up to ~3 s ago
    assert 0 <= st["latency_ms"]["p50"] <= st["latency_ms"]["p99"] <= st["latency_ms"]["max"]
    assert 1 < st["latency_ms"]["max"] < 10_000
    assert set(st["engine_ms"]) == {"mean", "p50", "p99", "max", "cpu_mean"}
    assert all(type(v) is float and v >= 0 for v in st["engine_ms"].values())
    assert st["rss_delay_ms"] is None or type(st["rss_delay_ms"]) is int
    assert type(st["rss_clock_suspects"]) is list
    for row in st["rss_clock_suspects"]:
        assert set(row) == {
            "device",
            "samples",
            "late",
            "expired",
            "future",
            "offset_ms",
            "last_ms_ago",
        }
    # the engine error: health degraded, last_error the daemon's UNIX ms
    assert st["health"] == "degraded"
    assert type(st["last_error"]) is int and abs(st["last_error"] - st["t"]) < 10_000

    c = st["counters"]
    assert all(type(v) is int for v in c.values()), c
    undocumented = sorted(n for n in c if not _is_documented_counter(n))
    assert not undocumented, undocumented
    assert c["engine_errors"] == 1 and c["invalid:mask"] == 1 and c["invalid:payload"] == 1
    assert c["rejected_reading:unknown_antenna"] == 1 and c["fuser:future_rss"] == 1
    assert c["fuser:duplicate_frames"] == 1 and c["fuser:other_camera_frames"] == 1
    assert c["selfcal:moments"] >= 1
    # "identity degraded": people located against people given a device
    assert c["people_published"] >= c["identity_published"] >= 1
    assert c["people_published"] == c["frames_published"]  # one person per frame here

    # a Prometheus counter never goes down while the daemon runs (no restart here)
    gauges = {"selfcal:collected", "selfcal:cells"}
    for a, b in itertools.pairwise(seen):
        for name, v in a["counters"].items():
            assert b["counters"].get(name, 0) >= v, (name, v, b["counters"].get(name))
        assert b["uptime_s"] >= a["uptime_s"] and b["cpu_s"] >= a["cpu_s"]
    # ...and the docs say which values of the counters map are levels, not counts
    for g in gauges:
        assert re.search(rf"`{re.escape(g)}`[^.]*\(a gauge", PROTOCOL), g


def test_serve_health_is_ok_again_after_the_window_with_the_counters_kept(
    bus: tuple[zenoh.Session, Monitor],
) -> None:
    session, mon = bus
    now = [T0]
    engine = OnePerson()
    engine.bad_t = T0
    svc = _serve(session, engine, clock=lambda: now[0])
    svc.submit(keys.fg("lab", "cam0"), _fg(T0), T0)
    svc.drain()
    assert svc.compute_step(timeout=0.5)
    with ServeNode(session, svc, ident="mon1"):
        st = _until("the serve status", lambda: mon.statuses().get(SERVE_KEY))
        assert st["health"] == "degraded" and st["last_error"] == T0
        now[0] = T0 + HEALTH_WINDOW_MS + 1
        st = mon.statuses()[SERVE_KEY]
        assert st["health"] == "ok" and st["counters"]["engine_errors"] == 1
        assert st["last_error"] == T0


def test_the_four_alerts_can_be_told_from_documented_fields() -> None:
    """The docs name the field an operator alerts on for each situation."""
    section = SERVE_DOC[SERVE_DOC.index("\n## Monitoring\n") :]
    section = section[: section.index("\n## ", 1)]
    for needle in ("camera silent", "RSS not arriving", "Falling behind", "Identity degraded"):
        assert needle in section, needle
    for name in ("fuser:frames", "rss_received", "frames_skipped", "people_published", "camera"):
        assert f"`{name}`" in section, name


# -- a camera agent -------------------------------------------------------------------------------
class _Live:
    """A live source of grey frames, ``frames`` of them, then the stream drops."""

    def __init__(self, frames: int) -> None:
        self.left = frames

    @property
    def is_live(self) -> bool:
        return True

    def read(self) -> np.ndarray | None:
        if self.left <= 0:
            return None  # the stream drops
        self.left -= 1
        time.sleep(0.005)
        img = np.full((120, 160, 3), 90, np.uint8)
        if self.left % 2:
            img[40:90, 60:80] = 220
        return img

    def release(self) -> None:
        pass


def test_camera_status_fields_and_health_values(bus: tuple[zenoh.Session, Monitor]) -> None:
    session, mon = bus
    opened = [0]

    def source() -> _Live:
        opened[0] += 1
        return _Live(12 if opened[0] == 1 else 0)

    agent = CameraAgent(
        SITE,
        "cam0",
        source,
        MemoryPublisher(),
        extractor=ForegroundExtractor(learning_frames=3, out_size=(160, 120)),
        backoff_s=(0.05, 0.05),
    )
    key = keys.status("lab", "camera", "edge1")
    with Presence(session, site="lab", role="camera", ident="edge1", snapshot=agent.snapshot):
        st = _until("the camera status", lambda: mon.statuses().get(key))
        assert st["health"] == "starting" and st["counters"] == {}
        assert "frame_size" not in st and "upscaled" not in st
        th = threading.Thread(target=agent.run, daemon=True)
        th.start()
        try:
            st = _until(
                "the stream to drop",
                lambda: (s := mon.statuses()[key])["health"] == "source down" and s,
            )
        finally:
            agent.stop_event.set()
            th.join(5)
    documented = {"t", "site", "role", "id", "uptime_s", "counters", "health", "camera"}
    documented |= {"frame_size", "upscaled"}
    assert set(st) == documented
    assert st["camera"] == "cam0" and st["frame_size"] == [160, 120] and st["upscaled"] is False
    assert type(st["t"]) is int and type(st["uptime_s"]) is float
    names = {"captured", "learning", "skipped", "published", "unmatched", "failed"}
    names |= {"reconnects", "open_failures"}
    assert set(st["counters"]) <= names and st["counters"]["reconnects"] >= 1
    assert st["counters"]["captured"] == 12 and st["counters"]["learning"] == 3
