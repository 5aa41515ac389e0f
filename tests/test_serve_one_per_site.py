"""A second rgbw-serve on a site is warned about at start-up: both would publish the site's
occupancy and identity keys, and an LBS consumer could not tell their outputs apart."""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path

import pytest
import zenoh

from rgbw_service.cli import serve as serve_cli
from rgbw_service.transport import (
    Presence,
    build_config,
    free_port,
    live_idents,
    loopback_settings,
)
from rgbw_service.wire import keys

DATA = Path(__file__).parent / "data" / "golden_scene"


def test_live_idents_lists_the_other_daemons_of_the_site() -> None:
    port = free_port()
    with (
        zenoh.open(build_config(loopback_settings(listen=port))) as a,
        zenoh.open(build_config(loopback_settings(connect=[port]))) as b,
        Presence(a, site="lab", role="serve", ident="first", snapshot=dict),
        Presence(a, site="other", role="serve", ident="elsewhere", snapshot=dict),
        Presence(a, site="lab", role="camera", ident="cam0", snapshot=dict),
    ):
        deadline = time.monotonic() + 10
        while not live_idents(b, "lab", "serve") and time.monotonic() < deadline:
            time.sleep(0.05)
        assert live_idents(b, "lab", "serve") == ["first"]
        assert serve_cli.warn_of_other_daemons(b, "lab", "first") == []  # itself


def test_a_second_daemon_on_the_site_warns_at_start_up(caplog: pytest.LogCaptureFixture) -> None:
    mine, port = free_port(), free_port()
    args = serve_cli.build_parser().parse_args(
        ["--site", str(DATA / "recording"), "--no-warm-up", "--id", "second",
         "--listen", f"tcp/127.0.0.1:{port}", "--connect", f"tcp/127.0.0.1:{mine}",
         "--no-multicast-scouting", "--method", "ring-only", "--model", str(DATA / "model.json"),
         "--no-self-calibration"]
    )  # fmt: skip
    stop = threading.Event()
    caplog.set_level(logging.WARNING, logger="rgbw.serve")
    with (
        zenoh.open(build_config(loopback_settings(listen=mine))) as session,
        Presence(session, site="lab", role="serve", ident="first", snapshot=dict),
    ):
        th = threading.Thread(target=serve_cli.run, args=(args, stop), daemon=True)
        th.start()
        try:
            alive = keys.alive("lab", "serve", "second")
            deadline = time.monotonic() + 20
            while time.monotonic() < deadline and not [
                r for r in session.liveliness().get(alive, timeout=1.0) if r.ok
            ]:
                time.sleep(0.05)
        finally:
            stop.set()
            th.join(timeout=10)
    warned = [r.getMessage() for r in caplog.records if "another rgbw-serve" in r.getMessage()]
    assert len(warned) == 1 and "of site 'lab' is alive (first;" in warned[0]
