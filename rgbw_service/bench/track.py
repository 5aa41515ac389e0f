"""``rgbw bench track``: tracking and device assignment per frame (12 people, 30 devices).

Times what the identity pipeline adds to a frame once the detections and the W observations
exist: the tracker update (predict, gated Hungarian, update, initiation, deletion, tracklet
segmentation), and the temporal model (tracklet links, ring evidence for the devices with a new
sample at about 3.5 Hz each, the joint assignment). Walkers move at 1–1.5 m/s in an 8 × 8 m
site at 15 fps; the rings are drawn around the true distances with log-normal noise.
``--params localizer`` runs the tracker and ``temporal`` parameters used with a real
localizer's detections (``LOCALIZER_TRACKING``, ``LOCALIZER_IDENTITY``: the W-position term
on), ``clean`` (default) those used with noisy truth.

The baseline, timed on the same frames in the same run, is the same tracker with the paper's
per-frame device assignment (``AnchorAssigner("hungarian")`` on the W-only positions) in place
of the temporal model. Reported: the median and p95 wall time per frame, the median CPU time,
the tracker's share, the ratio of the measured median to the baseline's, the machine and its
load average.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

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
from rgbw_service.radio.rings import Ring
from rgbw_service.site.default import default_site
from rgbw_service.track.identity.anchor import AnchorAssigner
from rgbw_service.track.identity.base import Observation
from rgbw_service.track.identity.temporal import TemporalIdentity
from rgbw_service.track.pipeline import LOCALIZER_IDENTITY, LOCALIZER_TRACKING
from rgbw_service.track.tracker import Tracker

FPS = 15.0
WARM_UP = 30
"""Frames run before the timed ones."""


def run_bench(
    *, people: int, devices: int, frames: int, seed: int, params: str = "clean"
) -> dict[str, object]:
    """Run ``frames`` frames; the first :data:`WARM_UP` are not timed (so ``frames`` must be
    larger: the CLI's ``--frames`` counts the timed ones)."""
    if frames <= WARM_UP:
        raise InputError(f"--frames: expected a number of timed frames ≥ 1, got {frames - WARM_UP}")
    if people < 1:
        raise InputError(f"--people: expected a number of people ≥ 1, got {people}")
    if devices < 0:
        raise InputError(f"--devices: expected a number of devices ≥ 0, got {devices}")
    if seed < 0:
        raise InputError(f"--seed: expected an integer ≥ 0, got {seed}")
    site = default_site()
    rng = np.random.default_rng(seed)
    xy = rng.uniform(1.0, 7.0, (people, 2))
    goal = rng.uniform(1.0, 7.0, (people, 2))
    carrier = rng.integers(0, people, devices)
    axy = site.antenna_xy
    localizer = params == "localizer"
    tracker = LOCALIZER_TRACKING.build() if localizer else Tracker()
    ident = TemporalIdentity.for_site(site, LOCALIZER_IDENTITY if localizer else None)
    anchor = AnchorAssigner("hungarian")
    load0 = load_average()
    times, t_track, cpu, base = [], [], [], []
    for k in range(frames):
        d = goal - xy
        dist = np.linalg.norm(d, axis=1)
        goal[dist < 0.3] = rng.uniform(1.0, 7.0, (int((dist < 0.3).sum()), 2))
        xy = xy + d / np.maximum(dist, 1e-9)[:, None] * 1.2 / FPS
        det = xy + rng.normal(0.0, 0.1, xy.shape)
        obs = []
        for i in np.nonzero(rng.random(devices) < 3.5 / FPS)[0]:
            p = xy[carrier[i]]
            rings = []
            for a, (ax, ay) in zip(site.antenna_ids, axy, strict=True):
                r = float(np.hypot(p[0] - ax, p[1] - ay) * np.exp(rng.normal(0, 0.2)))
                rings.append(Ring(a, float(ax), float(ay), max(r - 0.6, 0.0), r + 0.6))
            # the W-only position (used by the localizer parameters): the carrier + 1 m noise
            w = p + rng.normal(0.0, 1.0, 2)
            obs.append(Observation(f"dev{i}", tuple(rings), (float(w[0]), float(w[1]))))
        t = round(k * 1000 / FPS)
        t0, c0 = time.perf_counter(), time.process_time()
        tracks = tracker.update(t, det)
        t1 = time.perf_counter()
        ident.on_tracklets(tracker.events)
        ident.observe(t, obs, tracks)
        ident.assign(t, tracks)
        t2, c2 = time.perf_counter(), time.process_time()
        anchor.assign(obs, tracks)
        t3 = time.perf_counter()
        if k >= WARM_UP:  # warm-up: tracks are confirmed, every device heard
            times.append(t2 - t0)
            t_track.append(t1 - t0)
            cpu.append(c2 - c0)
            base.append((t1 - t0) + (t3 - t2))
    ms = np.array(times) * 1000.0
    median, base_median = float(np.median(ms)), float(np.median(base) * 1000.0)
    return {
        "people": people,
        "devices": devices,
        "params": params,
        "frames": len(ms),
        "ms_per_frame_median": median,
        "ms_per_frame_p95": float(np.percentile(ms, 95)),
        "cpu_ms_per_frame_median": float(np.median(cpu) * 1000.0),
        "ms_tracker_median": float(np.median(t_track) * 1000.0),
        "baseline_ms_per_frame_median": base_median,
        "over_baseline": ratio(median, base_median),
        "load_average": {"start": load0, "end": load_average()},
        "machine": machine_info(),
    }


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--people", type=int, default=12)
    p.add_argument("--devices", type=int, default=30)
    p.add_argument(
        "--frames", type=int, default=600, help=f"frames timed (+{WARM_UP} warm-up, not timed)"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--params",
        choices=("clean", "localizer"),
        default="clean",
        help="tracker and temporal parameters: for noisy truth or for a real localizer",
    )
    p.add_argument("--json", action="store_true", help="print JSON")


def run(args: argparse.Namespace) -> int:
    res = run_bench(
        people=args.people,
        devices=args.devices,
        frames=args.frames + WARM_UP,
        seed=args.seed,
        params=args.params,
    )
    if args.json:
        print(dumps(res))
    else:
        over = res["over_baseline"]
        load: Any = res["load_average"]
        print(
            f"track + identity ({res['params']} parameters): {res['people']} people, "
            f"{res['devices']} devices: "
            f"median {res['ms_per_frame_median']:.3f} ms/frame wall "
            f"(CPU {res['cpu_ms_per_frame_median']:.3f}), p95 "
            f"{res['ms_per_frame_p95']:.3f} ms (tracker alone {res['ms_tracker_median']:.3f} ms)"
        )
        print(
            f"baseline (the tracker + the paper's per-frame Hungarian assignment), same frames: "
            f"median {res['baseline_ms_per_frame_median']:.3f} ms/frame wall: "
            + ("n/a" if over is None else f"track + identity takes {over:.2f}× its time")
        )
        print(machine_line())
        print(load_line(load["start"], load["end"]))
    return 0


plugins.bench(
    plugins.Entry(
        "track",
        "tracking + device assignment per frame vs the paper's Hungarian",
        add_arguments,
        run,
    )
)
