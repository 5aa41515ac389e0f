"""``rgbw bench gil``: does the Python-heavy engine starve Zenoh's callbacks?

Zenoh runs subscriber callbacks on its own threads, which must take the GIL to run Python code.
The bench measures the bare hop of small messages (publisher session → subscriber session, both
in this process, on loopback) while the process is (a) idle, (b) running the real engine in a
thread on a stream of frames, as ``rgbw-serve`` does, and (c) with the same engine in another
process. If (b) is much worse than (a) and (c), the engine belongs in its own process. The
baseline is (a), measured in the same run: (b) and (c) are also given as ratios of their p99 to
the idle one. Latencies are wall time; the engine runs 3 s before each of its conditions is
measured (warm-up, not measured), and the load average is printed (the machines are shared).
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from rgbw_service.bench.machine import (
    dumps,
    load_average,
    load_line,
    machine_info,
    machine_line,
    ratio,
)
from rgbw_service.cli import plugins
from rgbw_service.errors import InputError
from rgbw_service.methods import registry
from rgbw_service.transport import build_config, free_port, loopback_settings, open_session
from rgbw_service.transport._compat import is_matching, undeclare


def _engine_loop(workdir: str, method: str, stop: Any, frames_done: Any) -> None:
    """Run the engine over the bench scene's frames until ``stop`` is set."""
    from rgbw_service.bench.serve_scene import prepare
    from rgbw_service.recording.reader import Recording
    from rgbw_service.serve.engine import build_engine
    from rgbw_service.stream.frames import bundle_frames

    prep = prepare(Path(workdir), people=12, seconds=20.0, seed=7)
    rec = Recording(prep.recording)
    frames = list(bundle_frames(m for _, _, m in rec.messages()))
    while not stop.is_set():
        engine = build_engine(rec.site, method=method, model=prep.model)
        for f in frames:
            if stop.is_set():
                break
            engine.process(f)
            with frames_done.get_lock():
                frames_done.value += 1


def _hops(seconds: float, rate_hz: float) -> list[float]:
    port = free_port()
    lat: list[float] = []
    with (
        open_session(build_config(loopback_settings(listen=port))) as a,
        open_session(build_config(loopback_settings(connect=[port]))) as b,
    ):
        sent: dict[int, int] = {}

        def on(s: zenoh.Sample) -> None:
            now = time.perf_counter_ns()
            k = int.from_bytes(s.payload.to_bytes()[:8], "little")
            if k in sent:
                lat.append((now - sent[k]) / 1e6)

        sub = b.declare_subscriber("rgbw/bench/gil", on)
        pub = a.declare_publisher("rgbw/bench/gil")
        deadline = time.monotonic() + 10
        while not is_matching(pub) and time.monotonic() < deadline:
            time.sleep(0.01)
        period = 1.0 / rate_hz
        start = time.monotonic()
        k = 0
        while time.monotonic() - start < seconds:
            sent[k] = time.perf_counter_ns()
            pub.put(k.to_bytes(8, "little") + bytes(2400))  # about a mask's size
            k += 1
            time.sleep(max(0.0, start + k * period - time.monotonic()))
        time.sleep(0.2)
        undeclare(sub)
        undeclare(pub)
    return lat


def _stats(lat: list[float]) -> dict[str, float]:
    a = np.asarray(lat) if lat else np.array([np.nan])
    return {
        "n": float(len(lat)),
        "p50": float(np.percentile(a, 50)),
        "p99": float(np.percentile(a, 99)),
        "max": float(a.max()),
    }


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seconds", type=float, default=10.0, help="per condition")
    p.add_argument("--rate", type=float, default=200.0, help="probe messages per second")
    p.add_argument("--method", default="ring-only")
    p.add_argument("--workdir", type=Path, default=None)
    p.add_argument("--json", action="store_true")


def check_args(args: argparse.Namespace) -> None:
    """Refuse bad flags before the scene is simulated (InputError naming the flag)."""
    if not (math.isfinite(args.seconds) and args.seconds > 0):
        raise InputError(f"--seconds: expected a positive duration, got {args.seconds:g}")
    if not (math.isfinite(args.rate) and args.rate > 0):
        raise InputError(f"--rate: expected a positive number of messages/s, got {args.rate:g}")
    registry.get(args.method)
    if args.workdir is not None and args.workdir.exists() and not args.workdir.is_dir():
        raise InputError(f"--workdir: expected a directory, got the file {args.workdir}")


def run(args: argparse.Namespace) -> int:
    check_args(args)
    workdir = str(args.workdir or Path(tempfile.mkdtemp(prefix="rgbw-bench-gil-")))
    from rgbw_service.bench.serve_scene import prepare

    prepare(Path(workdir), people=12, seconds=20.0, seed=7)  # build the scene once
    out: dict[str, Any] = {"machine": machine_info(), "method": args.method}
    out["load_average"] = {"start": load_average()}
    out["idle"] = _stats(_hops(args.seconds, args.rate))
    for name, ctx in (("engine_thread", "thread"), ("engine_process", "process")):
        stop: Any
        if ctx == "thread":
            stop, done = threading.Event(), mp.Value("l", 0)
            worker: Any = threading.Thread(
                target=_engine_loop, args=(workdir, args.method, stop, done), daemon=True
            )
        else:
            spawn = mp.get_context("spawn")
            stop, done = spawn.Event(), spawn.Value("l", 0)
            worker = spawn.Process(target=_engine_loop, args=(workdir, args.method, stop, done))
        worker.start()
        time.sleep(3.0)  # let the engine get going
        before = done.value
        t0 = time.monotonic()
        lat = _hops(args.seconds, args.rate)
        fps = (done.value - before) / (time.monotonic() - t0)
        stop.set()
        worker.join(30)
        p99_ratio = ratio(_stats(lat)["p99"], out["idle"]["p99"])
        out[name] = {**_stats(lat), "engine_fps": fps, "p99_over_idle": p99_ratio}
    out["load_average"]["end"] = load_average()
    if args.json:
        print(dumps(out))
        return 0
    print(machine_line())
    print(load_line(out["load_average"]["start"], out["load_average"]["end"]))
    print(
        f"bare Zenoh hop in this process, {args.rate:g} msg/s, engine = {args.method} (wall time)"
    )
    print(
        f"{'condition':<28}{'p50 ms':>9}{'p99 ms':>9}{'max ms':>9}{'engine fps':>12}"
        f"{'p99 / idle':>12}"
    )
    for name in ("idle", "engine_thread", "engine_process"):
        d = out[name]
        fps = f"{d['engine_fps']:.0f}" if "engine_fps" in d else "-"
        r = d.get("p99_over_idle")
        times = "-" if name == "idle" else "n/a" if r is None else f"{r:.2f}×"
        print(f"{name:<28}{d['p50']:>9.2f}{d['p99']:>9.2f}{d['max']:>9.2f}{fps:>12}{times:>12}")
    return 0


plugins.bench(
    plugins.Entry(
        "gil", "Zenoh callback latency with the engine in a thread vs a process", add_arguments, run
    )
)
