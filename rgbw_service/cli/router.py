"""``rgbw router``: a Zenoh router from the Python binding, for set-ups without zenohd."""

from __future__ import annotations

import argparse
import signal
import threading
from typing import Any

import zenoh

from rgbw_service.transport.zenoh_config import (
    ZenohSettings,
    add_zenoh_arguments,
    build_config,
    settings_from_args,
)


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "router", help="run a Zenoh router (the binding's router mode) until interrupted"
    )
    add_zenoh_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace, stop: threading.Event | None = None) -> int:
    settings = settings_from_args(args)
    settings = ZenohSettings(**{**settings.model_dump(), "mode": "router"})
    if not settings.listen and settings.config_file is None:
        settings = ZenohSettings(**{**settings.model_dump(), "listen": ("tcp/127.0.0.1:7447",)})
    stop = stop or threading.Event()
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, lambda *_: stop.set())
        signal.signal(signal.SIGTERM, lambda *_: stop.set())
    with zenoh.open(build_config(settings)) as session:
        print(f"rgbw router {session.zid()} listening on {', '.join(settings.listen)}", flush=True)
        stop.wait()
    return 0
