"""``rgbw bench serve``: end-to-end latency, throughput and memory of ``rgbw-serve``.

Topology, all on loopback with multicast scouting off: this process opens a *source* session
(publishes the site's inputs on schedule) and a *consumer* session (subscribes to the inputs —
the bare Zenoh hop — and to occupancy); ``rgbw-serve`` runs as its own process, connected to
both. Each frame's latency is consumer-receive minus source-publish wall time, for the bare fg
payload and for the occupancy of the same frame, measured in the same run at the same pace.

The scene: a simulated crowd (12 people by default) with phones, plus extra devices heard at
5 Hz (100 devices in all by default) — venues hear more phones than the camera sees: with
``--outsiders N``, N of them are phones heard through a wall, simulated with the scene; the
rest have random RSS per antenna (a worst case). The baseline is the bare hop: each latency
percentile of the occupancy is also given as a ratio to the bare hop's. Latencies are wall
time (on a shared machine they count other jobs' time: the load average is printed); the
daemon's own warm-up runs before it announces itself, so none of its frames is excluded.
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from rgbw_service.bench.machine import dumps, machine_info, ratio, rss_mb
from rgbw_service.bench.procs import cpu_seconds, start_daemon, thread_cpu, wait_alive
from rgbw_service.bench.serve_report import print_report
from rgbw_service.bench.serve_scene import (
    Prepared,
    looped,
    prepare,
    retimed,
    schedule,
    site_copy,
)
from rgbw_service.cli import plugins
from rgbw_service.errors import InputError
from rgbw_service.methods import registry
from rgbw_service.recording.reader import Recording
from rgbw_service.transport import ZenohSettings, build_config, free_port, open_session
from rgbw_service.transport._compat import is_matching, undeclare
from rgbw_service.wire import codec, keys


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
    cameras: int = 1,
    minutes: float | None = None,
    self_calibration: bool = True,
) -> dict[str, Any]:
    """One run: ``cameras`` sites (one daemon each) replayed at real pace; latency measured on
    the first; every daemon's counters and memory queried at the end."""
    rec = Recording(prep.recording)
    base = list(schedule(rec, extra_devices=extra_devices, rate_hz=5.0, seed=seed))
    if seconds is not None:
        base = [it for it in base if it[0] - base[0][0] <= seconds * 1000]
    p_src, p_con = free_port(), free_port()
    work = prep.site.parent.parent
    sites = [site_copy(prep, k, work) for k in range(cameras)]
    old = f"rgbw/{rec.site.site}/"
    daemons = [
        start_daemon(
            path,
            model,
            method=method,
            ident=f"bench{k}",
            wait_ms=wait_ms,
            ports=[p_src, p_con],
            fixed_wait=fixed_wait,
            self_calibration=self_calibration,
        )
        for k, (path, _, model) in enumerate(sites)
    ]
    sent: dict[int, int] = {}
    bare: list[float] = []
    served: list[float] = []
    served_t: list[int] = []  # the capture time of each entry of ``served``
    lock = threading.Lock()
    site0 = sites[0][1]
    cam = rec.site.cameras[0].id
    statuses: list[dict[str, Any]] = []
    n_rss = n_frames = 0
    load_start = os.getloadavg()
    try:
        with (
            open_session(build_config(_settings(p_src, []))) as src,
            open_session(build_config(_settings(p_con, [p_src]))) as con,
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
                        served_t.append(t)

            subs = [
                con.declare_subscriber(keys.fg(site0, cam), on_fg),
                con.declare_subscriber(keys.occupancy(site0), on_occ),
            ]
            for k, (_, name, _m) in enumerate(sites):
                alive = con.liveliness().declare_subscriber(
                    f"rgbw/{name}/alive/serve/bench{k}", history=True
                )
                wait_alive(alive, daemons[k], k)
                undeclare(alive)
            pubs: dict[str, zenoh.Publisher] = {}
            for _, name, _m in sites:
                key = keys.fg(name, cam)
                pubs[key] = src.declare_publisher(key)
                deadline = time.monotonic() + 20
                while not is_matching(pubs[key]) and time.monotonic() < deadline:
                    time.sleep(0.01)
            # the load generator stays cheap: one list of publishers per input key (one per
            # site), the payloads encoded before the clock starts (re-encoded per loop only)
            fanout: dict[str, list[zenoh.Publisher]] = {}

            def targets(key0: str) -> list[zenoh.Publisher]:
                out = fanout.get(key0)
                if out is None:
                    out = fanout[key0] = []
                    for _, name, _m in sites:
                        key = key0.replace(old, f"rgbw/{name}/", 1)
                        pub = pubs.get(key)
                        if pub is None:
                            pub = pubs[key] = src.declare_publisher(key)
                        out.append(pub)
                return out

            mem_start = [rss_mb(d.pid) for d in daemons]
            cpu_start = [cpu_seconds(d.pid) for d in daemons]
            threads_start = thread_cpu(daemons[0].pid)
            base = retimed(base, time.time_ns() // 1_000_000 + 100)
            start = time.monotonic() + 0.1
            own_cpu0, wall0 = time.process_time(), time.monotonic()
            t0 = base[0][0]
            fg0 = keys.fg(rec.site.site, cam)  # site 0's frames (published first) are timed
            mem_trace: list[tuple[float, float]] = []  # (s since start, MiB) of the first daemon
            next_mem = 0.0
            for t, key0, data in looped(base, minutes):
                if time.monotonic() - start >= next_mem:
                    mem_trace.append((round(next_mem), rss_mb(daemons[0].pid)))
                    next_mem += 30.0
                due = start + (t - t0) / 1000.0
                wait = due - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
                if key0 == fg0:
                    with lock:
                        sent[t] = time.time_ns()
                for pub in targets(key0):
                    pub.put(data)
                if "/rss/" in key0:
                    n_rss += 1
                else:
                    n_frames += 1
            wall = time.monotonic() - wall0
            own_cpu = time.process_time() - own_cpu0
            cpu_end = [cpu_seconds(d.pid) for d in daemons]
            threads_end = thread_cpu(daemons[0].pid)
            time.sleep(1.0)
            mem_end = [rss_mb(d.pid) for d in daemons]
            for k, (_, name, _m) in enumerate(sites):
                for r in con.get(keys.status(name, "serve", f"bench{k}"), timeout=5.0):
                    if r.ok is not None:
                        statuses.append(codec.unpack(r.ok.payload.to_bytes()))
            for sub in subs:
                undeclare(sub)
            for pub in pubs.values():
                undeclare(pub)
    finally:
        for d in daemons:
            d.terminate()
        for d in daemons:
            d.wait(timeout=20)
    first = statuses[0] if statuses else {}
    t_first = base[0][0] if base else 0
    used = [c1 - c0 for c0, c1 in zip(cpu_start, cpu_end, strict=True)]
    return {
        "cameras": cameras,
        "frames_sent": n_frames,
        "rss_sent": n_rss,
        "bare_ms": _percentiles(bare),
        "served_ms": _percentiles(served),
        # (s since the first record, ms) per occupancy received: where the slow frames are
        "served_trace": [
            (round((t - t_first) / 1000.0, 3), round(ms, 2))
            for t, ms in zip(served_t, served, strict=True)
        ],
        "serve_counters": first.get("counters", {}),
        "rss_delay_ms": first.get("rss_delay_ms"),
        "per_camera": [
            {
                "published": st.get("counters", {}).get("frames_published", 0),
                "skipped": st.get("counters", {}).get("frames_skipped", 0),
                "rss_received": st.get("counters", {}).get("rss_received", 0),
                "messages_per_s": (
                    st.get("counters", {}).get("rss_received", 0)
                    + st.get("counters", {}).get("frames_received", 0)
                )
                / wall,
                "engine_ms": st.get("engine_ms", {}),
            }
            for st in statuses
        ],
        "seconds": wall,
        "cpu_cores": {
            "daemons": [u / wall for u in used],
            "daemons_total": sum(used) / wall,
            "bench": own_cpu / wall,
            # camera 0's daemon by thread name (cores): the engine's and ingest's Python
            # threads against Zenoh's runtimes
            "daemon0_threads": {
                name: round((threads_end.get(name, 0.0) - c0) / wall, 3)
                for name, c0 in sorted(threads_start.items())
                if threads_end.get(name, 0.0) - c0 > 0
            },
        },
        "load_average": {"start": load_start[0], "end": os.getloadavg()[0]},
        "serve_mem_mb": {"start": mem_start[0], "end": mem_end[0]},
        "mem_mb_per_camera": list(zip(mem_start, mem_end, strict=True)),
        "mem_trace_mb": mem_trace,
    }


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--people", type=int, default=12, help="people in the scene, each with a phone")
    p.add_argument(
        "--devices",
        type=int,
        default=100,
        help="devices heard in all: the people's, the --outsiders, and extra devices whose RSS "
        "is random per antenna (a worst case: junk no phone sends)",
    )
    p.add_argument(
        "--outsiders",
        type=int,
        default=0,
        help="of the --devices, phones heard through a wall from outside the area, simulated "
        "with the scene (rgbw simulate --outsiders: plausible RSS)",
    )
    p.add_argument("--seconds", type=float, default=30.0, help="length of the scene")
    p.add_argument("--method", default="cascade", help="rgbw-serve --method")
    p.add_argument("--wait-ms", type=int, default=150, help="rgbw-serve --wait-ms")
    p.add_argument("--fixed-wait", action="store_true", help="rgbw-serve --fixed-wait")
    p.add_argument("--cameras", type=int, default=1, help="sites served at once, one daemon each")
    p.add_argument(
        "--minutes", type=float, default=None, help="loop the scene this long (memory run)"
    )
    p.add_argument("--seed", type=int, default=7, help="the scene's seed (its walk: seed + 1000)")
    p.add_argument(
        "--no-self-calibration",
        dest="self_calibration",
        action="store_false",
        help="rgbw-serve --no-self-calibration (no model refits, so no model swaps)",
    )
    p.add_argument("--workdir", type=Path, default=None, help="cache the simulated scenes here")
    p.add_argument("--json", action="store_true", help="print the results as JSON")


def check_args(args: argparse.Namespace) -> None:
    """Refuse bad flags before the scenes are simulated (InputError naming the flag)."""
    if not 1 <= args.people <= 60:
        raise InputError(f"--people: expected a number of people in [1, 60], got {args.people}")
    if args.outsiders < 0:
        raise InputError(f"--outsiders: expected 0 or more phones, got {args.outsiders}")
    if args.devices < args.people + args.outsiders:
        raise InputError(
            f"--devices: expected at least --people + --outsiders ({args.people} + "
            f"{args.outsiders}) devices heard in all, got {args.devices}"
        )
    if not (math.isfinite(args.seconds) and 0 < args.seconds <= 24 * 3600):
        raise InputError(f"--seconds: expected a duration in (0, 86400] s, got {args.seconds:g}")
    registry.get(args.method)
    if args.wait_ms < 0:
        raise InputError(f"--wait-ms: expected 0 or more ms, got {args.wait_ms}")
    if args.cameras < 1:
        raise InputError(f"--cameras: expected a number of cameras ≥ 1, got {args.cameras}")
    if args.minutes is not None and not (math.isfinite(args.minutes) and args.minutes > 0):
        raise InputError(f"--minutes: expected a positive duration, got {args.minutes:g}")
    if args.seed < 0:
        raise InputError(f"--seed: expected an integer ≥ 0, got {args.seed}")
    if args.workdir is not None and args.workdir.exists() and not args.workdir.is_dir():
        raise InputError(f"--workdir: expected a directory, got the file {args.workdir}")


def run(args: argparse.Namespace) -> int:
    check_args(args)
    workdir = args.workdir or Path(tempfile.mkdtemp(prefix="rgbw-bench-serve-"))
    workdir.mkdir(parents=True, exist_ok=True)
    prep = prepare(
        workdir, people=args.people, seconds=args.seconds, seed=args.seed, outsiders=args.outsiders
    )
    extra = max(args.devices - args.people - args.outsiders, 0)
    res = run_latency(
        prep,
        method=args.method,
        extra_devices=extra,
        wait_ms=args.wait_ms,
        seconds=args.seconds,
        seed=args.seed,
        fixed_wait=args.fixed_wait,
        cameras=args.cameras,
        minutes=args.minutes,
        self_calibration=args.self_calibration,
    )
    res["machine"] = machine_info()
    res["settings"] = {
        "people": args.people,
        "devices": args.devices,
        "outsiders": args.outsiders,
        "random_rss_devices": extra,
        "fps": 15,
        "rss_hz_extra": 5,
        "wait_ms": args.wait_ms,
        "adaptive_wait": not args.fixed_wait,
        "method": args.method,
        "self_calibration": args.self_calibration,
    }
    bare, served = res["bare_ms"], res["served_ms"]
    res["target_p99_ms"] = 1.5 * bare["p99"] + args.wait_ms
    # the baseline: how many times the bare hop's latency the occupancy takes
    res["served_over_bare"] = {q: ratio(served[q], bare[q]) for q in ("p50", "p99")}
    if args.json:
        print(dumps(res))
        return 0
    print_report(args, res)
    return 0


plugins.bench(
    plugins.Entry(
        "serve", "end-to-end latency of rgbw-serve vs the bare Zenoh hop", add_arguments, run
    )
)
