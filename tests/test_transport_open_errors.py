"""A Zenoh session that cannot open, and ``rgbw router``'s mode, endpoints and scouting.

Every session here stays on 127.0.0.1 with multicast scouting off; "unreachable" is a free
loopback port nobody listens on.
"""

from __future__ import annotations

import json
import signal
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import zenoh
from serve_fakes import write_scene

from phone_bridge import cli as bridge_cli
from phone_bridge.tokens import add_token
from rgbw_service.cli import router as router_cli
from rgbw_service.cli import serve as serve_cli
from rgbw_service.cli.main import build_parser, main
from rgbw_service.errors import RgbwError
from rgbw_service.transport import (
    TransportError,
    ZenohSettings,
    build_config,
    free_port,
    loopback_settings,
    open_session,
)


@pytest.fixture(autouse=True)
def keep_signal_handlers() -> Iterator[None]:
    """The commands install SIGINT/SIGTERM handlers when run on the main thread: undo that."""
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    yield
    for s, handler in saved.items():
        signal.signal(s, handler)


@pytest.fixture
def busy_port() -> Iterator[int]:
    """A loopback TCP port that something else is listening on."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        yield int(s.getsockname()[1])


def _unreachable() -> list[str]:
    return ["-m", "client", "-e", f"tcp/127.0.0.1:{free_port()}", "--no-multicast-scouting"]


def _one_error_line(err: str, prog: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"{prog}: error: cannot open the Zenoh session ("), err
    assert "Traceback" not in err and ".rs:" not in err  # no Rust source locations either
    return lines[0]


# -- open_session -----------------------------------------------------------------------------
def test_an_unreachable_router_is_a_transport_error_naming_mode_and_endpoint() -> None:
    port = free_port()
    settings = ZenohSettings(
        mode="client", connect=(f"tcp/127.0.0.1:{port}",), multicast_scouting=False
    )
    with pytest.raises(TransportError) as info:
        open_session(build_config(settings))
    assert isinstance(info.value, RgbwError)
    assert str(info.value) == (
        f"cannot open the Zenoh session (mode client; connect tcp/127.0.0.1:{port}): "
        f"Unable to connect to any of [Single(tcp/127.0.0.1:{port})]!"
    )


def test_a_listen_port_in_use_is_a_transport_error(busy_port: int) -> None:
    with pytest.raises(TransportError, match=r"Address already in use") as info:
        open_session(build_config(loopback_settings(listen=busy_port)))
    assert str(info.value).startswith(
        f"cannot open the Zenoh session (mode peer; listen tcp/127.0.0.1:{busy_port}): "
    )
    assert ".rs:" not in str(info.value)


def test_open_session_opens_a_session() -> None:
    with open_session(build_config(loopback_settings())) as session:
        assert str(session.zid())


# -- every streaming command ------------------------------------------------------------------
def _site(tmp_path: Path) -> str:
    write_scene(tmp_path / "scene", frames=2)
    return str(tmp_path / "scene" / "site.json")


@pytest.mark.parametrize("name", ["record", "replay", "serve", "camera"])
def test_rgbw_commands_report_a_session_that_cannot_open(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str
) -> None:
    site = _site(tmp_path)
    argv = {
        "record": ["record", "--site", site, "-o", str(tmp_path / "rec0")],
        "replay": ["replay", str(tmp_path / "scene")],
        "serve": ["serve", "--site", site, "--method", "trilateration"],
        "camera": ["camera", "--site", site, "--camera", "cam0", "--source", "0"],
    }[name]
    assert main([*argv, *_unreachable()]) == 2
    line = _one_error_line(capsys.readouterr().err, f"rgbw {name}")
    assert "(mode client; connect tcp/127.0.0.1:" in line and "Unable to connect" in line


def test_rgbw_serve_console_script_reports_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["--site", _site(tmp_path), "--method", "trilateration", *_unreachable()]
    assert serve_cli.main(argv) == 2
    _one_error_line(capsys.readouterr().err, "rgbw-serve")


def test_phone_bridge_serve_reports_it(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    tokens = tmp_path / "tokens.json"
    add_token(tokens, name="app", sites=["lab"])
    argv = ["serve", "--site", _site(tmp_path), "--tokens", str(tokens), *_unreachable()]
    assert bridge_cli.main(argv) == 2
    _one_error_line(capsys.readouterr().err, "phone-bridge serve")


def test_phone_bridge_with_the_deploy_client_file_reports_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # deploy/zenoh-client.json5 with its router address replaced by an unreachable loopback one
    port = free_port()
    text = (Path(__file__).resolve().parents[1] / "deploy" / "zenoh-client.json5").read_text()
    conf = tmp_path / "client.json5"
    conf.write_text(text.replace("tcp/192.0.2.10:7447", f"tcp/127.0.0.1:{port}"))
    tokens = tmp_path / "tokens.json"
    add_token(tokens, name="app", sites=["lab"])
    argv = ["serve", "--site", _site(tmp_path), "--tokens", str(tokens), "-c", str(conf)]
    assert bridge_cli.main(argv) == 2
    line = _one_error_line(capsys.readouterr().err, "phone-bridge serve")
    assert f"(mode client; connect tcp/127.0.0.1:{port})" in line


def test_record_leaves_no_directory_when_the_session_cannot_open(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    site, out = _site(tmp_path), tmp_path / "rec0"
    for _ in range(2):  # a second run is refused for the same reason, not "not empty"
        assert main(["record", "--site", site, "-o", str(out), *_unreachable()]) == 2
        _one_error_line(capsys.readouterr().err, "rgbw record")
        assert not out.exists()


def test_record_force_keeps_the_old_recording_when_the_session_cannot_open(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    site, out = _site(tmp_path), tmp_path / "old"
    out.mkdir()
    files = {"stream.msgpack": b"old stream", "truth.csv": b"t,person\n"}
    for name, data in files.items():
        (out / name).write_bytes(data)
    argv = ["record", "--site", site, "-o", str(out), "--force", *_unreachable()]
    assert main(argv) == 2
    _one_error_line(capsys.readouterr().err, "rgbw record")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == files  # nothing lost


def test_router_reports_a_listen_port_in_use(
    busy_port: int, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["router", "--listen", f"tcp/127.0.0.1:{busy_port}"]) == 2
    line = _one_error_line(capsys.readouterr().err, "rgbw router")
    assert f"(mode router; listen tcp/127.0.0.1:{busy_port}): " in line
    assert "Address already in use" in line


# -- rgbw router: mode, help, endpoints, multicast scouting -----------------------------------
def test_router_offers_only_the_router_mode(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["router", "--mode", "peer"])
    assert info.value.code == 2
    assert "argument --mode/-m: invalid choice: 'peer'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["router", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "the Zenoh session mode: router only (the default)" in out
    assert "else peer" not in out and "multicast scouting is off unless" in out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["-c", "FILE"], "mode is 'client'; rgbw router runs only a router"),
        (["--cfg", 'mode:"peer"'], "--cfg mode: rgbw router runs only a router, got 'peer'"),
    ],
)
def test_router_refuses_a_file_or_cfg_of_another_mode(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    argv: list[str],
    message: str,
) -> None:
    monkeypatch.setattr(zenoh, "open", _no_session)
    conf = tmp_path / "z.json5"
    conf.write_text("{ mode: 'client' }")
    argv = [str(conf) if a == "FILE" else a for a in argv]
    assert main(["router", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rgbw router: error: ") and message in err


def _no_session(*_: Any) -> None:
    raise AssertionError("a Zenoh session was opened")


class _FakeSession:
    def __init__(self, conf: zenoh.Config) -> None:
        self.conf = conf

    def zid(self) -> str:
        return "f00d"

    def __enter__(self) -> _FakeSession:
        return self

    def __exit__(self, *_: object) -> None:
        return None


def _router_conf(argv: list[str], monkeypatch: pytest.MonkeyPatch) -> dict[str, Any]:
    """Run ``rgbw router ARGV`` on a fake session (it prints, then stops); its config's values."""
    seen: list[zenoh.Config] = []

    def fake_open(conf: zenoh.Config) -> _FakeSession:
        seen.append(conf)
        return _FakeSession(conf)

    monkeypatch.setattr(router_cli, "open_session", fake_open)
    stop = threading.Event()
    stop.set()
    args = build_parser().parse_args(["router", *argv])
    assert router_cli.run(args, stop) == 0
    (conf,) = seen
    keys = ("mode", "scouting/multicast/enabled", "listen/endpoints")
    return {k: json.loads(conf.get_json(k)) for k in keys}


def test_router_turns_multicast_scouting_off_unless_enabled(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    values = _router_conf(["--listen", "tcp/0.0.0.0:7447"], monkeypatch)
    assert values["mode"] == "router"
    assert values["scouting/multicast/enabled"] is False
    assert "rgbw router f00d listening on tcp/0.0.0.0:7447" in capsys.readouterr().out
    values = _router_conf(["--cfg", "scouting/multicast/enabled:true"], monkeypatch)
    assert values["scouting/multicast/enabled"] is True  # explicitly enabled: kept
    assert values["listen/endpoints"] == ["tcp/127.0.0.1:7447"]  # the default listen


def test_router_prints_the_endpoints_of_cfg_and_of_a_config_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    _router_conf(["--cfg", 'listen/endpoints:["tcp/127.0.0.1:7001"]'], monkeypatch)
    assert "listening on tcp/127.0.0.1:7001\n" in capsys.readouterr().out
    conf = tmp_path / "r.json5"
    conf.write_text("{ mode: 'router', listen: { endpoints: ['tcp/127.0.0.1:7002'] } }")
    values = _router_conf(["-c", str(conf)], monkeypatch)
    assert values["scouting/multicast/enabled"] is False  # the file leaves it unset
    assert "listening on tcp/127.0.0.1:7002\n" in capsys.readouterr().out
    conf.write_text("{ mode: 'router' }")  # Zenoh's default router endpoint
    _router_conf(["-c", str(conf)], monkeypatch)
    assert "listening on tcp/[::]:7447\n" in capsys.readouterr().out


def test_router_from_a_config_file_prints_where_it_listens(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    port = free_port()
    conf = tmp_path / "router.json5"
    conf.write_text(
        f"{{ mode: 'router', listen: {{ endpoints: ['tcp/127.0.0.1:{port}'] }},"
        " scouting: { multicast: { enabled: false } } }"
    )
    stop = threading.Event()
    args = build_parser().parse_args(["router", "-c", str(conf)])
    th = threading.Thread(target=args.func, args=(args, stop), daemon=True)
    th.start()
    deadline = time.monotonic() + 10
    out = ""
    while "listening on" not in out and time.monotonic() < deadline:
        time.sleep(0.02)
        out += capsys.readouterr().out
    stop.set()
    th.join(timeout=10)
    assert f"listening on tcp/127.0.0.1:{port}\n" in out
