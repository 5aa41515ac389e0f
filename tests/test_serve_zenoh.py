"""rgbw-serve over real Zenoh sessions on loopback (multicast scouting off)."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import zenoh
from serve_fakes import OracleEngine, write_scene

from rgbw_service.cli.main import build_parser
from rgbw_service.recording import Recording
from rgbw_service.serve.node import ServeNode
from rgbw_service.serve.replay import replay
from rgbw_service.serve.service import Service
from rgbw_service.transport import (
    ZenohPublisher,
    build_config,
    free_port,
    loopback_settings,
)
from rgbw_service.wire import codec, keys


def wait_for(cond: Callable[[], object], timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError("timed out")
        time.sleep(0.01)


@pytest.fixture
def sessions() -> Iterator[tuple[zenoh.Session, zenoh.Session, zenoh.Session]]:
    port = free_port()
    with (
        zenoh.open(build_config(loopback_settings(listen=port))) as serve,
        zenoh.open(build_config(loopback_settings(connect=[port]))) as src,
        zenoh.open(build_config(loopback_settings(connect=[port]))) as lbs,
    ):
        yield serve, src, lbs


def _matched(session: zenoh.Session, key: str) -> None:
    """Wait until a subscriber of ``key`` declared elsewhere is known to ``session``."""
    probe = session.declare_publisher(key)
    wait_for(lambda: probe.matching_status.matching)
    probe.undeclare()


def _start(session: zenoh.Session, rec: Recording, ident: str = "t1") -> tuple[Service, ServeNode]:
    svc = Service(rec.site, OracleEngine(rec), ZenohPublisher(session), wait_ms=50)
    node = ServeNode(session, svc, ident=ident)
    svc.start()
    return svc, node


def test_replay_serve_subscriber_and_late_joiner(
    tmp_path: Path, sessions: tuple[zenoh.Session, zenoh.Session, zenoh.Session]
) -> None:
    serve, src, lbs = sessions
    rec = write_scene(tmp_path, frames=20)
    got: list[bytes] = []
    sub = lbs.declare_subscriber(keys.occupancy("lab"), lambda s: got.append(s.payload.to_bytes()))
    svc, node = _start(serve, rec)
    try:
        pub = ZenohPublisher(src)
        fg = src.declare_publisher(keys.fg("lab", "cam0"))
        wait_for(lambda: fg.matching_status.matching)
        _matched(serve, keys.occupancy("lab"))
        stats = replay(rec, pub, speed=4.0)
        assert stats.published == 20 + 5
        wait_for(lambda: svc.snapshot()["counters"].get("frames_published", 0) == 20)
        wait_for(lambda: len(got) == 20)
        people = [codec.decode_occupancy(g)[2] for g in got]
        assert all(len(p) == 2 for p in people)
        # A late joiner asks for the state.
        [occ] = list(lbs.get(keys.state_occupancy("lab"), timeout=5.0))
        assert occ.ok is not None and occ.ok.payload.to_bytes() == got[-1]
        ids = list(lbs.get(keys.state_identity("lab", "*"), timeout=5.0))
        assert [str(r.ok.key_expr) for r in ids if r.ok] == [
            keys.state_identity("lab", "aa:bb:cc:00:00:01")
        ]
        status = list(lbs.get(keys.status("lab", "serve", "t1"), timeout=5.0))
        body = codec.unpack(status[0].ok.payload.to_bytes())  # type: ignore[union-attr]
        assert body["counters"]["frames_published"] == 20
        alive = list(lbs.liveliness().get("rgbw/lab/alive/serve/*", timeout=5.0))
        assert [str(a.ok.key_expr) for a in alive if a.ok] == ["rgbw/lab/alive/serve/t1"]
        fg.undeclare()
        pub.close()
    finally:
        svc.stop()
        node.close()
        sub.undeclare()


def test_malformed_payloads_are_counted_while_good_ones_flow(
    tmp_path: Path, sessions: tuple[zenoh.Session, zenoh.Session, zenoh.Session]
) -> None:
    serve, src, _ = sessions
    rec = write_scene(tmp_path, frames=10)
    svc, node = _start(serve, rec)
    try:
        junk = src.declare_publisher("rgbw/lab/rss/junk")
        wait_for(lambda: junk.matching_status.matching)
        _matched(src, keys.fg("lab", "cam0"))
        for _ in range(5):
            junk.put(b"\x00not msgpack")
        pub = ZenohPublisher(src)
        replay(rec, pub, speed=2.0)
        wait_for(lambda: svc.snapshot()["counters"].get("frames_published", 0) == 10)
        wait_for(lambda: svc.snapshot()["counters"].get("invalid", 0) == 5)
        junk.undeclare()
        pub.close()
    finally:
        svc.stop()
        node.close()


def test_restart_resumes(
    tmp_path: Path, sessions: tuple[zenoh.Session, zenoh.Session, zenoh.Session]
) -> None:
    serve, src, lbs = sessions
    rec = write_scene(tmp_path, frames=10)
    got: list[bytes] = []
    sub = lbs.declare_subscriber(keys.occupancy("lab"), lambda s: got.append(s.payload.to_bytes()))
    pub = ZenohPublisher(src)
    for run in range(2):
        svc, node = _start(serve, rec, ident=f"r{run}")
        try:
            _matched(serve, keys.occupancy("lab"))
            _matched(src, keys.fg("lab", "cam0"))
            replay(rec, pub, speed=2.0)
            wait_for(lambda n=run: len(got) == 10 * (n + 1))
        finally:
            svc.stop()
            node.close()
    pub.close()
    sub.undeclare()


def test_client_mode_through_rgbw_router(tmp_path: Path) -> None:
    port = free_port()
    stop = threading.Event()
    args = build_parser().parse_args(
        ["router", "--listen", f"tcp/127.0.0.1:{port}", "--no-multicast-scouting"]
    )
    th = threading.Thread(target=args.func, args=(args, stop), daemon=True)
    th.start()
    rec = write_scene(tmp_path, frames=8)
    client = loopback_settings(connect=[port]).model_copy(update={"mode": "client", "listen": ()})
    time.sleep(0.5)
    try:
        with (
            zenoh.open(build_config(client)) as a,
            zenoh.open(build_config(client)) as b,
        ):
            got: list[bytes] = []
            sub = b.declare_subscriber(
                keys.occupancy("lab"), lambda s: got.append(s.payload.to_bytes())
            )
            svc, node = _start(a, rec)
            try:
                pub = ZenohPublisher(b)
                _matched(a, keys.occupancy("lab"))
                _matched(b, keys.fg("lab", "cam0"))
                replay(rec, pub, speed=2.0)
                wait_for(lambda: len(got) == 8)
                pub.close()
            finally:
                svc.stop()
                node.close()
                sub.undeclare()
    finally:
        stop.set()
        th.join(timeout=10)


def test_replay_then_record_gives_back_the_same_stream(tmp_path: Path) -> None:
    rec = write_scene(tmp_path / "in", frames=15)
    port = free_port()
    out = tmp_path / "out"
    stop = threading.Event()
    args = build_parser().parse_args(
        [
            "record",
            "--site",
            str(tmp_path / "in" / "site.json"),
            "-o",
            str(out),
            "--listen",
            f"tcp/127.0.0.1:{port}",
            "--no-multicast-scouting",
        ]
    )
    th = threading.Thread(target=args.func, args=(args, stop), daemon=True)
    th.start()
    try:
        with zenoh.open(build_config(loopback_settings(connect=[port]))) as src:
            probe = src.declare_publisher(keys.rss("lab", "probe"))
            wait_for(lambda: probe.matching_status.matching)
            probe.undeclare()
            _matched(src, keys.fg("lab", "cam0"))
            pub = ZenohPublisher(src)
            replay(rec, pub, speed=8.0)
            pub.close()
            time.sleep(0.3)
    finally:
        stop.set()
        th.join(timeout=10)
    assert (out / "stream.msgpack").read_bytes() == (
        tmp_path / "in" / "stream.msgpack"
    ).read_bytes()
    assert Recording(out).site == rec.site


def test_example_consumer_needs_nothing_from_rgbw(tmp_path: Path) -> None:
    """examples/lbs_consumer.py, run in a clean interpreter, gets state and live updates."""
    import subprocess
    import sys

    rec = write_scene(tmp_path, frames=40)
    port = free_port()
    with zenoh.open(build_config(loopback_settings(listen=port))) as serve:
        svc, node = _start(serve, rec)
        try:
            pub = ZenohPublisher(serve)
            replay(rec, pub, speed=float("inf"))  # local delivery: state exists before the get
            wait_for(lambda: svc.state_occupancy() is not None)
            example = Path(__file__).parent.parent / "examples" / "lbs_consumer.py"
            proc = subprocess.Popen(
                [
                    sys.executable,
                    "-I",
                    str(example),
                    "--site",
                    "lab",
                    "--connect",
                    f"tcp/127.0.0.1:{port}",
                    "--seconds",
                    "4",
                ],
                stdout=subprocess.PIPE,
                text=True,
            )
            time.sleep(2.0)
            replay(rec, pub, speed=8.0, offset_ms=60_000)  # later frames: not "late"
            out, _ = proc.communicate(timeout=30)
            pub.close()
        finally:
            svc.stop()
            node.close()
    assert proc.returncode == 0
    assert "state: 2 people" in out
    assert "state: aa:bb:cc:00:00:01 at" in out
    assert "aa:bb:cc:00:00:01: (" in out  # a live identity update
