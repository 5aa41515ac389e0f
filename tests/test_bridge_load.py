"""The load benchmark at a tiny size: nothing is lost between HTTP and Zenoh."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

BENCH = Path(__file__).resolve().parents[1] / "bench" / "bridge_load.py"


def load_bench() -> ModuleType:
    spec = importlib.util.spec_from_file_location("bridge_load", BENCH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["bridge_load"] = module
    spec.loader.exec_module(module)
    return module


def test_nothing_is_lost_between_http_and_zenoh() -> None:
    bench = load_bench()
    r = bench.run(devices=3, requests=4, samples=5, connections=3)
    assert r.requests == 12
    assert r.http_accepted == r.zenoh_received == 60
    assert (r.lost, r.duplicated) == (0, 0)
