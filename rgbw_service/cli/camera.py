"""``rgbw camera --site SITE --camera ID --source FILE|rtsp://…|INDEX``: the camera agent.

A video file is opened and its first frame checked before the Zenoh session is opened: a file
that is missing or that OpenCV cannot read, or frames that cannot give the site's mask, exit
with code 2. A live source that cannot be opened is retried (see :mod:`rgbw_service.camera.agent`).
When the run ends before a mask was published because every frame went to the background
learning (a file no longer than ``--learning-frames``), the command says so on stderr.
"""

from __future__ import annotations

import argparse
import sys
import threading
from contextlib import nullcontext
from pathlib import Path
from typing import Any

from rgbw_service.camera.agent import CameraAgent
from rgbw_service.camera.source import is_live_spec, open_source
from rgbw_service.camera.subtract import ForegroundExtractor
from rgbw_service.cli.signals import stop_on_signals
from rgbw_service.errors import InputError, SiteError
from rgbw_service.site.model import load_site
from rgbw_service.transport.presence import Presence
from rgbw_service.transport.publisher import ZenohPublisher
from rgbw_service.transport.zenoh_config import (
    add_zenoh_arguments,
    build_config,
    open_session,
    settings_from_args,
)

MAX_FPS = 1000
"""The highest ``--max-fps``: a mask's ``t`` is in ms, and ``rgbw-serve`` drops a second mask
of the same camera and ``t`` as a duplicate."""


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "camera", help="capture a camera, subtract the background, publish foreground masks"
    )
    p.add_argument("--site", type=Path, required=True, help="site file")
    p.add_argument("--camera", required=True, help="the camera's id in the site file")
    p.add_argument("--source", required=True, help="video file, rtsp://… URL or device index")
    p.add_argument(
        "--max-fps",
        type=float,
        default=None,
        help="cap on the capture rate, frames/s (default: none), at most 1000: a file plays "
        "at this rate (without it, at its own fps); a live source's frames over it are skipped",
    )
    subtractors = ("mog2", "knn")  # OpenCV's background subtractors
    p.add_argument("--method", choices=subtractors, default="mog2", help="(default mog2)")
    p.add_argument(
        "--learning-frames",
        type=int,
        default=30,
        help="background-only frames at the start (default 30)",
    )
    p.add_argument("--loop", action="store_true", help="start a file again at its end")
    p.add_argument("--id", dest="ident", default=None, help="agent id (default: the camera id)")
    add_zenoh_arguments(p)
    p.set_defaults(func=run)


def check_arguments(args: argparse.Namespace) -> None:
    """Refuse bad flag values before anything is opened (InputError naming the flag)."""
    if args.learning_frames < 0:
        raise InputError(
            f"--learning-frames: expected 0 or more frames, got {args.learning_frames}"
        )
    if args.max_fps is not None and not 0 < args.max_fps <= MAX_FPS:
        raise InputError(
            f"--max-fps: expected a rate above 0 and at most {MAX_FPS} frames/s "
            f"(masks are stamped in ms), got {args.max_fps:g}"
        )
    if is_live_spec(args.source):
        if args.loop:
            raise InputError(
                f"--loop: applies to a video file only; --source {args.source!r} is a live source"
            )
    elif not Path(args.source).is_file():
        raise InputError(
            "--source: expected a video file, an rtsp://… or http://… URL, a device index or "
            f"/dev/… device, got {args.source!r}: no such file"
        )


def check_file_source(spec: str, extractor: ForegroundExtractor, camera: str) -> None:
    """Open a video file and check its first frame (InputError naming ``--source``)."""
    source = open_source(spec)
    try:
        frame = source.read()
        if frame is None:
            raise InputError(f"--source: {spec!r}: OpenCV opened it but read no frame")
        try:
            extractor.check_frame(frame)
        except InputError as exc:
            raise InputError(f"--source: camera {camera}: {exc}") from None
    finally:
        source.release()


def run(args: argparse.Namespace, stop: threading.Event | None = None) -> int:
    check_arguments(args)
    site = load_site(args.site)
    try:
        cam = site.camera(args.camera)
    except SiteError as exc:
        raise InputError(f"--camera: {exc}") from None
    extractor = ForegroundExtractor(
        out_size=(cam.width, cam.height), method=args.method, learning_frames=args.learning_frames
    )
    if not is_live_spec(args.source):
        check_file_source(args.source, extractor, cam.id)
    with open_session(build_config(settings_from_args(args))) as session:
        publisher = ZenohPublisher(session)
        agent = CameraAgent(
            site,
            cam.id,
            lambda: open_source(args.source),
            publisher,
            extractor=extractor,
            max_fps=args.max_fps,
            loop=args.loop,
        )
        if stop is not None:
            external = stop

            def relay() -> None:
                external.wait()
                agent.stop_event.set()

            threading.Thread(target=relay, daemon=True).start()
        with (
            stop_on_signals(agent.stop_event) if stop is None else nullcontext(),
            Presence(
                session,
                site=site.site,
                role="camera",
                ident=args.ident or cam.id,
                snapshot=agent.snapshot,
            ),
        ):
            counters = agent.run()
        publisher.close()
    print(
        f"camera {cam.id}: captured {counters['captured']}, published {counters['published']}, "
        f"failed {counters['failed']}, reconnects {counters['reconnects']}, "
        f"unmatched {counters['unmatched']}, skipped {counters['skipped']}, "
        f"open failures {counters['open_failures']}"
    )
    if counters["learning"] and not counters["published"]:
        ended = "stopped" if agent.stop_event.is_set() else "the source ended"
        print(
            f"rgbw camera: warning: {ended} after {counters['learning']} frame(s), all used "
            f"for background learning (--learning-frames {args.learning_frames}): "
            "no mask was published",
            file=sys.stderr,
        )
    return 0
