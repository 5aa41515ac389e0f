"""An LBS backend's view of rgbw-serve, written from docs/protocol.md and docs/serve.md only.

A real daemon (``rgbw-serve``'s own ``run``, with the real engine: ring-only localization,
tracking and temporal identity on the golden scene's model) runs in a thread on loopback Zenoh
with multicast scouting off; a recording is replayed into it and a plain zenoh + msgpack
consumer checks what the docs promise: keys, encodings, field names, types, units and ranges,
time stamps and their order, ids, what comes when nobody is there, and what the queryables
answer, also for unknown devices and selectors. ``examples/lbs_consumer.py`` is run as its
docstring says.
"""

from __future__ import annotations

import contextlib
import math
import queue
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import msgpack
import numpy as np
import pytest
import zenoh

from rgbw_service.cli import serve as serve_cli
from rgbw_service.radio.position_radius import DEFAULT_RADIUS_M
from rgbw_service.recording import Recording, RecordingWriter
from rgbw_service.serve.replay import replay
from rgbw_service.transport import ZenohPublisher, build_config, free_port, loopback_settings
from rgbw_service.wire import FgFrame, keys

DATA = Path(__file__).parent / "data" / "golden_scene"
EXAMPLE = Path(__file__).parent.parent / "examples" / "lbs_consumer.py"
PROTOCOL = (Path(__file__).parent.parent / "docs" / "protocol.md").read_text(encoding="utf-8")
SITE = "lab"
MSGPACK = "application/msgpack"
PERSON = {"x", "y", "track", "device", "confidence", "error_m"}
T = TypeVar("T")


def _until(what: str, probe: Callable[[], T | None], timeout: float = 8.0) -> T:
    """Poll ``probe`` until it returns something truthy, within a deadline."""
    deadline = time.monotonic() + timeout
    while True:
        got = probe()
        if got:
            return got
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.02)


def _now_ms() -> int:
    return time.time_ns() // 1_000_000


def _scene(directory: Path, *, frames: int | None = None, empty: int = 0) -> Recording:
    """The golden scene (10 people with phones, 15 fps), cut to ``frames`` frames, then
    ``empty`` frames in which nobody is there (empty masks, no phone heard)."""
    rec = Recording(DATA / "recording")
    cam = rec.site.cameras[0]
    n, last = 0, 0
    with RecordingWriter(directory, rec.site, truth=False) as w:
        for _, key, payload in rec.iter_raw():
            if key.endswith("/fg"):
                n += 1
                if frames is not None and n > frames:
                    break
            w.write_payload(key, payload)
            last = int(payload["t"])
        for _ in range(empty):
            last += 67
            w.write(FgFrame(t=last, camera=cam.id, mask=np.zeros((cam.height, cam.width), bool)))
    return Recording(directory)


def _frame_times(rec: Recording) -> list[int]:
    return [int(p["t"]) for _, k, p in rec.iter_raw() if k.endswith("/fg")]


def _documented(key: str) -> set[str]:
    """The payload fields protocol.md's table of outputs gives for ``key``."""
    [row] = [x for x in PROTOCOL.splitlines() if x.startswith(f"| `{key}` |")]
    return set(re.findall(r'"(\w+)"', row.split("|")[3]))


def _unpack(data: bytes) -> Any:
    return msgpack.unpackb(data, raw=False)


@dataclass
class Daemon:
    session: zenoh.Session  # the consumer's session, connected to the daemon
    ident: str
    port: int  # the daemon's own listen port
    occupancy: list[tuple[str, str, bytes]] = field(default_factory=list)
    identity: list[tuple[str, str, bytes]] = field(default_factory=list)
    radio: list[tuple[str, str, bytes]] = field(default_factory=list)
    last_t: int = 0  # the capture time of the last frame replayed into it

    def get(self, selector: str) -> list[zenoh.Reply]:
        return list(self.session.get(selector, timeout=3.0))

    def status(self) -> dict[str, Any]:
        [reply] = self.get(keys.status(SITE, "serve", self.ident))
        assert reply.ok is not None
        assert str(reply.ok.encoding) == MSGPACK
        body: dict[str, Any] = _unpack(reply.ok.payload.to_bytes())
        return body

    def counters(self) -> dict[str, int]:
        out: dict[str, int] = self.status()["counters"]
        return out

    def feed(
        self, rec: Recording, *, offset_ms: int = 0, speed: float = 4.0
    ) -> tuple[list[bytes], list[bytes]]:
        """Replay ``rec`` into the daemon, wait until it has dealt with every frame and this
        session has what it published then; return those occupancy and identity payloads."""
        before = self.counters()
        done0 = before.get("frames_published", 0) + before.get("frames_skipped", 0)
        n_occ, n_id, n_radio = len(self.occupancy), len(self.identity), len(self.radio)
        frames = _frame_times(rec)
        pub = ZenohPublisher(self.session)
        try:
            replay(rec, pub, speed=speed, offset_ms=offset_ms)
        finally:
            pub.close()
        self.last_t = frames[-1] + offset_ms

        def done() -> bool:
            c = self.counters()
            return c.get("frames_published", 0) + c.get("frames_skipped", 0) >= done0 + len(frames)

        _until("the daemon to process every frame", done)
        c = self.counters()
        want_occ = c["frames_published"] - before.get("frames_published", 0)
        want_id = c.get("identity_published", 0) - before.get("identity_published", 0)
        want_radio = c.get("radio_published", 0) - before.get("radio_published", 0)
        _until(
            "this session's copy",
            lambda: (
                len(self.occupancy) >= n_occ + want_occ
                and len(self.identity) >= n_id + want_id
                and len(self.radio) >= n_radio + want_radio
            ),
        )
        return (
            [x for _, _, x in self.occupancy[n_occ : n_occ + want_occ]],
            [x for _, _, x in self.identity[n_id : n_id + want_id]],
        )


@contextlib.contextmanager
def _daemon(*flags: str, ident: str = "qa") -> Iterator[Daemon]:
    """rgbw-serve (its CLI ``run``) in a thread; the consumer's session listens and the daemon
    connects to it, so neither waits for the other to be up."""
    mine, port = free_port(), free_port()
    args = serve_cli.build_parser().parse_args(
        [
            "--site", str(DATA / "recording"), "--no-warm-up", "--id", ident,
            "--listen", f"tcp/127.0.0.1:{port}", "--connect", f"tcp/127.0.0.1:{mine}",
            "--no-multicast-scouting", *flags,
        ]
    )  # fmt: skip
    stop = threading.Event()
    with zenoh.open(build_config(loopback_settings(listen=mine))) as session:
        d = Daemon(session, ident, port)
        subs = [
            session.declare_subscriber(
                keys.occupancy(SITE),
                lambda s: d.occupancy.append(
                    (str(s.key_expr), str(s.encoding), s.payload.to_bytes())
                ),
            ),
            session.declare_subscriber(
                f"rgbw/{SITE}/identity/*",
                lambda s: d.identity.append(
                    (str(s.key_expr), str(s.encoding), s.payload.to_bytes())
                ),
            ),
            session.declare_subscriber(
                f"rgbw/{SITE}/radio/*",
                lambda s: d.radio.append((str(s.key_expr), str(s.encoding), s.payload.to_bytes())),
            ),
        ]
        th = threading.Thread(target=serve_cli.run, args=(args, stop), daemon=True)
        th.start()
        try:
            alive = keys.alive(SITE, "serve", ident)
            _until(
                "the daemon's liveliness token",
                lambda: [r for r in session.liveliness().get(alive, timeout=1.0) if r.ok],
                timeout=20.0,
            )
            # the daemon's subscribers are known here before anything is replayed
            probe = session.declare_publisher(keys.fg(SITE, "cam0"))
            _until("the daemon's subscriber", lambda: probe.matching_status.matching)
            probe.undeclare()  # type: ignore[no-untyped-call]
            yield d
        finally:
            stop.set()
            th.join(timeout=10)
            for s in subs:
                s.undeclare()  # type: ignore[no-untyped-call]


def _model_flags(*more: str) -> list[str]:
    return ["--model", str(DATA / "model.json"), "--method", "ring-only", "--no-self-calibration",
            *more]  # fmt: skip


@dataclass
class Run:
    """What one consumer saw around a replay of the golden scene and of frames with nobody."""

    rec: Recording
    before: dict[str, list[tuple[str, Any]]]  # selector → replies before the first frame
    status_before: dict[str, Any]
    occupancy: list[tuple[str, str, bytes]]
    identity: list[tuple[str, str, bytes]]
    radio: list[tuple[str, str, bytes]]
    counters: dict[str, int]
    after: dict[str, list[zenoh.Reply]]  # selector → replies once every frame was processed
    started_ms: int
    ended_ms: int


def _answers(replies: list[zenoh.Reply]) -> list[tuple[str, Any]]:
    out: list[tuple[str, Any]] = []
    for r in replies:
        if r.ok is not None:
            out.append((str(r.ok.key_expr), _unpack(r.ok.payload.to_bytes())))
        else:
            assert r.err is not None
            assert str(r.err.encoding) == "text/plain"  # docs/protocol.md: error replies
            out.append(("error", r.err.payload.to_bytes().decode()))
    return out


UNKNOWN = f"rgbw/{SITE}/state/identity/no-such-device"
SELECTORS = (
    keys.state_occupancy(SITE),
    f"rgbw/{SITE}/state/**",
    keys.state_identity(SITE, "*"),
    f"rgbw/{SITE}/state/identity/**",
    keys.state_radio(SITE, "*"),
    UNKNOWN,
    "rgbw/elsewhere/state/occupancy",
)


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Daemon, Run]]:
    """One real daemon for the module; the golden scene (45 frames) and 60 frames of nobody
    replayed into it once, with the state queried before and after."""
    rec = _scene(tmp_path_factory.mktemp("scene"), empty=60)
    with _daemon(*_model_flags()) as d:
        before = {sel: _answers(d.get(sel)) for sel in SELECTORS}
        status_before = d.status()
        started = _now_ms()
        d.feed(rec)
        counters = d.counters()
        after = {sel: d.get(sel) for sel in SELECTORS}
        run = Run(
            rec, before, status_before, list(d.occupancy), list(d.identity), list(d.radio),
            counters, after, started, _now_ms(),
        )  # fmt: skip
        yield d, run


# -- before the first frame --------------------------------------------------------------------
def test_before_the_first_frame_the_state_is_an_error_or_nothing(
    served: tuple[Daemon, Run],
) -> None:
    _, run = served
    err = [("error", "no occupancy published yet")]
    assert run.before[keys.state_occupancy(SITE)] == err
    assert run.before[f"rgbw/{SITE}/state/**"] == err
    assert run.before[keys.state_identity(SITE, "*")] == []
    assert run.before[UNKNOWN] == []
    st = run.status_before
    assert st["rss_delay_ms"] is None
    assert "latency_ms" not in st and "engine_ms" not in st


# -- the published outputs ---------------------------------------------------------------------
GROUND = Recording(DATA / "recording").site.ground


def _check_person(p: dict[str, Any], where: str) -> None:
    assert set(p) >= PERSON, where
    assert type(p["x"]) is float and type(p["y"]) is float, where
    # metres in the site's frame: on its ground area (a tracked position may coast a little)
    assert GROUND.x_min - 1 <= p["x"] <= GROUND.x_max + 1, where
    assert GROUND.y_min - 1 <= p["y"] <= GROUND.y_max + 1, where
    assert p["track"] is None or type(p["track"]) is int, where
    assert p["device"] is None or type(p["device"]) is str, where
    assert type(p["confidence"]) is float and 0.0 <= p["confidence"] <= 1.0, where
    assert type(p["error_m"]) is float and 0.0 < p["error_m"] < math.inf, where
    if p["device"] is None:
        assert "device_confidence" not in p and "devices" not in p, where
    else:
        dc = p["device_confidence"]
        assert type(dc) is float and 0.0 <= dc <= 1.0, where
        # every device of the person, most probable first; the top-level one among them
        devs = p["devices"]
        assert all(set(d) == {"device", "confidence"} for d in devs), where
        assert all(type(d["confidence"]) is float for d in devs), where
        confs = [d["confidence"] for d in devs]
        assert confs == sorted(confs, reverse=True), where
        ids = [d["device"] for d in devs]
        assert p["device"] in ids and len(ids) == len(set(ids)), where


def test_occupancy_keys_encoding_fields_and_units(served: tuple[Daemon, Run]) -> None:
    _, run = served
    assert len(run.occupancy) == run.counters["frames_published"] > 0
    assert run.counters.get("invalid", 0) == 0
    for key, encoding, data in run.occupancy:
        assert key == f"rgbw/{SITE}/occupancy" and encoding == MSGPACK
        occ = _unpack(data)
        assert set(occ) == _documented("rgbw/<site>/occupancy") == {"t", "published", "people"}
        assert type(occ["t"]) is int and type(occ["published"]) is int
        # UNIX ms: the frame's capture time, and the daemon's clock when it was sent
        assert run.started_ms - 1000 <= occ["published"] <= run.ended_ms + 1000
        for i, p in enumerate(occ["people"]):
            _check_person(p, f"t={occ['t']} people.{i}")
        devices = [d["device"] for p in occ["people"] for d in p.get("devices", [])]
        assert all(p["devices"][0]["device"] == p["device"] for p in occ["people"] if p["device"])
        tracks = [p["track"] for p in occ["people"]]
        assert len(devices) == len(set(devices)), devices  # a device is one person's
        assert len(tracks) == len(set(tracks)), tracks  # and a track id too
    assert any(p["device"] for _, _, d in run.occupancy for p in _unpack(d)["people"])


def test_occupancy_comes_in_capture_time_order_with_the_frames_times(
    served: tuple[Daemon, Run],
) -> None:
    _, run = served
    ts = [_unpack(d)["t"] for _, _, d in run.occupancy]
    published = [_unpack(d)["published"] for _, _, d in run.occupancy]
    assert ts == sorted(set(ts)), "t strictly increasing"
    assert published == sorted(published)
    assert set(ts) <= set(_frame_times(run.rec))
    assert len(ts) + run.counters["frames_skipped"] == len(_frame_times(run.rec))


def test_nobody_present_still_gets_an_occupancy_per_frame(served: tuple[Daemon, Run]) -> None:
    _, run = served
    last = _unpack(run.occupancy[-1][2])
    assert last["t"] == _frame_times(run.rec)[-1]
    assert last["people"] == []
    # the state answers the same empty occupancy, byte for byte
    [reply] = run.after[keys.state_occupancy(SITE)]
    assert reply.ok is not None and reply.ok.payload.to_bytes() == run.occupancy[-1][2]


def test_identity_repeats_the_persons_fields_of_the_same_frame(
    served: tuple[Daemon, Run],
) -> None:
    _, run = served
    assert len(run.identity) == run.counters["identity_published"] > 0
    frames = {o["t"]: o for o in (_unpack(d) for _, _, d in run.occupancy)}
    seen: dict[int, set[str]] = {}
    last_t: dict[str, int] = {}
    for key, encoding, data in run.identity:
        m = _unpack(data)
        assert encoding == MSGPACK
        assert key == f"rgbw/{SITE}/identity/{m['device']}"
        assert set(m) == _documented("rgbw/<site>/identity/<device>")
        _check_person(m, key)
        assert m["device"] is not None and m["track"] is not None
        occ = frames[m["t"]]
        assert m["published"] == occ["published"]
        # the person who holds the device: the top-level device, or a second one
        [person] = [p for p in occ["people"] if m["device"] in _ids(p)]
        mine = {k: v for k, v in person.items() if k not in ("device", "device_confidence")}
        assert {k: m[k] for k in mine} == mine
        [conf] = [d["confidence"] for d in person["devices"] if d["device"] == m["device"]]
        assert m["device_confidence"] == conf
        assert m["t"] > last_t.get(m["device"], -1)  # each device's updates in time order
        last_t[m["device"]] = m["t"]
        seen.setdefault(m["t"], set()).add(m["device"])
    for t, occ in frames.items():  # and every assigned device of a frame got one
        assert seen.get(t, set()) == {d for p in occ["people"] for d in _ids(p)}


def _ids(person: dict[str, Any]) -> list[str]:
    return [d["device"] for d in person.get("devices", [])]


def test_radio_gives_each_new_sample_s_w_only_position(served: tuple[Daemon, Run]) -> None:
    """Every heard device, assigned or not: one payload per RSS sample, at the frame whose
    window first holds it, in the site's frame with the documented fields and types."""
    _, run = served
    assert len(run.radio) == run.counters["radio_published"] > 0
    frames = {_unpack(d)["t"]: _unpack(d)["published"] for _, _, d in run.occupancy}
    heard: dict[str, list[int]] = {}
    for key, encoding, data in run.radio:
        m = _unpack(data)
        assert encoding == MSGPACK and key == keys.radio(SITE, m["device"])
        assert set(m) == _documented("rgbw/<site>/radio/<device>")
        assert type(m["x"]) is float and type(m["y"]) is float
        assert GROUND.x_min - 3 <= m["x"] <= GROUND.x_max + 3, m
        assert GROUND.y_min - 3 <= m["y"] <= GROUND.y_max + 3, m
        assert m["error_m"] == DEFAULT_RADIUS_M and type(m["rings"]) is int and m["rings"] >= 2
        assert m["published"] == frames[m["t"]]  # sent with that frame's occupancy
        heard.setdefault(m["device"], []).append(m["t"])
    samples: dict[str, list[int]] = {}
    for _, key, payload in run.rec.iter_raw():
        if "/rss/" in key:
            samples.setdefault(payload["device"], []).append(payload["t"])
    assert set(heard) == set(samples)  # every device heard, assigned or not
    for dev, ts in heard.items():
        assert ts == sorted(set(ts))  # one per frame at most, in time order
        assert len(ts) <= len(samples[dev])  # at most one per sample


# -- the state queryables after the replay -----------------------------------------------------
def test_state_queryables_answer_the_last_payloads(served: tuple[Daemon, Run]) -> None:
    _, run = served
    last: dict[str, bytes] = {}
    for _, _, data in run.identity:
        last[_unpack(data)["device"]] = data
    [occ] = run.after[keys.state_occupancy(SITE)]
    assert occ.ok is not None and str(occ.ok.key_expr) == keys.state_occupancy(SITE)
    assert str(occ.ok.encoding) == MSGPACK
    for sel in (keys.state_identity(SITE, "*"), f"rgbw/{SITE}/state/identity/**"):
        replies = run.after[sel]
        assert all(r.ok is not None for r in replies)
        got = {str(r.ok.key_expr): r.ok for r in replies if r.ok is not None}
        assert len(got) == len(replies) == len(last)  # one reply per device
        for dev, data in last.items():
            ok = got[keys.state_identity(SITE, dev)]
            assert str(ok.encoding) == MSGPACK and ok.payload.to_bytes() == data
    radio = {_unpack(data)["device"]: data for _, _, data in run.radio}  # the last of each
    got = {str(r.ok.key_expr): r.ok.payload.to_bytes() for r in run.after[keys.state_radio(SITE)]}
    assert got == {keys.state_radio(SITE, d): data for d, data in radio.items()}
    every = [str(r.ok.key_expr) for r in run.after[f"rgbw/{SITE}/state/**"] if r.ok]
    assert sorted(every) == sorted(
        [keys.state_occupancy(SITE)]
        + [keys.state_identity(SITE, d) for d in last]
        + [keys.state_radio(SITE, d) for d in radio]
    )
    # unknown devices and other sites: no reply, not an error
    assert run.after[UNKNOWN] == []
    assert run.after["rgbw/elsewhere/state/occupancy"] == []


def test_state_identity_of_one_device_and_of_a_sub_chunk_wildcard(
    served: tuple[Daemon, Run],
) -> None:
    d, run = served
    device = _unpack(run.identity[-1][2])["device"]
    [one] = d.get(keys.state_identity(SITE, device))
    assert one.ok is not None and _unpack(one.ok.payload.to_bytes())["device"] == device
    prefix = device[:3]
    wild = d.get(f"rgbw/{SITE}/state/identity/{prefix}$*")
    devs = {_unpack(r.ok.payload.to_bytes())["device"] for r in wild if r.ok is not None}
    assert device in devs and all(x.startswith(prefix) for x in devs)


def test_status_and_liveliness(served: tuple[Daemon, Run]) -> None:
    d, _ = served
    st = d.status()
    assert (st["site"], st["role"], st["id"], st["health"]) == (SITE, "serve", d.ident, "ok")
    assert type(st["t"]) is int and abs(st["t"] - _now_ms()) < 5000
    assert type(st["uptime_s"]) is float and type(st["cpu_s"]) is float
    assert st["rss_delay_ms"] is None or type(st["rss_delay_ms"]) is int
    assert set(st["latency_ms"]) == {"p50", "p99", "max"}
    assert set(st["engine_ms"]) == {"mean", "p50", "p99", "max", "cpu_mean"}
    alive = [
        str(r.ok.key_expr) for r in d.session.liveliness().get(f"rgbw/{SITE}/alive/**") if r.ok
    ]
    assert alive == [keys.alive(SITE, "serve", d.ident)]


# -- more replays into the same daemon ---------------------------------------------------------
def test_lag_is_published_minus_t_on_a_live_pace(
    served: tuple[Daemon, Run], tmp_path: Path
) -> None:
    d, _ = served
    rec = _scene(tmp_path, frames=8)
    offset = _now_ms() - _frame_times(rec)[0]  # as `rgbw replay --retime`
    got, _ = d.feed(rec, offset_ms=offset, speed=1.0)
    assert got
    for data in got:
        occ = _unpack(data)
        assert occ["t"] - offset in _frame_times(rec)
        # network + the fuser's wait (at most --wait-ms, 150) + processing, on a loaded box
        assert 0 <= occ["published"] - occ["t"] < 3000


def test_a_camera_clock_stepped_back_never_reuses_a_track_id(
    served: tuple[Daemon, Run], tmp_path: Path
) -> None:
    d, _ = served
    rec = _scene(tmp_path, frames=20)
    old = {p["track"] for _, _, x in d.occupancy for p in _unpack(x)["people"]}
    before = d.counters().get("fuser:clock_steps", 0)
    got, _ = d.feed(rec, offset_ms=d.last_t - 60_000 - _frame_times(rec)[0])
    assert d.counters()["fuser:clock_steps"] > before
    new = {p["track"] for x in got for p in _unpack(x)["people"]}
    assert new and min(new) > max(old)


# -- examples/lbs_consumer.py, run as its docstring says ---------------------------------------
LINE = re.compile(
    r"state: \d+ people at t=\d+"
    r"|state: \S+ at \(-?\d+\.\d\d, -?\d+\.\d\d\)"
    r"|t=\d+ \+-?\d+ ms: \d+ people .*"
    r"|\S+: \(-?\d+\.\d\d, -?\d+\.\d\d\) ±\d+\.\d m, track \d+, confidence \d\.\d\d"
    r"|\S+ by its rings: \(-?\d+\.\d\d, -?\d+\.\d\d\) ±\d+\.\d m, \d+ rings"
)


def test_example_consumer_prints_every_update_whole_and_at_once(
    served: tuple[Daemon, Run], tmp_path: Path
) -> None:
    """Its lines reach a pipe as they come (not when it exits), none garbled: Zenoh runs the
    callbacks of its two subscribers in several threads at once."""
    d, _ = served
    args = [str(EXAMPLE), "--site", SITE, "--connect", f"tcp/127.0.0.1:{d.port}", "--radio"]
    # Ctrl-C must raise KeyboardInterrupt in the example even when this suite runs in the
    # background of a non-interactive shell, whose jobs (and their children) ignore SIGINT:
    # Python then leaves SIGINT ignored at start-up, and the example would never stop
    run = (
        "import runpy, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
        f"sys.argv = {args!r}; runpy.run_path(sys.argv[0], run_name='__main__')"
    )
    proc = subprocess.Popen(
        [sys.executable, "-I", "-c", run], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    assert proc.stdout is not None
    lines: queue.SimpleQueue[bytes] = queue.SimpleQueue()
    reader = threading.Thread(target=lambda: [lines.put(x) for x in proc.stdout], daemon=True)  # type: ignore[union-attr]
    reader.start()
    got: list[bytes] = []

    def take(until: Callable[[], bool], timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while not until() and time.monotonic() < deadline:
            with contextlib.suppress(queue.Empty):
                got.append(lines.get(timeout=0.05))

    try:
        # the late joiner's state, then its subscribers: the only remote ones of these keys
        take(lambda: any(x.startswith(b"state: ") for x in got), 8.0)
        remote = zenoh.Locality.REMOTE  # not the subscribers of this test's own session
        probes = [
            d.session.declare_publisher(k, allowed_destination=remote)
            for k in (keys.occupancy(SITE), keys.identity(SITE, "probe"), keys.radio(SITE, "p"))
        ]
        try:
            _until(
                "the example's subscribers", lambda: all(p.matching_status.matching for p in probes)
            )
        finally:
            for p in probes:
                p.undeclare()  # type: ignore[no-untyped-call]
        rec = _scene(tmp_path, frames=45)
        n_radio = len(d.radio)
        occ, ident = d.feed(rec, offset_ms=d.last_t + 60_000 - _frame_times(rec)[0], speed=8.0)
        radio = len(d.radio) - n_radio
        want_occ, want = len(occ), len(occ) + len(ident) + radio

        def live() -> int:
            return sum(not x.startswith(b"state: ") for x in got)

        take(lambda: live() >= want, 8.0)
        assert live() == want, f"{live()} of {want} lines so far"
    finally:
        proc.send_signal(signal.SIGINT)  # Ctrl-C
        try:
            _, err = proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            _, err = proc.communicate()
            pytest.fail(
                "the example did not exit within 10 s of Ctrl-C; its stderr: "
                + err.decode(errors="replace")[-2000:]
            )
        reader.join(timeout=5)
    while not lines.empty():
        got.append(lines.get())
    assert proc.returncode == 0, err.decode(errors="replace")
    text = [x.decode("utf-8").rstrip("\n") for x in got]
    bad = [x for x in text if not LINE.fullmatch(x)]
    assert not bad, bad[:3]
    assert sum(x.startswith("t=") for x in text) == want_occ
    assert sum(" by its rings: " in x for x in text) == radio > 0


# -- separate daemons --------------------------------------------------------------------------
def test_without_tracking_fixed_confidence_and_no_identity(tmp_path: Path) -> None:
    rec = _scene(tmp_path, frames=20)
    with _daemon("--method", "trilateration", ident="qa-plain") as d:  # no --model
        got, ident = d.feed(rec, speed=8.0)
        c = d.counters()
        people = [p for x in got for p in _unpack(x)["people"]]
        assert people
        for p in people:
            assert set(p) == PERSON  # no device_confidence
            assert (p["track"], p["device"], p["confidence"], p["error_m"]) == (
                None, None, 0.5, 1.0,
            )  # fmt: skip
        assert ident == d.identity == [] and c.get("identity_published", 0) == 0
        assert d.get(keys.state_identity(SITE, "*")) == []


def test_state_identity_is_kept_for_the_ttl_also_when_frames_stop(tmp_path: Path) -> None:
    rec = _scene(tmp_path, frames=15)
    ttl_ms = 600
    with _daemon(*_model_flags("--identity-ttl-s", str(ttl_ms / 1000)), ident="qa-ttl") as d:
        d.feed(rec, speed=8.0)
        _until("identities", lambda: d.identity)

        def answers() -> list[dict[str, Any]]:
            asked = _now_ms()
            out = [_unpack(r.ok.payload.to_bytes()) for r in d.get(keys.state_identity(SITE, "*"))
                   if r.ok is not None]  # fmt: skip
            # the payload's `published` at most the TTL before the daemon's clock at the query
            assert all(asked - m["published"] <= ttl_ms for m in out), (asked, out)
            return out

        assert answers()
        # a new run numbers its tracks from 0 again (protocol.md, `people[].track`)
        assert min(p["track"] for _, _, x in d.occupancy for p in _unpack(x)["people"]) == 0
        assert "a restarted daemon numbers its tracks from 0 again" in " ".join(PROTOCOL.split())
        _until("the identities to expire", lambda: not answers(), timeout=6.0)
        [occ] = d.get(keys.state_occupancy(SITE))  # the occupancy stays, with its old t
        assert occ.ok is not None and _unpack(occ.ok.payload.to_bytes())["t"] == d.last_t
