"""rgbw_service.transport.zenoh_config: flags → settings → zenoh.Config."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest
from pydantic import ValidationError

from rgbw_service.errors import InputError
from rgbw_service.transport import (
    ZenohSettings,
    add_zenoh_arguments,
    build_config,
    loopback_settings,
    settings_from_args,
)


def parse(*argv: str) -> ZenohSettings:
    parser = argparse.ArgumentParser()
    add_zenoh_arguments(parser)
    return settings_from_args(parser.parse_args(list(argv)))


def test_no_flags_is_a_peer_with_zenoh_defaults() -> None:
    s = parse()
    assert s == ZenohSettings()
    conf = build_config(s)
    assert json.loads(conf.get_json("mode")) == "peer"
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is None  # Zenoh default: on


def test_the_flags_zenoh_users_know() -> None:
    s = parse(
        "--mode", "client",
        "-e", "tcp/127.0.0.1:7447",
        "--connect", "tcp/127.0.0.1:7448",
        "-l", "tcp/127.0.0.1:7449",
        "--no-multicast-scouting",
        "--cfg", "transport/unicast/max_links:2",
        "--cfg", 'connect/endpoints:["tcp/127.0.0.1:7450"]',
    )  # fmt: skip
    assert s.mode == "client"
    assert s.connect == ("tcp/127.0.0.1:7447", "tcp/127.0.0.1:7448")
    assert s.multicast_scouting is False
    assert s.cfg[1] == ("connect/endpoints", '["tcp/127.0.0.1:7450"]')  # split at the first ':'
    conf = build_config(s)
    assert json.loads(conf.get_json("mode")) == "client"
    assert json.loads(conf.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7449"]
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    assert json.loads(conf.get_json("transport/unicast/max_links")) == 2
    assert json.loads(conf.get_json("connect/endpoints")) == [
        "tcp/127.0.0.1:7450"
    ]  # --cfg comes last


def test_flags_override_the_file_and_unset_flags_keep_it(tmp_path: Path) -> None:
    f = tmp_path / "z.json5"
    f.write_text(
        "{ mode: 'client', connect: { endpoints: ['tcp/127.0.0.1:7001'] },"
        " scouting: { multicast: { enabled: false } } }"
    )
    conf = build_config(parse("-c", str(f)))
    assert json.loads(conf.get_json("mode")) == "client"  # not reset to peer
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    conf = build_config(parse("-c", str(f), "--mode", "peer", "-e", "tcp/127.0.0.1:7002"))
    assert json.loads(conf.get_json("mode")) == "peer"
    assert json.loads(conf.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7002"]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--cfg", "novalue"], "--cfg: expected KEY:JSON5"),
        (["--cfg", "transport/:1"], "expected a config path"),
        (["-e", "127.0.0.1:7447"], "expected an endpoint PROTOCOL/ADDRESS"),
    ],
)
def test_bad_flags_are_refused_with_the_reason(argv: list[str], message: str) -> None:
    with pytest.raises(InputError, match=message):
        parse(*argv)


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        (ZenohSettings(cfg=(("no/such/key", "1"),)), "zenoh config no/such/key: Zenoh refused"),
        (ZenohSettings(cfg=(("transport/unicast/max_links", '"x"'),)), "max_links"),
        (ZenohSettings(config_file=Path("/nonexistent/z.json5")), "--config /nonexistent"),
    ],
)
def test_zenoh_refusals_name_the_key(settings: ZenohSettings, message: str) -> None:
    with pytest.raises(InputError, match=message):
        build_config(settings)


def test_settings_are_frozen_and_strict() -> None:
    s = ZenohSettings()
    with pytest.raises(ValidationError):
        s.mode = "client"  # type: ignore[misc]
    with pytest.raises(ValidationError):
        ZenohSettings(mod="peer")  # type: ignore[call-arg]


def test_loopback_settings_stay_on_127_0_0_1() -> None:
    s = loopback_settings(listen=7999, connect=[7998])
    conf = build_config(s)
    assert json.loads(conf.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7999"]
    assert json.loads(conf.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7998"]
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    assert json.loads(json.dumps(s.model_dump(mode="json")))["mode"] == "peer"


@pytest.mark.parametrize("name", ["zenoh-router.json5", "zenoh-client.json5"])
def test_deploy_examples_load(name: str) -> None:
    path = Path(__file__).resolve().parents[1] / "deploy" / name
    conf = build_config(parse("-c", str(path)))
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    assert json.loads(conf.get_json("mode")) in ("router", "client")
