"""``rgbw bench serve``: end-to-end latency, throughput and memory of ``rgbw-serve``.

Topology, all on loopback with multicast scouting off: this process opens a *source* session
(publishes the site's inputs on schedule) and a *consumer* session (subscribes to the inputs —
the bare Zenoh hop — and to occupancy); ``rgbw-serve`` runs as its own process, connected to
both. Each frame's latency is consumer-receive minus source-publish wall time, for the bare fg
payload and for the occupancy of the same frame, measured in the same run at the same pace.

The scene: a simulated crowd (12 people by default) with phones, plus extra devices heard at
5 Hz (100 devices in all by default) with plausible random RSS — venues hear more phones than
the camera sees.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np
import zenoh

from rgbw_service.bench.machine import machine_info, machine_line, rss_mb
from rgbw_service.cli import plugins
from rgbw_service.recording.reader import Recording
from rgbw_service.transport import ZenohSettings, build_config, free_port
from rgbw_service.transport._compat import undeclare
from rgbw_service.wire import codec, keys


@dataclass(frozen=True)
class Prepared:
    site: Path
    model: Path
    recording: Path


def _rgbw(*args: str) -> None:
    subprocess.run([sys.executable, "-m", "rgbw_service.cli.main", *args], check=True)


def prepare(workdir: Path, *, people: int, seconds: float, seed: int) -> Prepared:
    """Simulate a calibration walk and a crowd, fit the radio model (cached in ``workdir``)."""
    calib, crowd, model = workdir / "calib", workdir / f"crowd-{people}", workdir / "model.rgbw"
    if not (calib / "stream.msgpack").exists():
        _rgbw(
            "simulate",
            "--calibration",
            "--seed",
            str(seed + 1000),
            "--seconds",
            "120",
            "-o",
            str(calib),
        )
    if not model.exists():
        _rgbw("calibrate", str(calib), "-o", str(model))
    if not (crowd / "stream.msgpack").exists():
        _rgbw(
            "simulate",
            "--people",
            str(people),
            "--seed",
            str(seed),
            "--seconds",
            str(seconds),
            "-o",
            str(crowd),
        )
    return Prepared(site=crowd / "site.json", model=model, recording=crowd)


def schedule(
    rec: Recording, *, extra_devices: int, rate_hz: float, seed: int
) -> Iterator[tuple[int, str, bytes]]:
    """The recording's records plus extra devices' RSS, in time order: ``(t, key, bytes)``."""
    rng = np.random.default_rng(seed)
    site = rec.site
    ants = site.antenna_ids
    records = [(p["t"], k, codec.pack(p)) for _, k, p in rec.iter_raw()]
    if not records:
        return
    t0, t1 = records[0][0], records[-1][0]
    extra: list[tuple[int, str, bytes]] = []
    period = 1000.0 / rate_hz
    for i in range(extra_devices):
        dev = f"02:00:00:{i // 65536:02x}:{(i // 256) % 256:02x}:{i % 256:02x}"
        t = t0 + rng.uniform(0, period)
        while t < t1:
            rss = {a: float(np.round(rng.uniform(-95, -65))) for a in ants}
            s = codec.RssSample(t=int(t), device=dev, rss=rss)
            extra.append((int(t), keys.rss(site.site, dev), codec.encode(s)))
            t += period * rng.uniform(0.8, 1.2)
    merged = sorted(records + extra, key=lambda e: e[0])
    yield from merged


def _settings(listen: int, connect: list[int]) -> ZenohSettings:
    return ZenohSettings(
        mode="peer",
        listen=(f"tcp/127.0.0.1:{listen}",),
        connect=tuple(f"tcp/127.0.0.1:{p}" for p in connect),
        multicast_scouting=False,
    )


def _percentiles(ms: list[float]) -> dict[str, float]:
    if not ms:
        return {"n": 0, "p50": float("nan"), "p99": float("nan"), "max": float("nan")}
    a = np.asarray(ms)
    return {
        "n": int(a.size),
        "p50": float(np.percentile(a, 50)),
        "p99": float(np.percentile(a, 99)),
        "max": float(a.max()),
    }


def run_latency(
    prep: Prepared,
    *,
    method: str,
    extra_devices: int,
    wait_ms: int,
    seconds: float | None,
    seed: int,
    fixed_wait: bool = False,
) -> dict[str, Any]:
    """One run: replay at real pace, measure both paths, query the daemon's counters."""
    rec = Recording(prep.recording)
    items = list(schedule(rec, extra_devices=extra_devices, rate_hz=5.0, seed=seed))
    if seconds is not None:
        items = [it for it in items if it[0] - items[0][0] <= seconds * 1000]
    p_src, p_con = free_port(), free_port()
    env = dict(os.environ)
    serve = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "rgbw_service.cli.serve",
            "--site",
            str(prep.site),
            "--model",
            str(prep.model),
            "--method",
            method,
            "--id",
            "bench",
            "--wait-ms",
            str(wait_ms),
            "--connect",
            f"tcp/127.0.0.1:{p_src}",
            "--connect",
            f"tcp/127.0.0.1:{p_con}",
            "--listen",
            f"tcp/127.0.0.1:{free_port()}",
            "--no-multicast-scouting",
        ],
        env=env,
    )
    sent: dict[int, int] = {}
    bare: list[float] = []
    served: list[float] = []
    lock = threading.Lock()
    site = rec.site.site
    cam = rec.site.cameras[0].id
    try:
        with (
            zenoh.open(build_config(_settings(p_src, []))) as src,
            zenoh.open(build_config(_settings(p_con, [p_src]))) as con,
        ):

            def on_fg(s: zenoh.Sample) -> None:
                now = time.time_ns()
                t = codec.unpack(s.payload.to_bytes())["t"]
                with lock:
                    if t in sent:
                        bare.append((now - sent[t]) / 1e6)

            def on_occ(s: zenoh.Sample) -> None:
                now = time.time_ns()
                t = codec.unpack(s.payload.to_bytes())["t"]
                with lock:
                    if t in sent:
                        served.append((now - sent[t]) / 1e6)

            subs = [
                con.declare_subscriber(keys.fg(site, cam), on_fg),
                con.declare_subscriber(keys.occupancy(site), on_occ),
            ]
            alive = con.liveliness().declare_subscriber(f"rgbw/{site}/alive/serve/bench")
            alive.recv()  # the daemon is up
            fg_pub = src.declare_publisher(keys.fg(site, cam))
            deadline = time.monotonic() + 20
            while not cast(Any, fg_pub).matching_status.matching and time.monotonic() < deadline:
                time.sleep(0.01)
            pubs: dict[str, zenoh.Publisher] = {keys.fg(site, cam): fg_pub}
            mem_start = rss_mb(serve.pid)
            start = time.monotonic()
            t0 = items[0][0]
            for t, key, data in items:
                due = start + (t - t0) / 1000.0
                wait = due - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
                pub = pubs.get(key)
                if pub is None:
                    pub = pubs[key] = src.declare_publisher(key)
                if key.endswith("/fg"):
                    with lock:
                        sent[t] = time.time_ns()
                pub.put(data)
            time.sleep(1.0)
            mem_end = rss_mb(serve.pid)
            status: dict[str, Any] = {}
            for r in con.get(keys.status(site, "serve", "bench"), timeout=5.0):
                if r.ok is not None:
                    status = codec.unpack(r.ok.payload.to_bytes())
            for s in subs:
                undeclare(s)
            undeclare(alive)
            for pub in pubs.values():
                undeclare(pub)
    finally:
        serve.terminate()
        serve.wait(timeout=20)
    n_rss = sum(1 for _, k, _ in items if "/rss/" in k)
    frames = sum(1 for _, k, _ in items if k.endswith("/fg"))
    return {
        "frames_sent": frames,
        "rss_sent": n_rss,
        "bare_ms": _percentiles(bare),
        "served_ms": _percentiles(served),
        "serve_counters": status.get("counters", {}),
        "rss_delay_ms": status.get("rss_delay_ms"),
        "serve_mem_mb": {"start": mem_start, "end": mem_end},
    }


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--people", type=int, default=12)
    p.add_argument("--devices", type=int, default=100, help="devices heard in all")
    p.add_argument("--seconds", type=float, default=30.0, help="length of the scene")
    p.add_argument("--method", default="cascade")
    p.add_argument("--wait-ms", type=int, default=150)
    p.add_argument("--fixed-wait", action="store_true", help="rgbw-serve --fixed-wait")
    p.add_argument("--seed", type=int, default=7)
    p.add_argument("--workdir", type=Path, default=None, help="cache the simulated scenes here")
    p.add_argument("--json", action="store_true")


def run(args: argparse.Namespace) -> int:
    workdir = args.workdir or Path(tempfile.mkdtemp(prefix="rgbw-bench-serve-"))
    workdir.mkdir(parents=True, exist_ok=True)
    prep = prepare(workdir, people=args.people, seconds=args.seconds, seed=args.seed)
    extra = max(args.devices - args.people, 0)
    res = run_latency(
        prep,
        method=args.method,
        extra_devices=extra,
        wait_ms=args.wait_ms,
        seconds=args.seconds,
        seed=args.seed,
        fixed_wait=args.fixed_wait,
    )
    res["machine"] = machine_info()
    res["settings"] = {
        "people": args.people,
        "devices": args.devices,
        "fps": 15,
        "rss_hz_extra": 5,
        "wait_ms": args.wait_ms,
        "adaptive_wait": not args.fixed_wait,
        "method": args.method,
    }
    bare, served = res["bare_ms"], res["served_ms"]
    res["target_p99_ms"] = 1.5 * bare["p99"] + args.wait_ms
    if args.json:
        print(json.dumps(res, default=float))
        return 0
    print(machine_line())
    print(
        f"{args.people} people, {args.devices} devices, method {args.method}, "
        f"fuser wait ≤ {args.wait_ms} ms ({'fixed' if args.fixed_wait else 'adaptive'}, "
        f"RSS delay estimate {res['rss_delay_ms']} ms), {res['frames_sent']} frames, "
        f"{res['rss_sent']} RSS"
    )
    print(f"{'path':<22}{'n':>6}{'p50 ms':>10}{'p99 ms':>10}{'max ms':>10}")
    for name, d in (("bare Zenoh hop", bare), ("frame → occupancy", served)):
        print(f"{name:<22}{d['n']:>6}{d['p50']:>10.2f}{d['p99']:>10.2f}{d['max']:>10.2f}")
    ok = served["p99"] <= res["target_p99_ms"]
    print(
        f"target p99 ≤ 1.5 × bare p99 + wait = {res['target_p99_ms']:.1f} ms: "
        f"{'met' if ok else 'NOT met'}"
    )
    c = res["serve_counters"]
    print(
        f"serve: published {c.get('frames_published', 0)}, skipped {c.get('frames_skipped', 0)}, "
        f"rss received {c.get('rss_received', 0)} of {res['rss_sent']}, "
        f"invalid {c.get('invalid', 0)}; memory {res['serve_mem_mb']['start']:.0f} → "
        f"{res['serve_mem_mb']['end']:.0f} MiB"
    )
    return 0


plugins.bench(
    plugins.Entry(
        "serve", "end-to-end latency of rgbw-serve vs the bare Zenoh hop", add_arguments, run
    )
)
