"""The load benchmark at a tiny size: nothing is lost between HTTP and Zenoh."""

from __future__ import annotations

from types import ModuleType

from bench_scripts import load_script


def load_bench() -> ModuleType:
    return load_script("bridge_load")


def test_nothing_is_lost_between_http_and_zenoh() -> None:
    bench = load_bench()
    r = bench.run(devices=3, requests=4, samples=5, connections=3)
    assert r.requests == 12
    assert r.http_accepted == r.zenoh_received == 60
    assert (r.lost, r.duplicated) == (0, 0)
