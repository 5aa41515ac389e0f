"""``rgbw experiment table3``: device assignment vs crowd size (paper Table 3) and beyond.

For every evaluation seed a calibration walk (``SimConfig(calibration=True)``, seed
``calib_offset + seed``) is simulated and a radio model fitted on it; then one scene per crowd
size is simulated and the three identity methods run side by side on the same tracks:
``greedy`` and ``hungarian`` (the paper's model) at every anchor point, ``temporal`` (ours).
Printed: the correct-assignment rate (all anchors, and anchors ≥ 10 s after the device was
first heard) beside the paper's numbers, the share of pairs whose carrier is tracked at all (the
ceiling of every method: the others count as wrong), tracking MOTA / IDF1, how long a person
keeps one track ("same track s": the mean run, and in brackets the duration-weighted mean; see
``track.summaries.same_track_runs``), and with ``--plot`` the accuracy against observation
time. ``--param NAME=VALUE`` overrides a parameter of ``temporal``; ``--perfect-association``
adds a diagnostic ceiling that reads the truth (``track.evaluate.perfect_association``).
``--crowd NAME=VALUE`` overrides a field of the preset's crowd model (``sim.config.CrowdParams``)
for the scenes, not for the calibration walks; every row reports how crowded its scenes were
(nearest-neighbour spacing and walking speed of the truth people, ``evaluation.crowd``), to
set beside the paper's "1 to 2 meters away from each other" (§6.3).
Seeds 1–9 and 500–503 were used for tuning; the default seeds are never those.

A localizer's detections are cached per (recording, detector, model) in
``WORKDIR/detections`` (``--workdir``), so that identity experiments re-run in seconds; delete
the directory after changing a localizer.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import tempfile
from itertools import pairwise
from pathlib import Path
from typing import Any

from rgbw_service.cli import plugins
from rgbw_service.experiments.args import check_distinct, check_plot, json_safe
from rgbw_service.experiments.scenes import TUNING_SEEDS as TUNING_SEEDS
from rgbw_service.experiments.scenes import (
    add_per_seed_arguments,
    calibration_walk,
    check_per_seed,
    crowd_block,
    crowd_overrides,
    refuse_tuning_seeds,
    simulated_scene,
)
from rgbw_service.experiments.table3_pool import (
    add_summary,
    add_within,
    method_row,
    pool_curve,
    within_row,
)
from rgbw_service.experiments.table3_text import print_table3
from rgbw_service.recording.reader import TruthFrame
from rgbw_service.track.evaluate import (
    CURVE_EDGES_S,
    NOISY_TRUTH,
    accuracy_curve,
    check_detector,
    identity_for,
    identity_summary,
    is_noisy_truth,
    perfect_association,
    run_recording,
    same_track_runs,
    same_track_summary,
    with_overrides,
)
from rgbw_service.track.metrics import mot_scores
from rgbw_service.track.pipeline import METHODS

PERFECT = "perfect_association"
"""The key of the perfect-association diagnostic in ``curve`` (a ceiling, not a method)."""


def _model(workdir: Path, seed: int, seconds: float, preset: str) -> Path:
    from rgbw_service.radio.model import fit_model
    from rgbw_service.radio.modelfile import save_model
    from rgbw_service.radio.samples import labelled_samples

    path = workdir / f"model-{preset}-{seed}.json"
    if not path.exists():
        rec = calibration_walk(workdir, preset, seed, seconds)
        save_model(fit_model(rec.site, labelled_samples(rec)), path)
    return path


def run_table3(args: argparse.Namespace) -> dict[str, Any]:
    from rgbw_service.evaluation.crowd import crowd_stats

    # every argument is checked before the first scene is simulated
    refuse_tuning_seeds(args)
    check_distinct("--people", args.people)
    check_distinct("--seeds", args.seeds)
    check_detector(args.detector)
    params = with_overrides(identity_for(args.detector), args.param)
    if args.param and args.perfect_association:
        print(
            "rgbw experiment table3: note: --perfect-association runs temporal with the clean "
            "parameters (CLEAN_IDENTITY); --param applies to the methods only",
            file=sys.stderr,
        )
    crowd = crowd_overrides(args.preset, args.crowd)
    check_per_seed(args, crowd_block(args.preset, crowd))
    check_plot(args.plot)
    workdir = Path(args.workdir or tempfile.mkdtemp(prefix="rgbw-table3-"))
    workdir.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    curves: dict[str, dict[int, list[list[float]]]] = {m: {} for m in METHODS}
    for n in args.people:
        agg: dict[str, list[float]] = {}
        pooled: dict[str, list[float]] = {}  # method.share → [Σ share × pairs, Σ pairs]
        near: dict[str, list[float]] = {}  # within 1 m of the carrier: name → [Σ within, Σ]
        runs: list[float] = []
        per_seed = []
        scenes: list[list[TruthFrame]] = []
        for seed in args.seeds:
            model = _model(workdir, args.calib_offset + seed, args.calib_seconds, args.preset)
            recording = simulated_scene(workdir, args, n, seed, crowd)
            run = run_recording(
                recording,
                model=model,
                detector=args.detector,
                params=params,
                seed=seed,
                cache_dir=workdir / "detections",
            )
            scenes.append([tf for tf, _ in run.frames])
            res: dict[str, Any] = {"seed": seed, "ms_per_frame_tracker": run.ms_per_frame}
            seed_runs = same_track_runs(run)
            runs += seed_runs
            res.update(same_track_summary(seed_runs))
            for m in METHODS:
                s = identity_summary(run, m)
                res[m] = s
                add_summary(pooled, m, s)
                pool_curve(curves.setdefault(m, {}), n, accuracy_curve(run.anchors[m], run))
            add_within(near, run)
            if args.perfect_association:
                pa = perfect_association(
                    recording,
                    model=model,
                    detector=args.detector,
                    seed=seed,
                    cache_dir=workdir / "detections",
                )
                res["perfect_association"] = pa
                pool_curve(curves.setdefault(PERFECT, {}), n, pa["curve"])
                agg.setdefault("pa.acc10", []).append(
                    pa["accuracy_after_10s"] * pa["anchors_after_10s"]
                )
                agg.setdefault("pa.anchors", []).append(pa["anchors_after_10s"])
            res["mot"] = mot_scores((tf, r["temporal"]) for tf, r in run.frames)
            agg.setdefault("mota", []).append(res["mot"]["mota"])
            agg.setdefault("idf1", []).append(res["mot"]["idf1"])
            per_seed.append(res)
        row: dict[str, Any] = {"people": n, "seeds": per_seed}
        for m in METHODS:
            row.update(method_row(pooled, m))
        row.update(within_row(near))
        row["crowd"] = dataclasses.asdict(crowd_stats(scenes))
        row["mota"] = sum(agg["mota"]) / len(agg["mota"])
        row["idf1"] = sum(agg["idf1"]) / len(agg["idf1"])
        row.update(same_track_summary(runs))
        if args.perfect_association:
            pairs = sum(agg["pa.anchors"])
            row["perfect_association_after_10s"] = (
                sum(agg["pa.acc10"]) / pairs if pairs else math.nan
            )
        rows.append(row)
    curve_out = {
        m: {n: [c[0] / c[1] if c[1] else math.nan for c in v] for n, v in by_n.items()}
        for m, by_n in curves.items()
    }
    return {
        "detector": args.detector,
        "params": dataclasses.asdict(params),
        "overrides": list(args.param),
        "crowd_overrides": crowd,
        "outsiders": args.outsiders,
        "perfect_association": bool(args.perfect_association),
        "detector_note": "truth + noise, NOT a localizer" if is_noisy_truth(args.detector) else "",
        "preset": args.preset,
        "seeds": list(args.seeds),
        "seconds": args.seconds,
        "rows": rows,
        "curve_edges_s": [e if math.isfinite(e) else None for e in CURVE_EDGES_S],
        "curve": curve_out,
    }


def _plot(out: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    edges = [e if e is not None else 60.0 for e in out["curve_edges_s"]]
    mids = [(a + b) / 2 for a, b in pairwise(edges)]
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for m, style in (("greedy", ":"), ("hungarian", "--"), ("temporal", "-"), (PERFECT, "-.")):
        for n, vals in sorted(out["curve"].get(m, {}).items()):
            name = "perfect association (diagnostic)" if m == PERFECT else m
            ax.plot(mids, [100 * v for v in vals], style, marker="o", label=f"{name}, {n} people")
    ax.set_xlabel("time since the device was first heard (s)")
    ax.set_ylabel("correct assignment (%)")
    ax.set_title(f"Device assignment vs observation time ({out['detector']})")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_per_seed_arguments(p, people=[2, 4, 6, 8, 10, 12], seeds=[1000, 1001])
    p.add_argument(
        "--detector",
        default="cascade",
        help=f"localizer name, {NOISY_TRUTH} or {NOISY_TRUTH}:SD:MISS (truth + N(0, SD²), misses)",
    )
    p.add_argument(
        "--perfect-association",
        action="store_true",
        help="also score temporal on the tracks relabelled by the truth person each is matched "
        "to: a diagnostic ceiling (reads the truth, not a method), what identity would reach "
        "if the tracker never swapped people (with the clean temporal parameters, whatever "
        "--param says)",
    )
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override a parameter of temporal (repeatable; e.g. memory_s=5; default: the "
        "detector's, LOCALIZER_IDENTITY or CLEAN_IDENTITY)",
    )
    p.add_argument(
        "--outsiders",
        type=int,
        default=0,
        help="phones heard from outside the area in every scene (default 0; docs/simulator.md, "
        "Outsiders): the table adds the share of their anchors put on a person",
    )
    p.add_argument("--plot", type=Path, default=None, help="write the accuracy-vs-time plot")
    p.add_argument("--json", action="store_true", help="print JSON")


def run(args: argparse.Namespace) -> int:
    out = run_table3(args)
    if args.json:
        print(json.dumps(json_safe(out)))
    else:
        print_table3(out)
    if args.plot is not None:
        _plot(out, args.plot)
    return 0


plugins.experiment(
    plugins.Entry("table3", "device assignment vs crowd size (paper Table 3)", add_arguments, run)
)
