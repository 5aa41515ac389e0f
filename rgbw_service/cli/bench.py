"""``rgbw bench NAME``: benchmarks (speed is measured here, never by timed unit tests)."""

from __future__ import annotations

import argparse
from typing import Any

from rgbw_service.cli import plugins


def register(sub: Any) -> None:
    entries = plugins.benches()
    p: argparse.ArgumentParser = sub.add_parser(
        "bench", help="benchmarks (" + ", ".join(entries) + ")"
    )
    inner = p.add_subparsers(dest="bench", metavar="NAME", required=True)
    for e in entries.values():
        q = inner.add_parser(e.name, help=e.help, description=e.help)
        e.add_arguments(q)
        q.set_defaults(func=e.run)


def available() -> bool:
    return bool(plugins.benches())
