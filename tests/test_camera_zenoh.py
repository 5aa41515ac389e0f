"""The camera agent over real Zenoh sessions on loopback (multicast scouting off).

``rgbw camera`` on a simulated video publishes masks that another session receives, answers
its status queryable and holds its liveliness token; then video → agent → ``rgbw-serve``'s
service → occupancy.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, cast

import numpy as np
import pytest
import zenoh

from rgbw_service.camera.agent import CameraAgent
from rgbw_service.camera.source import OpenCVSource
from rgbw_service.camera.subtract import ForegroundExtractor
from rgbw_service.cli.camera import run as camera_run
from rgbw_service.cli.main import build_parser
from rgbw_service.methods import registry
from rgbw_service.serve.engine import LocalizerEngine, warm_up
from rgbw_service.serve.node import ServeNode
from rgbw_service.serve.service import Service
from rgbw_service.sim import SimConfig, clean_masks, render_video
from rgbw_service.site.default import default_site
from rgbw_service.transport import ZenohPublisher, build_config, free_port, loopback_settings
from rgbw_service.transport._compat import undeclare
from rgbw_service.wire import codec, keys

SITE = default_site()
LEAD = 10  # lead-in frames of the video = the agent's learning frames
CFG = SimConfig(seconds=2.0, seed=11)


def wait_for(cond: Callable[[], object], timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError("timed out")
        time.sleep(0.01)


@pytest.fixture(scope="module")
def video(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("video") / "scene.avi"
    return render_video(CFG, path, lead_in=LEAD, scale=2)


def test_rgbw_camera_publishes_masks_status_and_liveliness(video: Path, tmp_path: Path) -> None:
    site_file = tmp_path / "site.json"
    site_file.write_text(SITE.to_json(), encoding="utf-8")
    port = free_port()
    with zenoh.open(build_config(loopback_settings(listen=port))) as other:
        got: list[tuple[str, bytes]] = []
        lock = threading.Lock()

        def on_mask(s: zenoh.Sample) -> None:
            with lock:
                got.append((str(s.key_expr), s.payload.to_bytes()))

        sub = other.declare_subscriber(keys.fg_all("lab"), on_mask)
        args = build_parser().parse_args(
            [
                "camera",
                "--site",
                str(site_file),
                "--camera",
                "cam0",
                "--source",
                str(video),
                "--learning-frames",
                str(LEAD),
                "--max-fps",
                "60",
                "--loop",  # keep publishing while the test looks
                "--id",
                "edge1",
                "--listen",
                f"tcp/127.0.0.1:{free_port()}",
                "--connect",
                f"tcp/127.0.0.1:{port}",
                "--no-multicast-scouting",
            ]
        )
        assert args.func is camera_run
        stop = threading.Event()
        codes: list[int] = []
        th = threading.Thread(target=lambda: codes.append(args.func(args, stop)), daemon=True)
        th.start()
        try:
            wait_for(lambda: len(got) >= 20)
            with lock:
                first = list(got)
            assert {k for k, _ in first} == {keys.fg("lab", "cam0")}
            frames = [codec.decode_fg(p) for _, p in first]
            assert all(f.camera == "cam0" and f.mask.shape == (120, 160) for f in frames)
            ts = [f.t for f in frames]
            assert ts == sorted(ts) and len(set(ts)) == len(ts)
            assert abs(ts[-1] - time.time() * 1000) < 10_000  # stamped with the wall clock
            assert sum(int(f.mask.any()) for f in frames) >= len(frames) // 2  # people seen
            status = list(other.get(keys.status("lab", "camera", "edge1"), timeout=5.0))
            assert len(status) == 1 and status[0].ok is not None
            body = codec.unpack(status[0].ok.payload.to_bytes())
            assert body["role"] == "camera" and body["id"] == "edge1"
            assert body["camera"] == "cam0" and body["health"] == "ok"
            assert body["counters"]["learning"] == LEAD
            assert body["counters"]["published"] >= len(first)
            alive = list(other.liveliness().get("rgbw/lab/alive/camera/*", timeout=5.0))
            assert [str(a.ok.key_expr) for a in alive if a.ok] == ["rgbw/lab/alive/camera/edge1"]
        finally:
            stop.set()
            th.join(timeout=10)
        assert not th.is_alive() and codes == [0]
        # the token is withdrawn when the agent stops
        wait_for(lambda: not list(other.liveliness().get("rgbw/lab/alive/camera/*", timeout=2.0)))
        undeclare(sub)


def _mask_method() -> str:
    """A localization method that reads the masks and needs no fitted model, or skip."""
    methods = registry.available()
    for name in ("o-lasso",):
        if name in methods and not methods[name].needs_model:
            return name
    pytest.skip("no model-free mask-based localization method (o-lasso) is registered yet")


def test_video_agent_serve_occupancy(video: Path) -> None:
    method = _mask_method()  # skips only when the method is absent
    port = free_port()
    with (
        zenoh.open(build_config(loopback_settings(listen=port))) as serve,
        zenoh.open(build_config(loopback_settings(connect=[port]))) as cam,
        zenoh.open(build_config(loopback_settings(connect=[port]))) as lbs,
    ):
        got: list[bytes] = []
        sub = lbs.declare_subscriber(
            keys.occupancy("lab"), lambda s: got.append(s.payload.to_bytes())
        )
        engine = LocalizerEngine(registry.build(method, SITE, None))
        # as rgbw-serve does before it is announced: numba's kernels are compiled (with a cold
        # cache, the least-squares one took ≈ 20 s of the first busy frame)
        warm_up(lambda: LocalizerEngine(registry.build(method, SITE, None)), SITE)
        svc = Service(SITE, engine, ZenohPublisher(serve), wait_ms=50)
        node = ServeNode(serve, svc, ident="live")
        svc.start()
        pub = ZenohPublisher(cam)
        try:
            for session, key in ((cam, keys.fg("lab", "cam0")), (serve, keys.occupancy("lab"))):
                probe = session.declare_publisher(key)

                def matched(p: zenoh.Publisher = probe) -> bool:
                    # the stubs type it as bool; it is a MatchingStatus (always truthy)
                    return bool(cast(Any, p.matching_status).matching)

                wait_for(matched)
                undeclare(probe)
            agent = CameraAgent(
                SITE,
                "cam0",
                lambda: OpenCVSource(str(video)),
                pub,
                extractor=ForegroundExtractor(learning_frames=LEAD),
                max_fps=30.0,
            )
            counters = agent.run()
            assert counters["published"] == CFG.n_frames and counters["failed"] == 0
            wait_for(lambda: svc.snapshot()["counters"].get("frames_received", 0) == CFG.n_frames)

            def settled() -> bool:
                c = svc.snapshot()["counters"]
                done = c.get("frames_published", 0) + c["frames_skipped"]
                return bool(done + c.get("engine_errors", 0) == CFG.n_frames)

            wait_for(settled, timeout=30.0)
            c = svc.snapshot()["counters"]
            assert c.get("engine_errors", 0) == 0 and c.get("invalid", 0) == 0
            wait_for(lambda: len(got) == c["frames_published"])
            assert len(got) == CFG.n_frames - c["frames_skipped"] > 0
            occ = [codec.decode_occupancy(g) for g in got]
            assert [o[0] for o in occ] == sorted(o[0] for o in occ)
            # Frames flow end to end; how well people are localized is measured elsewhere
            # (rgbw eval on recordings), not by this plumbing test. The scene is not empty:
            assert sum(int(m.mask.any()) for m in clean_masks(CFG)) == CFG.n_frames
            assert np.mean([len(o[2]) for o in occ]) > 0
        finally:
            pub.close()
            svc.stop()
            node.close()
            undeclare(sub)
