"""The phone bridge stops cleanly on SIGTERM and SIGINT (real process, loopback only).

uvicorn re-raises the signal it caught once it has shut down; with Python's default handlers
that killed the bridge by SIGTERM (exit -15, the Zenoh session left unclosed) or ended it with
KeyboardInterrupt (exit 130). It now exits 0, like ``rgbw-serve`` and ``rgbw camera``.
"""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path

import httpx
import pytest
from bridge_process import serve_argv

from rgbw_service.transport import free_port


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_a_signal_stops_the_bridge_with_exit_0(tmp_path: Path, sig: signal.Signals) -> None:
    port = free_port()
    proc = subprocess.Popen(
        serve_argv(tmp_path, port),
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 20
        answer = None
        while time.monotonic() < deadline and answer is None and proc.poll() is None:
            try:
                answer = httpx.get(f"http://127.0.0.1:{port}/v1/health", timeout=2.0)
            except httpx.TransportError:
                time.sleep(0.2)
        assert answer is not None and answer.status_code == 200, proc.stderr
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert "Traceback" not in err
