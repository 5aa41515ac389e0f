"""Load benchmark of the phone bridge on loopback: HTTP in, Zenoh out, nothing lost.

Runs the real stack: uvicorn serving the bridge app on 127.0.0.1, a Zenoh publisher session
listening on tcp/127.0.0.1, and a subscriber in a second session counting what arrives. Many
simulated phones post batches concurrently over HTTP/1.1 keep-alive connections. Prints the
accepted samples per second, request latency percentiles (wall time), the count of samples
accepted over HTTP against the count received over Zenoh, the machine and its load average.

The baseline, run in the same process just before with the same load, is the bare HTTP stack:
the same uvicorn serving an ASGI app that only parses each JSON batch and answers 202 with its
count. The bridge's throughput and latency are also given as ratios to the baseline's. There
is no warm-up: the figures include opening the connections, for both.

    .venv/bin/python bench/bridge_load.py --devices 50 --requests 40 --samples 10

Not a timed test: ``tests/test_bridge_load.py`` runs it at a tiny size to check that nothing
is lost between HTTP and Zenoh.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import platform
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import httpx
import uvicorn
import zenoh

from phone_bridge import BridgeSettings, TokenStore, create_app
from phone_bridge.tokens import new_token
from rgbw_service.site.default import default_site
from rgbw_service.transport import (
    ZenohPublisher,
    build_config,
    free_port,
    loopback_settings,
    open_session,
)
from rgbw_service.transport._compat import is_matching, undeclare
from rgbw_service.wire.codec import decode_rss


@dataclass(frozen=True)
class Baseline:
    """What a load measured over HTTP (the baseline's run: the bare HTTP stack)."""

    http_accepted: int
    seconds: float
    p50_ms: float
    p99_ms: float

    @property
    def samples_per_s(self) -> float:
        return self.http_accepted / self.seconds if self.seconds > 0 else 0.0


@dataclass(frozen=True)
class Result(Baseline):
    """What one run of the bridge measured: over HTTP, and what arrived on Zenoh."""

    requests: int
    zenoh_received: int
    lost: int
    duplicated: int


def machine() -> str:
    """CPU model, cores, OS and Python of this machine."""
    cpu = platform.processor() or "unknown CPU"
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    system = f"{platform.system()} {platform.release()}"
    return f"{cpu}, {os.cpu_count()} CPUs, {system}, Python {platform.python_version()}"


def load_average() -> float:
    """The 1 min load average (other jobs included: the machines are shared)."""
    return os.getloadavg()[0]


def _ratio(num: float, den: float) -> str:
    return f"{num / den:.2f}×" if den > 0 else "n/a"


def _percentile(values: list[float], q: float) -> float:
    if not values:
        return 0.0
    s = sorted(values)
    return s[min(len(s) - 1, round(q * (len(s) - 1)))]


async def _load(
    url: str, token: str, *, devices: int, requests: int, samples: int, connections: int
) -> tuple[list[float], int, int]:
    limits = httpx.Limits(max_connections=connections, max_keepalive_connections=connections)
    headers = {"Authorization": f"Bearer {token}"}
    latencies: list[float] = []
    accepted = 0
    sent = 0
    async with httpx.AsyncClient(base_url=url, limits=limits, headers=headers, timeout=30.0) as c:

        async def phone(d: int) -> None:
            nonlocal accepted, sent
            for r in range(requests):
                t0 = time.time_ns() // 1_000_000 - samples * 10
                body = {
                    "samples": [
                        {"t": t0 + 10 * i, "rss": {"A1": -60.0 - i % 20, "A3": -75.5}}
                        for i in range(samples)
                    ]
                }
                start = time.perf_counter()
                resp = await c.post(f"/v1/sites/lab/phones/bench-{d}/rss", json=body)
                latencies.append(time.perf_counter() - start)
                if resp.status_code != 202:
                    raise RuntimeError(f"request {r} of phone {d}: {resp.status_code} {resp.text}")
                accepted += int(resp.json()["accepted"])
                sent += samples

        await asyncio.gather(*(phone(d) for d in range(devices)))
    return latencies, accepted, sent


@contextmanager
def _serving(app: Any, port: int) -> Iterator[None]:
    """``app`` served by uvicorn on 127.0.0.1:``port`` in a thread, for the ``with`` block."""
    config = uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning", lifespan="off")
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, name="bridge-http", daemon=True)
    thread.start()
    while not server.started:
        if not thread.is_alive():
            raise RuntimeError("uvicorn did not start")
        time.sleep(0.01)
    try:
        yield
    finally:
        server.should_exit = True
        thread.join(timeout=10.0)


async def bare_app(scope: dict[str, Any], receive: Any, send: Any) -> None:
    """The baseline's ASGI app: parses the JSON batch and answers 202 with its count."""
    if scope["type"] != "http":
        return
    body, more = b"", True
    while more:
        message = await receive()
        body += message.get("body", b"")
        more = message.get("more_body", False)
    out = json.dumps({"accepted": len(json.loads(body)["samples"])}).encode()
    headers = [(b"content-type", b"application/json")]
    await send({"type": "http.response.start", "status": 202, "headers": headers})
    await send({"type": "http.response.body", "body": out})


def run_baseline(
    *, devices: int = 20, requests: int = 20, samples: int = 10, connections: int = 20
) -> Baseline:
    """The same load on the bare HTTP stack (:func:`bare_app`): what the bridge adds to it."""
    port = free_port()
    with _serving(bare_app, port):
        start = time.perf_counter()
        latencies, accepted, _ = asyncio.run(
            _load(
                f"http://127.0.0.1:{port}",
                "baseline",
                devices=devices,
                requests=requests,
                samples=samples,
                connections=connections,
            )
        )
        seconds = time.perf_counter() - start
    return Baseline(
        http_accepted=accepted,
        seconds=seconds,
        p50_ms=_percentile(latencies, 0.50) * 1000.0,
        p99_ms=_percentile(latencies, 0.99) * 1000.0,
    )


def run(
    *, devices: int = 20, requests: int = 20, samples: int = 10, connections: int = 20
) -> Result:
    """Run the benchmark once and return what it measured."""
    site = default_site()
    token, entry = new_token(name="bench", sites=[site.site])
    settings = BridgeSettings(token_rate=1e9, token_burst=1e9, device_rate=1e9, device_burst=1e9)
    zport, hport = free_port(), free_port()
    received: list[bytes] = []
    lock = threading.Lock()

    def on_sample(s: zenoh.Sample) -> None:
        data = s.payload.to_bytes()
        with lock:
            received.append(data)

    with (
        open_session(build_config(loopback_settings(listen=zport))) as bridge_session,
        open_session(build_config(loopback_settings(connect=[zport]))) as sub_session,
    ):
        sub = sub_session.declare_subscriber("rgbw/lab/rss/*", on_sample)
        probe = bridge_session.declare_publisher("rgbw/lab/rss/probe")
        deadline = time.monotonic() + 10.0
        while not is_matching(probe):
            if time.monotonic() > deadline:
                raise RuntimeError("the subscriber session never matched")
            time.sleep(0.01)
        undeclare(probe)
        with ZenohPublisher(bridge_session) as publisher:
            app = create_app(
                site=site, tokens=TokenStore((entry,)), publisher=publisher, settings=settings
            )
            with _serving(app, hport):
                start = time.perf_counter()
                latencies, accepted, _ = asyncio.run(
                    _load(
                        f"http://127.0.0.1:{hport}",
                        token,
                        devices=devices,
                        requests=requests,
                        samples=samples,
                        connections=connections,
                    )
                )
                seconds = time.perf_counter() - start
            deadline = time.monotonic() + 10.0
            while len(received) < accepted and time.monotonic() < deadline:
                time.sleep(0.01)
            time.sleep(0.05)  # let any duplicate arrive before counting
        undeclare(sub)
    expected = devices * requests * samples
    if accepted != expected:
        raise RuntimeError(f"the bridge accepted {accepted} of {expected} samples")
    with lock:
        keys = [(s.device, s.t, tuple(sorted(s.rss.items()))) for s in map(decode_rss, received)]
    distinct = set(keys)
    return Result(
        requests=len(latencies),
        http_accepted=accepted,
        zenoh_received=len(received),
        lost=max(0, accepted - len(distinct)),
        duplicated=len(keys) - len(distinct),
        seconds=seconds,
        p50_ms=_percentile(latencies, 0.50) * 1000.0,
        p99_ms=_percentile(latencies, 0.99) * 1000.0,
    )


def check_args(ns: argparse.Namespace) -> list[str]:
    """One line per bad flag (empty if all are good), checked before anything starts."""
    problems = [
        f"{flag}: expected {what} ≥ 1, got {value}"
        for flag, what, value in (
            ("--devices", "a number of phones", ns.devices),
            ("--requests", "a number of requests per phone", ns.requests),
            ("--samples", "a number of samples per request", ns.samples),
            ("--connections", "a number of HTTP connections", ns.connections),
        )
        if value < 1
    ]
    most = BridgeSettings().max_samples
    if ns.samples > most:
        problems.append(
            f"--samples: expected at most the bridge's max_samples ({most}), got {ns.samples}"
        )
    return problems


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="bridge_load.py", description=__doc__.split("\n\n")[0] if __doc__ else None
    )
    parser.add_argument("--devices", type=int, default=50, help="concurrent phones")
    parser.add_argument("--requests", type=int, default=40, help="requests per phone")
    parser.add_argument("--samples", type=int, default=10, help="samples per request")
    parser.add_argument("--connections", type=int, default=50, help="HTTP connections")
    ns = parser.parse_args(argv)
    problems = check_args(ns)
    if problems:
        for problem in problems:
            print(f"{parser.prog}: error: {problem}", file=sys.stderr)
        parser.exit(2)
    load = dict(
        devices=ns.devices, requests=ns.requests, samples=ns.samples, connections=ns.connections
    )
    load0 = load_average()
    b = run_baseline(**load)
    r = run(**load)
    print(f"machine          : {machine()}")
    print(
        f"load average     : {load0:.1f} → {load_average():.1f} on {os.cpu_count()} CPUs "
        "(other jobs included)"
    )
    print(
        f"load             : {ns.devices} phones × {ns.requests} requests × {ns.samples} "
        f"samples, {ns.connections} connections"
    )
    print(
        f"accepted samples : {r.samples_per_s:,.0f} /s over {r.seconds:.2f} s "
        f"({r.requests / r.seconds:,.0f} requests/s)"
    )
    print(f"latency          : p50 {r.p50_ms:.1f} ms, p99 {r.p99_ms:.1f} ms (wall time)")
    print(
        f"baseline         : bare uvicorn app, same load, same run: {b.samples_per_s:,.0f} "
        f"samples/s, p50 {b.p50_ms:.1f} ms, p99 {b.p99_ms:.1f} ms"
    )
    print(
        f"bridge / baseline: throughput {_ratio(r.samples_per_s, b.samples_per_s)}, "
        f"p50 {_ratio(r.p50_ms, b.p50_ms)}, p99 {_ratio(r.p99_ms, b.p99_ms)}"
    )
    print(f"HTTP accepted    : {r.http_accepted}")
    print(f"Zenoh received   : {r.zenoh_received} (lost {r.lost}, duplicated {r.duplicated})")


if __name__ == "__main__":
    main()
