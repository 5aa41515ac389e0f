"""Zenoh plumbing shared by rgbw's programs: configuration, presence and publishing.

- :mod:`~rgbw_service.transport.zenoh_config`: the one place that builds a ``zenoh.Config``
  (:func:`build_config`) from a typed :class:`ZenohSettings`, the command-line flags Zenoh
  users know (:func:`add_zenoh_arguments`), and :func:`open_session`, which opens a session or
  raises a :class:`TransportError` naming the mode, the endpoints and Zenoh's reason.
- :mod:`~rgbw_service.transport.presence`: a liveliness token ``rgbw/<site>/alive/<role>/<id>``
  and a status queryable ``rgbw/<site>/status/<role>/<id>`` (:class:`Presence`).
- :mod:`~rgbw_service.transport.publisher`: the :class:`Publisher` protocol with an in-memory
  (:class:`MemoryPublisher`) and a Zenoh (:class:`ZenohPublisher`) implementation.
- :mod:`~rgbw_service.transport.loopback`: settings for tests and benchmarks that stay on
  127.0.0.1 with multicast scouting off.
"""

from rgbw_service.transport.encoding import MSGPACK, msgpack_encoding
from rgbw_service.transport.loopback import free_port, loopback_settings
from rgbw_service.transport.presence import Presence, live_idents, status_payload
from rgbw_service.transport.publisher import MemoryPublisher, Publisher, ZenohPublisher
from rgbw_service.transport.zenoh_config import (
    TransportError,
    ZenohSettings,
    add_zenoh_arguments,
    build_config,
    open_session,
    settings_from_args,
)

__all__ = [
    "MSGPACK",
    "MemoryPublisher",
    "Presence",
    "Publisher",
    "TransportError",
    "ZenohPublisher",
    "ZenohSettings",
    "add_zenoh_arguments",
    "build_config",
    "free_port",
    "live_idents",
    "loopback_settings",
    "msgpack_encoding",
    "open_session",
    "settings_from_args",
    "status_payload",
]
