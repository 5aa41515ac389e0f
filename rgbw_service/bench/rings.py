"""``rgbw bench rings``: ring images of one frame (30 devices × 4 antennas, 0.1 m, 8 × 8 m).

Measures the rasterisation the W pipeline does per frame — every device's rings, its image,
its weighted centre of mass, and the frame's summed image W (Eq. 7) — on the default site.
The ring radii and widths are random but plausible (r̂ in [0.5, 10] m, width 0.4–2 m).

The baseline, timed on the same frames in the same run (interleaved frame by frame), is the
simple loop: the same images with every ring's distance map computed afresh, without
:class:`RingRasterizer`'s cache of one map per antenna. Reported: the median and p95 wall time
per frame, the median CPU time, the ratio of the baseline's median to the measured one, the
machine and its load average.
"""

from __future__ import annotations

import argparse
import math
import time
from typing import Any

import numpy as np
from pydantic import ValidationError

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
from rgbw_service.radio.rings import Ring, RingRasterizer, center_of_mass_spread
from rgbw_service.site.default import default_site
from rgbw_service.site.grid import GroundGrid

WARM_UP = 3
"""Frames run before the timed ones (distance maps are cached on first use)."""


def frame_rings(rng: np.random.Generator, antennas: np.ndarray, devices: int) -> list[list[Ring]]:
    """Random rings of ``devices`` devices around every antenna (antennas (α, 2))."""
    out = []
    for _ in range(devices):
        r = rng.uniform(0.5, 10.0, len(antennas))
        w = rng.uniform(0.4, 2.0, len(antennas))
        out.append(
            [
                Ring(
                    f"A{j}",
                    float(a[0]),
                    float(a[1]),
                    max(float(r[j] - w[j] / 2), 0.0),
                    float(r[j] + w[j] / 2),
                )
                for j, a in enumerate(antennas)
            ]
        )
    return out


def uncached_device_image(ras: RingRasterizer, rings: list[Ring]) -> np.ndarray:
    """The baseline: :meth:`RingRasterizer.device_image` with each distance map computed
    afresh (uint8 ndarray of shape ``grid.shape``)."""
    g = ras.grid
    img = np.zeros(g.shape, dtype=np.uint8)
    for r in rings:
        dx = (g.xs - r.x).astype(np.float32)
        dy = (g.ys - r.y).astype(np.float32)
        d = np.sqrt(dy[:, None] ** 2 + dx[None, :] ** 2)
        lo, hi = ras.bounds(r)
        img += (d >= lo) & (d <= hi)
    return img


def _frame(grid: GroundGrid, rings: list[list[Ring]], image: Any) -> None:
    W = np.zeros(grid.shape, dtype=np.float32)
    for dev in rings:
        img = image(dev)
        center_of_mass_spread(grid, img)
        W += img


def run_bench(*, devices: int, step: float, frames: int, seed: int) -> dict[str, object]:
    """Time ``frames`` frames (≥ 1), after :data:`WARM_UP` frames that are not timed."""
    if frames < 1:
        raise InputError(f"--frames: expected a number of frames ≥ 1, got {frames}")
    if devices < 1:
        raise InputError(f"--devices: expected a number of devices ≥ 1, got {devices}")
    if not (math.isfinite(step) and step > 0):
        raise InputError(f"--step: expected a positive grid step in metres, got {step}")
    if seed < 0:
        raise InputError(f"--seed: expected an integer ≥ 0, got {seed}")
    try:
        site = default_site(step=step)
    except ValidationError as exc:
        msg = exc.errors(include_url=False)[0]["msg"].removeprefix("Value error, ")
        raise InputError(f"--step: {msg[0].lower() + msg[1:]} (got {step})") from None
    grid = GroundGrid(site.ground)
    ras = RingRasterizer(grid)
    rng = np.random.default_rng(seed)
    work = [frame_rings(rng, site.antenna_xy, devices) for _ in range(WARM_UP + frames)]
    load0 = load_average()
    times, cpu, base = [], [], []
    for k, rings in enumerate(work):
        t0, c0 = time.perf_counter(), time.process_time()
        _frame(grid, rings, ras.device_image)
        t1, c1 = time.perf_counter(), time.process_time()
        _frame(grid, rings, lambda dev: uncached_device_image(ras, dev))
        t2 = time.perf_counter()
        if k >= WARM_UP:  # warm-up: distance maps are cached on first use
            times.append(t1 - t0)
            cpu.append(c1 - c0)
            base.append(t2 - t1)
    ms = np.array(times) * 1000.0
    median, base_median = float(np.median(ms)), float(np.median(base) * 1000.0)
    return {
        "devices": devices,
        "antennas": len(site.antennas),
        "grid": list(grid.shape),
        "step_m": step,
        "frames": len(ms),
        "ms_per_frame_median": median,
        "ms_per_frame_p95": float(np.percentile(ms, 95)),
        "cpu_ms_per_frame_median": float(np.median(cpu) * 1000.0),
        "baseline_ms_per_frame_median": base_median,
        "speedup": ratio(base_median, median),
        "load_average": {"start": load0, "end": load_average()},
        "machine": machine_info(),
    }


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--devices", type=int, default=30, help="devices per frame")
    p.add_argument("--step", type=float, default=0.1, help="grid step, m")
    p.add_argument(
        "--frames", type=int, default=200, help=f"frames timed (+{WARM_UP} warm-up, not timed)"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print JSON")


def run(args: argparse.Namespace) -> int:
    res = run_bench(devices=args.devices, step=args.step, frames=args.frames, seed=args.seed)
    if args.json:
        print(dumps(res))
    else:
        speedup = res["speedup"]
        load: Any = res["load_average"]
        print(
            f"ring images: {res['devices']} devices × {res['antennas']} antennas on grid "
            f"{res['grid']} (ny, nx) "
            f"({res['step_m']} m): median {res['ms_per_frame_median']:.2f} ms/frame wall "
            f"(CPU {res['cpu_ms_per_frame_median']:.2f}), "
            f"p95 {res['ms_per_frame_p95']:.2f} ms ({res['frames']} frames)"
        )
        print(
            f"baseline (distance maps not cached), same frames: median "
            f"{res['baseline_ms_per_frame_median']:.2f} ms/frame wall: "
            + ("n/a" if speedup is None else f"{speedup:.1f}× faster")
        )
        print(machine_line())
        print(load_line(load["start"], load["end"]))
    return 0


plugins.bench(
    plugins.Entry(
        "rings", "ring images per frame (W pipeline) vs the uncached loop", add_arguments, run
    )
)
