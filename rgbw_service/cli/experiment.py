"""``rgbw experiment NAME``: reproduce the paper's figures and tables on simulated scenes."""

from __future__ import annotations

from typing import Any

from rgbw_service.cli import plugins


def register(sub: Any) -> None:
    plugins.add_group(
        sub, "experiment", "reproduce the paper's figures and tables", plugins.experiments()
    )


def available() -> bool:
    return bool(plugins.experiments())
