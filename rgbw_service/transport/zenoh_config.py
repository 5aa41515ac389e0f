"""The one place in rgbw that builds a :class:`zenoh.Config`.

Modelled on zenoh-python's ``examples/common/common.py``: the same flags (``--mode``,
``--connect/-e``, ``--listen/-l``, ``--config/-c``, ``--no-multicast-scouting``,
``--cfg KEY:JSON5``), but parsed into one typed, frozen :class:`ZenohSettings` that programs pass
around, and turned into a ``zenoh.Config`` by :func:`build_config` only. Programs open their
session with :func:`open_session`, which turns Zenoh's refusal (an unreachable router, a listen
port in use) into a :class:`TransportError` naming the mode and endpoints.

Precedence: start from the config file (or Zenoh's defaults), then apply ``mode``, ``connect``,
``listen``, ``multicast_scouting`` when they are set, then every ``cfg`` pair in order. A field
left unset (``None`` or empty) keeps the file's value, so flags never silently undo a file.
Without a file and without ``--mode`` the session is a peer.
"""

from __future__ import annotations

import argparse
import json
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

import zenoh
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from rgbw_service.errors import InputError, RgbwError, format_validation_error

Mode = Literal["peer", "client", "router"]
DEFAULT_MODE: Mode = "peer"
MODES: tuple[Mode, ...] = ("peer", "client", "router")


class TransportError(RgbwError):
    """A Zenoh session cannot be opened (a router that cannot be reached, a port in use)."""


def _check_endpoint(value: str) -> str:
    proto, sep, address = value.partition("/")
    if not sep or not proto or not address:
        raise ValueError(
            f"expected an endpoint PROTOCOL/ADDRESS like tcp/127.0.0.1:7447, got {value!r}"
        )
    return value


class ZenohSettings(BaseModel):
    """How to open a Zenoh session.

    Parameters
    ----------
    mode : ``"peer"``, ``"client"`` or ``"router"``; None keeps the config file's mode
        (peer when there is no file).
    connect : endpoints to connect to, e.g. ``("tcp/192.0.2.10:7447",)``; empty keeps the file's.
    listen : endpoints to listen on; empty keeps the file's (Zenoh's default for a peer).
    config_file : a Zenoh JSON5 configuration file to start from.
    multicast_scouting : False turns multicast scouting off; None keeps the file's setting
        (Zenoh's default: on).
    cfg : ``(key, JSON5 value)`` pairs applied last, e.g. ``("transport/unicast/max_links", "2")``.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    mode: Mode | None = None
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    config_file: Path | None = None
    multicast_scouting: bool | None = None
    cfg: tuple[tuple[str, str], ...] = Field(default=())

    @field_validator("connect", "listen")
    @classmethod
    def _endpoints(cls, values: tuple[str, ...]) -> tuple[str, ...]:
        return tuple(_check_endpoint(v) for v in values)

    @field_validator("cfg")
    @classmethod
    def _cfg_keys(cls, pairs: tuple[tuple[str, str], ...]) -> tuple[tuple[str, str], ...]:
        for key, value in pairs:
            if not key or key.startswith("/") or key.endswith("/"):
                raise ValueError(
                    f"expected a config path like transport/unicast/max_links, got {key!r}"
                )
            if not value.strip():
                raise ValueError(f"{key}: expected a JSON5 value, got an empty string")
        return pairs


def parse_cfg_pair(text: str) -> tuple[str, str]:
    """Split ``KEY:JSON5`` at the first colon (values such as endpoints contain colons)."""
    key, sep, value = text.partition(":")
    if not sep or not key:
        raise InputError(
            f"--cfg: expected KEY:JSON5, e.g. 'transport/unicast/max_links:2', got {text!r}"
        )
    return key, value


def add_zenoh_arguments(parser: argparse.ArgumentParser, *, modes: Sequence[Mode] = MODES) -> None:
    """Add the usual Zenoh flags to ``parser`` (read them back with :func:`settings_from_args`).

    ``modes`` limits ``--mode`` to these choices (``rgbw router`` offers only ``router``).
    """
    group = parser.add_argument_group("zenoh")
    group.add_argument(
        "--mode",
        "-m",
        choices=list(modes),
        default=None,
        help=(
            f"the Zenoh session mode (default: the config file's, else {DEFAULT_MODE})"
            if len(modes) > 1
            else f"the Zenoh session mode: {modes[0]} only (the default)"
        ),
    )
    group.add_argument(
        "--connect",
        "-e",
        metavar="ENDPOINT",
        action="append",
        default=[],
        help="an endpoint to connect to, e.g. tcp/192.0.2.10:7447 (repeatable)",
    )
    group.add_argument(
        "--listen",
        "-l",
        metavar="ENDPOINT",
        action="append",
        default=[],
        help="an endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable)",
    )
    group.add_argument(
        "--config",
        "-c",
        dest="zenoh_config",
        metavar="FILE",
        default=None,
        help="a Zenoh JSON5 configuration file to start from",
    )
    group.add_argument(
        "--no-multicast-scouting",
        dest="multicast_scouting",
        action="store_false",
        default=None,
        help="disable multicast scouting (find peers only through --connect)",
    )
    group.add_argument(
        "--cfg",
        metavar="KEY:JSON5",
        action="append",
        default=[],
        help="any configuration change, e.g. --cfg 'transport/unicast/max_links:2' (repeatable)",
    )


def settings_from_args(ns: argparse.Namespace) -> ZenohSettings:
    """The :class:`ZenohSettings` of flags added by :func:`add_zenoh_arguments`.

    Raises
    ------
    InputError
        naming the flag and the reason, for a malformed endpoint or ``--cfg`` pair.
    """
    try:
        return ZenohSettings(
            mode=ns.mode,
            connect=tuple(ns.connect),
            listen=tuple(ns.listen),
            config_file=None if ns.zenoh_config is None else Path(ns.zenoh_config),
            multicast_scouting=ns.multicast_scouting,
            cfg=tuple(parse_cfg_pair(c) for c in ns.cfg),
        )
    except ValidationError as exc:
        raise InputError(format_validation_error(exc, source="zenoh flags")) from None


def build_config(settings: ZenohSettings) -> zenoh.Config:
    """Build the ``zenoh.Config`` of ``settings`` (see the module docstring for precedence).

    Raises
    ------
    InputError
        when the config file cannot be read or Zenoh refuses a value; the message names the
        file or the key.
    """
    if settings.config_file is not None:
        try:
            conf = zenoh.Config.from_file(str(settings.config_file))
        except Exception as exc:  # zenoh raises ZError or OSError-like errors
            raise InputError(f"--config {settings.config_file}: {exc}") from None
    else:
        conf = zenoh.Config()
    mode = settings.mode
    if mode is None and settings.config_file is None:
        mode = DEFAULT_MODE
    edits: list[tuple[str, str]] = []
    if mode is not None:
        edits.append(("mode", json.dumps(mode)))
    if settings.connect:
        edits.append(("connect/endpoints", json.dumps(list(settings.connect))))
    if settings.listen:
        edits.append(("listen/endpoints", json.dumps(list(settings.listen))))
    if settings.multicast_scouting is not None:
        edits.append(("scouting/multicast/enabled", json.dumps(settings.multicast_scouting)))
    edits.extend(settings.cfg)
    for key, value in edits:
        try:
            conf.insert_json5(key, value)
        except Exception as exc:
            raise InputError(f"zenoh config {key}: Zenoh refused {value!r}: {exc}") from None
    return conf


def config_value(conf: zenoh.Config, key: str) -> Any:
    """The JSON value of ``key`` in ``conf`` (None when Zenoh's default applies)."""
    return json.loads(conf.get_json(key))


def endpoints_of(conf: zenoh.Config, which: Literal["connect", "listen"]) -> list[str]:
    """The ``connect`` or ``listen`` endpoints ``conf`` gives its session's mode.

    Zenoh keeps either a list or a per-mode object (its defaults, e.g. ``tcp/[::]:7447`` for a
    router); the latter is resolved with the config's mode (peer when unset).
    """
    value = config_value(conf, f"{which}/endpoints")
    if isinstance(value, dict):
        value = value.get(config_value(conf, "mode") or DEFAULT_MODE, [])
    return [str(v) for v in value or []]


_WHICH: tuple[Literal["connect", "listen"], ...] = ("connect", "listen")
_RUST_LOCATION = re.compile(r"\s+at \S+\.rs:\d+\.?")


def open_session(conf: zenoh.Config) -> zenoh.Session:
    """``zenoh.open(conf)``, the one way rgbw's programs open a session.

    Raises
    ------
    TransportError
        when Zenoh cannot open it (client mode without a reachable router, a listen endpoint
        in use, …); the message names the mode and endpoints and Zenoh's reason, e.g.
        ``cannot open the Zenoh session (mode client, connect tcp/127.0.0.1:7447): Unable to
        connect to any of [Single(tcp/127.0.0.1:7447)]!``.
    """
    try:
        return zenoh.open(conf)
    except zenoh.ZError as exc:
        where = [f"mode {config_value(conf, 'mode') or DEFAULT_MODE}"]
        for which in _WHICH:
            endpoints = endpoints_of(conf, which)
            if endpoints:
                where.append(f"{which} {', '.join(endpoints)}")
        reason = _RUST_LOCATION.sub("", str(exc)).strip()
        raise TransportError(
            f"cannot open the Zenoh session ({'; '.join(where)}): {reason}"
        ) from None
