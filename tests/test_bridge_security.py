"""Security review of the phone bridge: slow clients, memory, token checks, files, warnings.

The connection limits depend on uvicorn, so those tests run the bridge's own uvicorn
configuration (:func:`phone_bridge.server.uvicorn_config`) on 127.0.0.1 port 0 in a thread.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import socket
import ssl
import stat
import subprocess
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
import uvicorn

from phone_bridge import BridgeSettings, FakeClock, TokenStore, create_app
from phone_bridge.cli import main
from phone_bridge.server import ServeOptions, plaintext_warning, uvicorn_config
from phone_bridge.testing import AppClient
from phone_bridge.tokens import add_token, new_token
from rgbw_service.errors import InputError
from rgbw_service.site.default import default_site
from rgbw_service.transport import MemoryPublisher

NOW = 1_700_000_000_000
TOKEN, ENTRY = new_token(name="app", sites=["lab"], n=256)
HEADERS = {"Authorization": f"Bearer {TOKEN}", "Content-Type": "application/json"}
PHONE = "/v1/sites/lab/phones/ph/rss"


def _head(length: int, *, token: bool = True) -> bytes:
    """The head of a phone POST announcing a ``length``-byte JSON body."""
    auth = f"Authorization: Bearer {TOKEN}\r\n" if token else ""
    return (
        f"POST {PHONE} HTTP/1.1\r\nHost: x\r\n{auth}Content-Type: application/json\r\n"
        f"Content-Length: {length}\r\n\r\n"
    ).encode()


def _app(settings: BridgeSettings | None = None, clock: FakeClock | None = None) -> Any:
    return create_app(
        site=default_site(),
        tokens=TokenStore((ENTRY,)),
        publisher=MemoryPublisher(),
        settings=settings,
        clock=clock or FakeClock(NOW),
    )


@contextmanager
def _running(settings: BridgeSettings, options: ServeOptions) -> Iterator[tuple[int, Any]]:
    """The bridge under its own uvicorn configuration in a thread; yields (port, app)."""
    app = _app(settings)
    server = uvicorn.Server(uvicorn_config(app, options, settings))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 10
    while not server.started and time.monotonic() < deadline:
        time.sleep(0.01)
    assert server.started
    try:
        yield server.servers[0].sockets[0].getsockname()[1], app
    finally:
        server.should_exit = True
        thread.join(10)


@pytest.fixture
def live() -> Iterator[tuple[int, Any]]:
    """The bridge on port 0 with short timeouts and at most 3 connections."""
    settings = BridgeSettings(header_timeout_s=0.3, body_timeout_s=0.3, max_connections=3)
    with _running(settings, ServeOptions(port=0, log_level="warning")) as running:
        yield running


def _closed_within(sock: socket.socket, seconds: float) -> bytes | None:
    """What the server sent before closing ``sock`` within ``seconds``; None if still open."""
    sock.settimeout(seconds)
    got = b""
    try:
        while chunk := sock.recv(4096):
            got += chunk
    except TimeoutError:
        return None
    except ConnectionResetError:
        pass
    return got


def test_slow_headers_and_silent_connections_are_closed(live: tuple[int, Any]) -> None:
    port, _ = live
    silent = socket.create_connection(("127.0.0.1", port))
    slow = socket.create_connection(("127.0.0.1", port))
    slow.sendall(b"POST /v1/sites/lab/phones/ph/rss HTTP/1.1\r\nHost: x\r\n")  # never ends
    try:
        assert _closed_within(silent, 2.0) == b""
        assert _closed_within(slow, 2.0) == b""
    finally:
        silent.close()
        slow.close()


def test_a_slow_body_is_a_408_and_the_connection_closes(live: tuple[int, Any]) -> None:
    port, app = live
    with socket.create_connection(("127.0.0.1", port)) as sock:
        sock.sendall(_head(1000) + b"{")
        got = _closed_within(sock, 2.0)
    assert got is not None and got.startswith(b"HTTP/1.1 408 ")
    body = json.loads(got.split(b"\r\n\r\n", 1)[1])
    assert body["errors"][0]["field"] == "body"
    assert body["errors"][0]["reason"] == "body not received within 0.3 s (1 bytes came)"
    assert app.state.bridge.counters.snapshot()["refused_requests"] == {"408": 1}


def test_an_unread_body_after_a_401_does_not_hold_the_connection(live: tuple[int, Any]) -> None:
    port, _ = live
    with socket.create_connection(("127.0.0.1", port)) as sock:
        sock.sendall(_head(1_000_000_000, token=False))
        sock.settimeout(2.0)
        assert sock.recv(12) == b"HTTP/1.1 401"
        end = time.monotonic() + 3.0
        closed = False
        while time.monotonic() < end and not closed:  # trickle the body: keep-alive resets
            try:
                sock.sendall(b"x")
                sock.settimeout(0.1)
                closed = _peer_closed(sock)
            except (BrokenPipeError, ConnectionResetError):
                closed = True
        assert closed


def _peer_closed(sock: socket.socket) -> bool:
    """Whether the server closed ``sock`` (what it still sent is read and dropped)."""
    try:
        while chunk := sock.recv(4096):
            del chunk
        return True
    except TimeoutError:
        return False


def test_connections_beyond_max_connections_are_answered_503(live: tuple[int, Any]) -> None:
    port, _ = live
    held = [socket.create_connection(("127.0.0.1", port)) for _ in range(3)]
    try:
        time.sleep(0.05)
        with socket.create_connection(("127.0.0.1", port)) as sock:
            sock.sendall(b"GET /v1/health HTTP/1.1\r\nHost: x\r\n\r\n")
            sock.settimeout(2.0)
            assert sock.recv(12) == b"HTTP/1.1 503"
    finally:
        for s in held:
            s.close()


def test_the_access_log_shows_no_token(
    live: tuple[int, Any], caplog: pytest.LogCaptureFixture
) -> None:
    port, _ = live
    logging.getLogger("uvicorn.access").setLevel(logging.INFO)
    caplog.set_level(logging.DEBUG)
    with socket.create_connection(("127.0.0.1", port)) as sock:
        body = json.dumps({"sent": NOW, "samples": [{"t": NOW, "rss": {"A1": -60.0}}]})
        sock.sendall(_head(len(body)) + body.encode())
        got = _closed_within(sock, 2.0)
    assert got is not None and got.startswith(b"HTTP/1.1 202")
    assert b"server:" not in got.lower()  # no Server header (uvicorn's default names itself)
    text = "\n".join(f"{r.getMessage()} {r.args}" for r in caplog.records)
    assert PHONE in text  # the access log line was captured
    secret = TOKEN.split("_", 2)[2]  # pbt_<id>_<secret>: the secret may itself hold "_"
    assert TOKEN not in text and secret and secret not in text


def test_a_client_that_goes_away_mid_body_is_no_internal_error(
    live: tuple[int, Any], caplog: pytest.LogCaptureFixture
) -> None:
    port, app = live
    with socket.create_connection(("127.0.0.1", port)) as sock:
        sock.sendall(_head(1000) + b"{")
        time.sleep(0.1)
    time.sleep(0.2)
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING]
    assert app.state.bridge.counters.snapshot()["refused_requests"] == {}


def test_rotating_long_device_ids_keep_memory_bounded() -> None:
    settings = BridgeSettings(max_tracked_sources=5, token_burst=1000)
    app = _app(settings)
    bridge = app.state.bridge
    body = json.dumps({"sent": NOW, "samples": [{"t": NOW, "rss": {"A1": -60.0}}]})
    with AppClient(app) as client:
        for i in range(20):
            device = f"d{i}-" + "x" * 8000  # a request line holds ids this long
            r = client.post(f"/v1/sites/lab/phones/{device}/rss", content=body, headers=HEADERS)
            assert r.status_code == 202
    for keys in (bridge.device_limits._buckets, bridge.ingest.offsets._obs):
        assert len(keys) == 5
        assert max(len(k) for k in keys) <= 64
    assert bridge.ingest.offsets.estimate("phone:d19-" + "x" * 8000) == 0


def test_wrong_secrets_of_a_known_token_id_are_limited(monkeypatch: pytest.MonkeyPatch) -> None:
    calls = []
    real = type(ENTRY.kdf).derive

    def counting(self: Any, secret: str) -> bytes:
        calls.append(secret)
        return real(self, secret)

    monkeypatch.setattr(type(ENTRY.kdf), "derive", counting)
    wrong = {**HEADERS, "Authorization": f"Bearer pbt_{ENTRY.id}_{'A' * 43}"}
    with AppClient(_app()) as client:
        answers = [client.post(PHONE, content="{}", headers=wrong) for _ in range(30)]
        assert [r.status_code for r in answers[:10]] == [401] * 10
        assert {r.status_code for r in answers[10:]} == {429}
        assert answers[10].headers["Retry-After"] == "1"
        assert answers[10].json()["errors"][0]["field"] == "headers.authorization"
        assert len(calls) == 10  # no scrypt for the refused ones
        r = client.post(PHONE, content="{}", headers=HEADERS)  # the clock has not moved
    assert r.status_code == 429


def test_a_verified_token_is_not_limited_by_wrong_secrets() -> None:
    body = json.dumps({"sent": NOW, "samples": [{"t": NOW, "rss": {"A1": -60.0}}]})
    wrong = {**HEADERS, "Authorization": f"Bearer pbt_{ENTRY.id}_{'A' * 43}"}
    with AppClient(_app()) as client:
        assert client.post(PHONE, content=body, headers=HEADERS).status_code == 202
        for _ in range(15):
            client.post(PHONE, content="{}", headers=wrong)
        assert client.post(PHONE, content=body, headers=HEADERS).status_code == 202


def test_a_leftover_tmp_file_does_not_widen_the_tokens_file(tmp_path: Path) -> None:
    path = tmp_path / "tokens.json"
    tmp = tmp_path / "tokens.json.tmp"
    tmp.write_text("")
    tmp.chmod(0o644)
    add_token(path, name="app", sites=["lab"], n=256)
    assert stat.S_IMODE(path.stat().st_mode) == 0o600


def test_a_tokens_file_others_may_write_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "tokens.json"
    add_token(path, name="app", sites=["lab"], n=256)
    os.chmod(path, 0o666)
    with pytest.raises(InputError, match=r"may be written by group or others \(mode 0666\)"):
        TokenStore.load(path)


def test_a_tokens_file_others_may_read_is_served_with_a_warning(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    path = tmp_path / "tokens.json"
    add_token(path, name="app", sites=["lab"], n=256)
    os.chmod(path, 0o644)
    assert len(TokenStore.load(path)) == 1
    assert "may be read by group or others (mode 0644)" in caplog.text


def test_token_add_prints_the_secret_on_stdout_only(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "tokens.json"
    assert main(["token", "add", "--tokens", str(path), "--name", "a", "--site", "lab"]) == 0
    out, err = capsys.readouterr()
    secret = out.strip()
    key = secret.split("_", 2)[2]  # the secret part may itself hold "_"
    assert secret.startswith("pbt_") and secret not in err and key and key not in err
    assert key not in path.read_text()


@pytest.mark.parametrize(
    ("host", "tls", "warned"),
    [
        ("127.0.0.1", False, False),
        ("::1", False, False),
        ("localhost", False, False),
        ("0.0.0.0", False, True),
        ("192.168.1.5", False, True),
        ("0.0.0.0", True, False),
    ],
)
def test_plain_http_beyond_loopback_is_warned_of(
    tmp_path: Path, host: str, tls: bool, warned: bool
) -> None:
    pem = tmp_path / "x.pem"
    pem.write_text("")
    files = {"tls_cert": pem, "tls_key": pem} if tls else {}
    warning = plaintext_warning(ServeOptions(host=host, **files))  # type: ignore[arg-type]
    assert (warning is not None) == warned
    if warning:
        assert "bearer tokens and samples cross the network in clear" in warning


def test_an_existing_wider_tokens_file_becomes_0600_on_add(tmp_path: Path) -> None:
    path = tmp_path / "tokens.json"
    add_token(path, name="a", sites=["lab"], n=256)
    os.chmod(path, 0o644)
    add_token(path, name="b", sites=["lab"], n=256)
    assert stat.S_IMODE(path.stat().st_mode) == 0o600


@pytest.mark.skipif(shutil.which("openssl") is None, reason="needs openssl")
@pytest.mark.filterwarnings("ignore:ssl.TLSVersion.TLSv1:DeprecationWarning")
def test_tls_below_1_2_is_refused(tmp_path: Path) -> None:
    cert, key = tmp_path / "cert.pem", tmp_path / "key.pem"
    subprocess.run(
        ["openssl", "req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256",
         "-nodes", "-days", "1", "-subj", "/CN=127.0.0.1", "-keyout", str(key), "-out", str(cert)],
        check=True, capture_output=True,
    )  # fmt: skip
    options = ServeOptions(port=0, tls_cert=cert, tls_key=key, log_level="warning")
    with _running(BridgeSettings(), options) as (port, _):

        def handshake(version: ssl.TLSVersion) -> str:
            ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)
            ctx.check_hostname, ctx.verify_mode = False, ssl.CERT_NONE
            ctx.set_ciphers("DEFAULT:@SECLEVEL=0")  # let the client offer old versions
            ctx.minimum_version = ctx.maximum_version = version
            with (
                socket.create_connection(("127.0.0.1", port), timeout=5) as raw,
                ctx.wrap_socket(raw) as tls,
            ):
                return str(tls.version())

        assert handshake(ssl.TLSVersion.TLSv1_2) == "TLSv1.2"
        for old in (ssl.TLSVersion.TLSv1, ssl.TLSVersion.TLSv1_1):
            with pytest.raises(ssl.SSLError):
                handshake(old)
