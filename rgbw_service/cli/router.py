"""``rgbw router``: a Zenoh router from the Python binding, for set-ups without zenohd.

The session is always a router: ``--mode`` offers only ``router``, and a config file or a
``--cfg`` that sets another mode is refused. Without ``--listen`` or a config file it listens on
``tcp/127.0.0.1:7447``. Multicast scouting is off unless the config file or a ``--cfg`` turns it
on (``deploy/README.md``: peers find the router through its endpoint). It prints the endpoints
its configuration listens on.
"""

from __future__ import annotations

import argparse
import threading
from typing import Any

from rgbw_service.cli.signals import stop_on_signals
from rgbw_service.errors import InputError
from rgbw_service.transport.zenoh_config import (
    ZenohSettings,
    add_zenoh_arguments,
    build_config,
    config_value,
    endpoints_of,
    open_session,
    settings_from_args,
)

DEFAULT_LISTEN = "tcp/127.0.0.1:7447"


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "router",
        help="run a Zenoh router (the binding's router mode) until interrupted",
        description=(
            "Run a Zenoh router until interrupted. It listens on --listen (default "
            f"{DEFAULT_LISTEN} without a config file); multicast scouting is off unless the "
            "config file or --cfg 'scouting/multicast/enabled:true' turns it on."
        ),
    )
    add_zenoh_arguments(p, modes=("router",))
    p.set_defaults(func=run)


def _file_mode(settings: ZenohSettings) -> None:
    """Refuse a config file that makes the session something else than a router."""
    if settings.config_file is None:
        return
    mode = config_value(build_config(ZenohSettings(config_file=settings.config_file)), "mode")
    if mode not in (None, "router"):
        raise InputError(
            f"--config {settings.config_file}: mode is {mode!r}; rgbw router runs only a router "
            "(expected mode 'router' or no mode)"
        )


def run(args: argparse.Namespace, stop: threading.Event | None = None) -> int:
    settings = settings_from_args(args)
    _file_mode(settings)
    settings = settings.model_copy(update={"mode": "router"})
    if not settings.listen and settings.config_file is None:
        settings = settings.model_copy(update={"listen": (DEFAULT_LISTEN,)})
    conf = build_config(settings)
    mode = config_value(conf, "mode")
    if mode != "router":  # only a --cfg, applied last, can change it
        raise InputError(f"--cfg mode: rgbw router runs only a router, got {mode!r}")
    if config_value(conf, "scouting/multicast/enabled") is None:  # Zenoh's default would be on
        conf.insert_json5("scouting/multicast/enabled", "false")
    listening = endpoints_of(conf, "listen")
    stop = stop or threading.Event()
    with stop_on_signals(stop), open_session(conf) as session:
        shown = ", ".join(listening) or "no endpoint"
        print(f"rgbw router {session.zid()} listening on {shown}", flush=True)
        stop.wait()
    return 0
