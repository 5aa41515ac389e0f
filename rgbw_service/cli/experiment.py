"""``rgbw experiment NAME``: reproduce the paper's figures and tables on simulated scenes."""

from __future__ import annotations

import argparse
from typing import Any

from rgbw_service.cli import plugins


def register(sub: Any) -> None:
    entries = plugins.experiments()
    p: argparse.ArgumentParser = sub.add_parser(
        "experiment", help="reproduce the paper's figures and tables (" + ", ".join(entries) + ")"
    )
    inner = p.add_subparsers(dest="experiment", metavar="NAME", required=True)
    for e in entries.values():
        q = inner.add_parser(e.name, help=e.help, description=e.help)
        e.add_arguments(q)
        q.set_defaults(func=e.run)


def available() -> bool:
    return bool(plugins.experiments())
