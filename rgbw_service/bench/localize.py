"""``rgbw bench localize``: per-frame time of the whole localizer (radio pipeline + cascade).

Simulated frames of the default site (8 × 8 m, 160 × 120 mask, 4 antennas); the radio model is
fitted on a short calibration walk of another seed. Reported: the per-frame time at 12 people
on the 0.1 m grid, its growth with the number of people and the grid step, the dictionary build
time and memory, and the ratio to the OSQP reference path on the same frames.

Times are the median over frames of both the wall clock and the process CPU time: on a shared
machine the wall clock also counts the time other jobs hold the core, the CPU time is what
one core spends on a frame (the load average at the start and end is printed with the
figures; the 12-person row also gives the p95 of both). The reference runs
at the full size by default (``--ref-step`` 0.1 m, the main grid): both paths solve the same
candidate-restricted problems (``min_support``, part of the method), the reference with OSQP on
the dense Gram matrix of the restricted atoms (step 1 is dense: rings overlap everywhere) and a
sparse one for step 3. Peak RSS is read before the reference runs (its dense matrices are not
the localizer's memory).
"""

from __future__ import annotations

import argparse
import math
import resource
import tempfile
import time
import tracemalloc
from pathlib import Path
from typing import Any, Literal

import numpy as np

from rgbw_service.bench.machine import dumps, load_average, load_line, machine_info, machine_line
from rgbw_service.cli import plugins
from rgbw_service.errors import InputError
from rgbw_service.evaluation import iter_frames
from rgbw_service.localize.cascade import cascade
from rgbw_service.localize.localizer import SparseLocalizer
from rgbw_service.radio.model import RadioModel
from rgbw_service.recording.reader import Recording
from rgbw_service.site.default import default_site
from rgbw_service.stream.frames import FrameBundle


def _setup(workdir: Path, calib_s: float) -> RadioModel:
    from rgbw_service.radio.model import fit_model
    from rgbw_service.radio.samples import labelled_samples
    from rgbw_service.sim import SimConfig, simulate

    cal = Recording(simulate(SimConfig(calibration=True, seconds=calib_s, seed=7), workdir / "c"))
    return fit_model(cal.site, labelled_samples(cal))


def _frames(workdir: Path, people: int, step: float, n: int) -> list[FrameBundle]:
    from rgbw_service.sim import SimConfig, simulate

    site = default_site(step=step)
    cfg = SimConfig(people=people, seconds=max(2.0, (n + 15) / 15.0), seed=1000 + people)
    rec = Recording(simulate(cfg, workdir / f"p{people}-s{step:g}", site=site))
    return list(iter_frames(rec))[-n:]


def _time_frames(
    loc: SparseLocalizer, frames: list[FrameBundle]
) -> tuple[float, float, float, float]:
    """Median (wall, CPU) and p95 (wall, CPU) seconds per frame of ``loc.localize`` (pipeline
    included)."""
    wall, cpu = [], []
    loc.localize(frames[0])  # warm-up: compiled kernels loaded, caches filled
    for fb in frames:
        t0, c0 = time.perf_counter(), time.process_time()
        loc.localize(fb)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return (
        float(np.median(wall)),
        float(np.median(cpu)),
        float(np.percentile(wall, 95)),
        float(np.percentile(cpu, 95)),
    )


def _build(step: float, model: RadioModel, method: str) -> tuple[float, float, SparseLocalizer]:
    tracemalloc.start()
    t0 = time.perf_counter()
    loc = SparseLocalizer(default_site(step=step), method, model)
    dt = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    return dt, peak, loc


def check_args(args: argparse.Namespace) -> None:
    """Refuse bad flags before the calibration walk is simulated."""
    for flag, n in (("--frames", args.frames), ("--ref-frames", args.ref_frames)):
        if n < 1:
            raise InputError(f"{flag}: expected a number of frames ≥ 1, got {n}")
    for n in args.people:
        if not 1 <= n <= 60:
            raise InputError(f"--people: expected numbers of people in [1, 60], got {n}")
    steps = [("--steps", st) for st in args.steps]
    if args.ref_step is not None:
        steps.append(("--ref-step", args.ref_step))
    for flag, st in steps:
        if not (math.isfinite(st) and st > 0):
            raise InputError(f"{flag}: expected a positive grid step in metres, got {st}")
    if not (math.isfinite(args.calibration_seconds) and 0 < args.calibration_seconds <= 86400):
        raise InputError(
            "--calibration-seconds: expected a duration in (0, 86400] s, "
            f"got {args.calibration_seconds}"
        )


def run(args: argparse.Namespace) -> int:
    check_args(args)
    out: dict[str, Any] = {"machine": machine_info(), "load_average": {"start": load_average()}}
    with tempfile.TemporaryDirectory(prefix="rgbw-bench-") as tmp:
        wd = Path(tmp)
        model = _setup(wd, args.calibration_seconds)
        method = args.method
        rings: Literal["device", "summed"] = "device" if method == "cascade-device" else "summed"
        out["method"] = method
        build_s, build_mb, loc = _build(0.1, model, method)
        out["dictionary"] = {
            "step_m": 0.1,
            "points": loc.dictionary.n_points,
            "build_s": build_s,
            "peak_mib": build_mb,
        }
        frames = _frames(wd, 12, 0.1, args.frames)
        per, per_cpu, p95, p95_cpu = _time_frames(loc, frames)
        out["main"] = {
            "people": 12,
            "step_m": 0.1,
            "ms_per_frame": 1e3 * per,
            "cpu_ms_per_frame": 1e3 * per_cpu,
            "ms_per_frame_p95": 1e3 * p95,
            "cpu_ms_per_frame_p95": 1e3 * p95_cpu,
            "frames_per_s": 1.0 / per,
            "cpu_frames_per_s": 1.0 / per_cpu,
        }
        out["people"] = []
        for n in args.people:
            fl = _frames(wd, n, 0.1, args.frames)
            lp = SparseLocalizer(default_site(step=0.1), method, model)
            w, c, *_ = _time_frames(lp, fl)
            out["people"].append(
                {"people": n, "ms_per_frame": 1e3 * w, "cpu_ms_per_frame": 1e3 * c}
            )
        out["step"] = []
        for st in args.steps:
            fl = _frames(wd, 12, st, args.frames)
            bs, bm, ls = _build(st, model, method)
            w, c, *_ = _time_frames(ls, fl)
            out["step"].append(
                {
                    "step_m": st,
                    "points": ls.dictionary.n_points,
                    "build_s": bs,
                    "build_peak_mib": bm,
                    "ms_per_frame": 1e3 * w,
                    "cpu_ms_per_frame": 1e3 * c,
                }
            )
        out["peak_rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
        # fast against the OSQP reference on identical problems (full size by default)
        ref_step = args.ref_step or (0.4 if rings == "device" else 0.1)
        fl = _frames(wd, 12, ref_step, args.ref_frames)
        ref_method = "cascade-device" if rings == "device" else "cascade"
        lr = SparseLocalizer(default_site(step=ref_step), ref_method, model)
        fast_t, ref_t, gap, atoms = [], [], 0.0, []
        noise, support = lr.params.noise, lr.params.min_support
        for fb in fl:
            obs = lr.observe(fb)
            kw: dict[str, Any] = {"noise": noise, "min_support": support, "rings": rings}
            cascade(lr.dictionary, obs, solver="fast", **kw)  # warm-up
            t0 = time.process_time()
            a = cascade(lr.dictionary, obs, solver="fast", **kw)
            t1 = time.process_time()
            b = cascade(lr.dictionary, obs, solver="reference", **kw)
            t2 = time.process_time()
            fast_t.append(t1 - t0)
            ref_t.append(t2 - t1)
            atoms.append(int(lr.dictionary.supported(obs.F.astype(float), support).size))
            gap = max(gap, float(np.abs(a.occupancy - b.occupancy).max(initial=0.0)))
        out["reference"] = {
            "step_m": ref_step,
            "points": lr.dictionary.n_points,
            "restricted_points": int(np.median(atoms)),
            "fast_cpu_ms": 1e3 * float(np.median(fast_t)),
            "osqp_cpu_ms": 1e3 * float(np.median(ref_t)),
            "ratio": float(np.median(ref_t) / np.median(fast_t)),
            "max_abs_x_diff": gap,
            "frames": len(fl),
        }
    out["load_average"]["end"] = load_average()
    if args.json:
        print(dumps(out, indent=2))
        return 0
    print(f"{machine_line()}; method {out['method']}")
    print(load_line(out["load_average"]["start"], out["load_average"]["end"]))
    d = out["dictionary"]
    print(
        f"dictionary: {d['points']} points, build {d['build_s']:.2f} s, "
        f"peak {d['peak_mib']:.0f} MiB (tracemalloc)"
    )
    mm = out["main"]
    print(
        f"12 people, 0.1 m: CPU {mm['cpu_ms_per_frame']:.1f} ms/frame = "
        f"{mm['cpu_frames_per_s']:.0f} frames/s on one core; wall {mm['ms_per_frame']:.1f} ms "
        f"(median of {args.frames}; p95 CPU {mm['cpu_ms_per_frame_p95']:.1f}, "
        f"wall {mm['ms_per_frame_p95']:.1f} ms)"
    )
    for r in out["people"]:
        print(
            f"  people {r['people']:3d}: CPU {r['cpu_ms_per_frame']:7.1f} ms/frame, "
            f"wall {r['ms_per_frame']:7.1f}"
        )
    for r in out["step"]:
        print(
            f"  step {r['step_m']:.2f} m ({r['points']} points): CPU {r['cpu_ms_per_frame']:7.1f} "
            f"ms/frame, wall {r['ms_per_frame']:7.1f}, build {r['build_s']:.2f} s, "
            f"{r['build_peak_mib']:.0f} MiB"
        )
    print(f"peak RSS {out['peak_rss_mib']:.0f} MiB (before the reference)")
    r = out["reference"]
    print(
        f"reference at {r['step_m']} m ({r['points']} points, {r['restricted_points']} after "
        f"min_support; cascade{' (device blocks)' if rings == 'device' else ''}, "
        f"{r['frames']} frame(s), CPU): OSQP {r['osqp_cpu_ms']:.0f} ms, "
        f"fast {r['fast_cpu_ms']:.2f} ms, ratio {r['ratio']:.0f}×, "
        f"max |Δx| {r['max_abs_x_diff']:.1e}"
    )
    return 0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--method",
        choices=("cascade", "cascade-device", "rgbw-complete"),
        default="cascade",
        help="cascade: the paper's summed W; cascade-device: per-device ring blocks; "
        "rgbw-complete: RGB first, then one unit per unresolved device (its OSQP ratio is "
        "measured on the summed cascade, whose QPs it does not solve)",
    )
    p.add_argument("--frames", type=int, default=10, help="frames timed per configuration")
    p.add_argument("--people", type=int, nargs="+", default=[2, 6, 12, 20, 30])
    p.add_argument("--steps", type=float, nargs="+", default=[0.2, 0.1, 0.05])
    p.add_argument(
        "--ref-step",
        type=float,
        default=None,
        help="grid step of the OSQP ratio (default 0.1 m, full size; 0.4 m for cascade-device, "
        "whose 12 × 3 300 atoms have no dense Gram matrix in memory)",
    )
    p.add_argument("--ref-frames", type=int, default=1, help="frames of the OSQP ratio")
    p.add_argument("--calibration-seconds", type=float, default=120.0)
    p.add_argument("--json", action="store_true")


plugins.bench(
    plugins.Entry(
        "localize",
        "per-frame time of the cascade localizer vs the OSQP reference",
        add_arguments,
        run,
    )
)
