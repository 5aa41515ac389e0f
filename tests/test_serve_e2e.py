"""The real daemon end to end: `rgbw-serve` in its own process, a replayed scene on loopback
Zenoh, and a subscriber whose score of the occupancy it receives matches `rgbw eval --tracked`
on the same recording."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

from rgbw_service.evaluation.localization import LocalizationTally
from rgbw_service.evaluation.runner import evaluate
from rgbw_service.recording import Recording
from rgbw_service.serve.engine import EngineLocalizer, build_engine
from rgbw_service.serve.replay import replay
from rgbw_service.transport import ZenohPublisher, build_config, free_port, loopback_settings
from rgbw_service.wire import codec, keys

DATA = Path(__file__).parent / "data" / "golden_scene"
METHOD = "ring-only"  # fast enough to keep up at any pace; localization quality is tested apart


@pytest.mark.slow
def test_daemon_occupancy_matches_offline_eval() -> None:
    rec = Recording(DATA / "recording")
    model = DATA / "model.json"
    port = free_port()
    cmd = [
        sys.executable, "-m", "rgbw_service.cli.serve", "--site", str(DATA / "recording"),
        "--model", str(model), "--method", METHOD, "--identity", "temporal",
        "--no-self-calibration", "--id", "e2e", "--listen", f"tcp/127.0.0.1:{port}",
        "--no-multicast-scouting",
    ]  # fmt: skip
    daemon = subprocess.Popen(cmd, env=dict(os.environ), stderr=subprocess.PIPE, text=True)
    got: list[bytes] = []
    try:
        with zenoh.open(build_config(loopback_settings(connect=[port]))) as session:
            alive = session.liveliness().declare_subscriber(
                f"rgbw/{rec.site.site}/alive/serve/e2e", history=True
            )
            alive.recv()  # the daemon is up (blocks until its token is seen)
            sub = session.declare_subscriber(
                keys.occupancy(rec.site.site), lambda s: got.append(s.payload.to_bytes())
            )
            pub = ZenohPublisher(session)
            fg = session.declare_publisher(keys.fg(rec.site.site, rec.site.cameras[0].id))
            deadline = time.monotonic() + 20
            while not fg.matching_status.matching and time.monotonic() < deadline:  # type: ignore[attr-defined]
                time.sleep(0.02)
            time.sleep(0.3)
            replay(rec, pub, speed=0.5)
            frames = sum(1 for _ in rec.truth_frames())
            deadline = time.monotonic() + 30
            while len(got) < frames and time.monotonic() < deadline:
                time.sleep(0.05)
            [status] = [r.ok for r in session.get(keys.status(rec.site.site, "serve", "e2e"))]
            counters = codec.unpack(status.payload.to_bytes())["counters"]  # type: ignore[union-attr]
            sub.undeclare()  # type: ignore[no-untyped-call]
            alive.undeclare()  # type: ignore[no-untyped-call]
            fg.undeclare()  # type: ignore[no-untyped-call]
            pub.close()
    finally:
        daemon.send_signal(signal.SIGTERM)
        _, err = daemon.communicate(timeout=30)
    assert daemon.returncode == 0, err
    assert counters["frames_skipped"] == 0 and counters.get("invalid", 0) == 0
    assert len(got) == counters["frames_published"]
    truth = {f.t: f.people_xy() for f in rec.truth_frames()}
    live = LocalizationTally()
    for data in got:
        t, _, people = codec.decode_occupancy(data)
        live.add(np.array([[p.x, p.y] for p in people]).reshape(-1, 2), truth[t])
    engine = build_engine(rec.site, method=METHOD, model=model, identity="temporal")
    offline = evaluate(rec, EngineLocalizer(engine), method=METHOD).primary
    assert live.frames == offline.frames
    assert abs(live.recall - offline.recall) <= 0.02
    assert abs(live.precision - offline.precision) <= 0.02
    assert live.recall > 0.5  # and it is not empty output
