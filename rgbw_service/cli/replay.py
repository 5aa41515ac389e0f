"""``rgbw replay RECORDING [--speed X] [--loop]``: a simulated site on the bus."""

from __future__ import annotations

import argparse
import signal
import threading
from pathlib import Path
from typing import Any

import zenoh

from rgbw_service.recording.reader import Recording
from rgbw_service.serve.replay import replay, retime_offset
from rgbw_service.transport.publisher import ZenohPublisher
from rgbw_service.transport.zenoh_config import (
    add_zenoh_arguments,
    build_config,
    settings_from_args,
)


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "replay", help="publish a recording onto Zenoh with its original timing"
    )
    p.add_argument("recording", type=Path)
    p.add_argument("--speed", type=float, default=1.0, help="time factor (2 = twice as fast)")
    p.add_argument("--loop", action="store_true", help="start again at the end, times shifted")
    p.add_argument(
        "--retime", action="store_true", help="shift all times so the first record is now"
    )
    add_zenoh_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    rec = Recording(args.recording)
    stop = threading.Event()
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, lambda *_: stop.set())
    conf = build_config(settings_from_args(args))
    with zenoh.open(conf) as session, ZenohPublisher(session) as pub:
        offset = retime_offset(rec) if args.retime else 0
        stats = replay(
            rec, pub, speed=args.speed, loop=args.loop, offset_ms=offset, should_stop=stop.is_set
        )
    print(
        f"published {stats.published} records in {stats.passes} pass(es); "
        f"worst lag behind schedule {stats.late_ms_max:.1f} ms"
    )
    return 0
