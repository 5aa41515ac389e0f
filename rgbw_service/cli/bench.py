"""``rgbw bench NAME``: benchmarks (speed is measured here, never by timed unit tests)."""

from __future__ import annotations

from typing import Any

from rgbw_service.cli import plugins


def register(sub: Any) -> None:
    plugins.add_group(sub, "bench", "benchmarks", plugins.benches())


def available() -> bool:
    return bool(plugins.benches())
