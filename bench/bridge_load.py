"""Load benchmark of the phone bridge on loopback: HTTP in, Zenoh out, nothing lost.

Runs the real stack: uvicorn serving the bridge app on 127.0.0.1, a Zenoh publisher session
listening on tcp/127.0.0.1, and a subscriber in a second session counting what arrives. Many
simulated phones post batches concurrently over HTTP/1.1 keep-alive connections. Prints the
accepted samples per second, request latency percentiles, the count of samples accepted over
HTTP against the count received over Zenoh, and the machine.

    .venv/bin/python bench/bridge_load.py --devices 50 --requests 40 --samples 10

Not a timed test: ``tests/test_bridge_load.py`` runs it at a tiny size to check that nothing
is lost between HTTP and Zenoh.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import platform
import threading
import time
from dataclasses import dataclass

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
class Result:
    """What one run measured."""

    requests: int
    http_accepted: int
    zenoh_received: int
    lost: int
    duplicated: int
    seconds: float
    p50_ms: float
    p99_ms: float

    @property
    def samples_per_s(self) -> float:
        return self.http_accepted / self.seconds if self.seconds > 0 else 0.0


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
            config = uvicorn.Config(
                app, host="127.0.0.1", port=hport, log_level="warning", lifespan="off"
            )
            server = uvicorn.Server(config)
            thread = threading.Thread(target=server.run, name="bridge-http", daemon=True)
            thread.start()
            while not server.started:
                if not thread.is_alive():
                    raise RuntimeError("uvicorn did not start")
                time.sleep(0.01)
            try:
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
            finally:
                server.should_exit = True
                thread.join(timeout=10.0)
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    parser.add_argument("--devices", type=int, default=50, help="concurrent phones")
    parser.add_argument("--requests", type=int, default=40, help="requests per phone")
    parser.add_argument("--samples", type=int, default=10, help="samples per request")
    parser.add_argument("--connections", type=int, default=50, help="HTTP connections")
    ns = parser.parse_args()
    r = run(
        devices=ns.devices, requests=ns.requests, samples=ns.samples, connections=ns.connections
    )
    print(f"machine          : {machine()}")
    print(
        f"load             : {ns.devices} phones × {ns.requests} requests × {ns.samples} "
        f"samples, {ns.connections} connections"
    )
    print(
        f"accepted samples : {r.samples_per_s:,.0f} /s over {r.seconds:.2f} s "
        f"({r.requests / r.seconds:,.0f} requests/s)"
    )
    print(f"latency          : p50 {r.p50_ms:.1f} ms, p99 {r.p99_ms:.1f} ms")
    print(f"HTTP accepted    : {r.http_accepted}")
    print(f"Zenoh received   : {r.zenoh_received} (lost {r.lost}, duplicated {r.duplicated})")


if __name__ == "__main__":
    main()
