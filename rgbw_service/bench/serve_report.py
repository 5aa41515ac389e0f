"""The text report of ``rgbw bench serve`` (``--json`` prints the same results as JSON)."""

from __future__ import annotations

import argparse
from typing import Any

from rgbw_service.bench.machine import load_line, machine_line


def print_report(args: argparse.Namespace, res: dict[str, Any]) -> None:
    """Print the results of one run."""
    bare, served = res["bare_ms"], res["served_ms"]
    extra = res["settings"]["random_rss_devices"]
    print(machine_line())
    print(
        f"{args.people} people, {args.devices} devices ({args.outsiders} outside the area, "
        f"{extra} random RSS), method {args.method}, "
        f"fuser wait ≤ {args.wait_ms} ms ({'fixed' if args.fixed_wait else 'adaptive'}, "
        f"RSS delay estimate {res['rss_delay_ms']} ms), {res['frames_sent']} frames, "
        f"{res['rss_sent']} RSS"
    )
    print(f"{'path':<22}{'n':>6}{'p50 ms':>10}{'p99 ms':>10}{'max ms':>10}")
    for name, d in (("bare Zenoh hop", bare), ("frame → occupancy", served)):
        print(f"{name:<22}{d['n']:>6}{d['p50']:>10.2f}{d['p99']:>10.2f}{d['max']:>10.2f}")
    times = {q: "n/a" if r is None else f"{r:.0f}×" for q, r in res["served_over_bare"].items()}
    print(
        f"frame → occupancy against the bare hop (same run, wall time): "
        f"p50 {times['p50']}, p99 {times['p99']}"
    )
    ok = served["p99"] <= res["target_p99_ms"]
    print(
        f"target p99 ≤ 1.5 × bare p99 + wait = {res['target_p99_ms']:.1f} ms: "
        f"{'met' if ok else 'NOT met'}"
    )
    cpu = res["cpu_cores"]
    for k, pc in enumerate(res["per_camera"]):
        m0, m1 = res["mem_mb_per_camera"][k]
        e = pc["engine_ms"]
        print(
            f"camera {k}: published {pc['published']}, skipped {pc['skipped']} "
            f"({100 * pc['skipped'] / max(res['frames_sent'], 1):.1f} %), "
            f"rss received {pc['rss_received']}, {pc['messages_per_s']:.0f} msg/s, "
            f"engine {e.get('mean', float('nan')):.1f} ms/frame (CPU "
            f"{e.get('cpu_mean', float('nan')):.1f}, p99 {e.get('p99', float('nan')):.1f}), "
            f"daemon CPU {cpu['daemons'][k]:.2f} cores, memory {m0:.0f} → {m1:.0f} MiB"
        )
    load = res["load_average"]
    print(
        f"CPU over {res['seconds']:.0f} s: daemons {cpu['daemons_total']:.2f} cores, this bench "
        f"(source + consumer) {cpu['bench']:.2f} cores; "
        + load_line([load["start"]], [load["end"]])
    )
    threads = ", ".join(f"{name} {c:.2f}" for name, c in cpu["daemon0_threads"].items())
    print(f"camera 0's daemon by thread, cores: {threads} (Python's threads are all 'python*')")
    if len(res["mem_trace_mb"]) > 2:
        trace = ", ".join(f"{t:.0f}s {m:.0f}" for t, m in res["mem_trace_mb"])
        print(f"memory of camera 0's daemon, MiB: {trace}")
    c = res["serve_counters"]
    print(
        f"serve: published {c.get('frames_published', 0)}, skipped {c.get('frames_skipped', 0)}, "
        f"rss received {c.get('rss_received', 0)} of {res['rss_sent']}, "
        f"invalid {c.get('invalid', 0)}; memory {res['serve_mem_mb']['start']:.0f} → "
        f"{res['serve_mem_mb']['end']:.0f} MiB"
    )
