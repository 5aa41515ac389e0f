"""The phone bridge serves HTTPS when given a certificate (real process, loopback only)."""

from __future__ import annotations

import shutil
import ssl
import subprocess
import time
from pathlib import Path

import httpx
import pytest
from bridge_process import serve_argv

from rgbw_service.transport import free_port

pytestmark = pytest.mark.skipif(shutil.which("openssl") is None, reason="needs openssl")


def test_https_with_a_certificate(tmp_path: Path) -> None:
    cert, key = tmp_path / "cert.pem", tmp_path / "key.pem"
    subprocess.run(
        ["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1",
         "-subj", "/CN=127.0.0.1", "-addext", "subjectAltName=IP:127.0.0.1",
         "-keyout", str(key), "-out", str(cert)],
        check=True, capture_output=True,
    )  # fmt: skip
    port = free_port()
    proc = subprocess.Popen(
        serve_argv(tmp_path, port, "--tls-cert", str(cert), "--tls-key", str(key)),
        stderr=subprocess.PIPE,
    )
    try:
        url = f"https://127.0.0.1:{port}/v1/health"
        deadline = time.monotonic() + 20
        answer = None
        while time.monotonic() < deadline and answer is None:
            try:
                ctx = ssl.create_default_context(cafile=str(cert))
                answer = httpx.get(url, verify=ctx, timeout=2.0)
            except httpx.TransportError:
                time.sleep(0.2)
        assert answer is not None and answer.status_code == 200
        assert answer.json()["status"] == "ok"
        with pytest.raises(httpx.TransportError):  # plain HTTP is not served on that port
            httpx.get(f"http://127.0.0.1:{port}/v1/health", timeout=2.0)
    finally:
        proc.terminate()
        proc.communicate(timeout=20)
