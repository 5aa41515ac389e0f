"""phone_bridge: HTTP ingest of phones' and gateways' RSS samples into rgbw's Zenoh key space.

``phone-bridge serve`` runs it; ``docs/phone_bridge.md`` documents the API, the tokens file and
the limits. The public names are pinned by ``tests/test_bridge_api.py``.
"""

from phone_bridge._version import __version__
from phone_bridge.app import create_app
from phone_bridge.clock import Clock, FakeClock, SystemClock
from phone_bridge.settings import BridgeSettings
from phone_bridge.tokens import TokenStore, add_token

__all__ = [
    "BridgeSettings",
    "Clock",
    "FakeClock",
    "SystemClock",
    "TokenStore",
    "__version__",
    "add_token",
    "create_app",
]
