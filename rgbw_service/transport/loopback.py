"""Zenoh settings that stay on the loopback interface, for tests and benchmarks.

Multicast scouting is off and every endpoint is ``tcp/127.0.0.1:<port>``, so nothing leaves the
machine.
"""

from __future__ import annotations

import socket
from collections.abc import Iterable

from rgbw_service.transport.zenoh_config import ZenohSettings


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def loopback_settings(*, listen: int | None = None, connect: Iterable[int] = ()) -> ZenohSettings:
    """Peer settings that listen on ``tcp/127.0.0.1:<listen>`` and connect to the given ports.

    ``listen=None`` picks a free port, so that a session never listens on all interfaces.
    """
    port = free_port() if listen is None else listen
    return ZenohSettings(
        mode="peer",
        listen=(f"tcp/127.0.0.1:{port}",),
        connect=tuple(f"tcp/127.0.0.1:{p}" for p in connect),
        multicast_scouting=False,
    )
