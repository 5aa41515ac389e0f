"""Registries of the ``rgbw experiment NAME`` and ``rgbw bench NAME`` sub-commands.

A module listed in ``EXPERIMENT_MODULES`` / ``BENCH_MODULES`` calls :func:`experiment` /
:func:`bench` at import time with a :class:`Entry`: its name, a one-line help, a function that
adds its options to an ``argparse`` parser, and ``run(args) -> int``.
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

EXPERIMENT_MODULES: tuple[str, ...] = (
    "rgbw_service.experiments.radio",
    "rgbw_service.experiments.tracking",
    "rgbw_service.experiments.localization",
    "rgbw_service.experiments.wradius",
)
BENCH_MODULES: tuple[str, ...] = (
    "rgbw_service.bench.serve",
    "rgbw_service.bench.gil",
    "rgbw_service.bench.rings",
    "rgbw_service.bench.track",
    "rgbw_service.bench.localize",
)


@dataclass(frozen=True)
class Entry:
    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


_EXPERIMENTS: dict[str, Entry] = {}
_BENCHES: dict[str, Entry] = {}


def experiment(entry: Entry) -> None:
    _EXPERIMENTS[entry.name] = entry


def bench(entry: Entry) -> None:
    _BENCHES[entry.name] = entry


def experiments() -> dict[str, Entry]:
    for m in EXPERIMENT_MODULES:
        importlib.import_module(m)
    return dict(_EXPERIMENTS)


def benches() -> dict[str, Entry]:
    for m in BENCH_MODULES:
        importlib.import_module(m)
    return dict(_BENCHES)


def add_group(sub: Any, name: str, help_prefix: str, entries: dict[str, Entry]) -> None:
    """Add ``rgbw NAME ENTRY`` parsers: one sub-command per registered entry."""
    p: argparse.ArgumentParser = sub.add_parser(
        name, help=f"{help_prefix} (" + ", ".join(entries) + ")"
    )
    inner = p.add_subparsers(dest=name, metavar="NAME", required=True)
    for e in entries.values():
        q = inner.add_parser(e.name, help=e.help, description=e.help)
        e.add_arguments(q)
        q.set_defaults(func=e.run)
