"""``rgbw experiment wradius``: does the radio payload's ``error_m`` hold 95 % of the phones?

For every seed a calibration walk (seed ``calib_offset + seed``, as ``table3``) is simulated
and a radio model fitted on it, which measures the site's W-only position radius by K-fold
over the walk (``radio.position_radius``). Then one crowd scene per size is simulated and the
W-only positions that ``rgbw-serve`` would publish are compared with the phones' true
positions (``evaluation.w_position``). Printed per crowd size, pooled over the seeds: the
median and 95th percentile of the error, the sites' radii, the share of positions within the
own site's radius (and its range over the seeds), and within the fallback radius of a model
without one (``DEFAULT_RADIUS_M``). ``--crowd NAME=VALUE`` overrides the crowd model of the
scenes (e.g. people spread over the room). Nothing here was tuned on the default seeds.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from rgbw_service.cli import plugins
from rgbw_service.errors import InputError
from rgbw_service.experiments.args import check_distinct, json_safe
from rgbw_service.experiments.scenes import (
    add_per_seed_arguments,
    calibration_walk,
    check_per_seed,
    crowd_block,
    crowd_overrides,
    refuse_tuning_seeds,
    simulated_scene,
)
from rgbw_service.radio.model import RadioModel
from rgbw_service.radio.position_radius import DEFAULT_RADIUS_M, RADIUS_QUANTILE


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_per_seed_arguments(p, people=[2, 6, 12], seeds=[1000, 1001, 1002])
    p.add_argument(
        "--also",
        type=float,
        action="append",
        default=[],
        metavar="R",
        help="also give the share within this fixed radius, m (repeatable; e.g. 2.2, the radius "
        "before session 15)",
    )
    p.add_argument("--json", action="store_true", help="print JSON")


def _model(workdir: Path, seed: int, seconds: float, preset: str) -> RadioModel:
    """The radio model of calibration walk ``seed``, with its measured radius (cached)."""
    from rgbw_service.radio.model import fit_model, load_model
    from rgbw_service.radio.samples import labelled_samples

    rec = calibration_walk(workdir, preset, seed, seconds)
    path = workdir / f"model-{preset}-{seed}-radius.rgbw"
    if path.is_file():
        cached = load_model(path, rec.site)
        if cached.position_radius_ is not None:
            return cached
    model = fit_model(rec.site, labelled_samples(rec))
    if model.position_radius_ is None:
        raise InputError(
            f"{rec.directory}: the walk is too short for the radius's folds (--calib-seconds "
            f"{seconds:g}); give a longer one"
        )
    model.save(path)
    return model


def _share(ok: np.ndarray) -> float:
    """The share of True in ``ok`` (NaN when empty: no phone heard)."""
    return float(np.mean(ok)) if ok.size else float("nan")


def run_wradius(args: argparse.Namespace) -> dict[str, Any]:
    from rgbw_service.evaluation.w_position import w_position_errors

    refuse_tuning_seeds(args)
    check_distinct("--people", args.people)
    check_distinct("--seeds", args.seeds)
    check_distinct("--also", args.also)
    for r in args.also:
        if not np.isfinite(r) or r <= 0:
            raise InputError(f"--also: expected a positive radius, metres, got {r}")
    crowd = crowd_overrides(args.preset, args.crowd)
    check_per_seed(args, crowd_block(args.preset, crowd))
    workdir = Path(args.workdir or tempfile.mkdtemp(prefix="rgbw-wradius-"))
    workdir.mkdir(parents=True, exist_ok=True)
    models = {}
    for seed in args.seeds:
        print(f"wradius: radio model of seed {seed} ...", file=sys.stderr, flush=True)
        models[seed] = _model(workdir, args.calib_offset + seed, args.calib_seconds, args.preset)
    rows = []
    for n in args.people:
        errors, within, per_seed = [], [], []
        for seed in args.seeds:
            print(f"wradius: {n} people, seed {seed} ...", file=sys.stderr, flush=True)
            e = w_position_errors(simulated_scene(workdir, args, n, seed, crowd), models[seed])
            pr = models[seed].position_radius_
            assert pr is not None  # _model refuses a model without one
            radius = pr.m
            errors.append(e)
            within.append(e <= radius)
            per_seed.append(
                {"seed": seed, "radius_m": radius, "samples": int(e.size),
                 "within_radius": _share(e <= radius)}
            )  # fmt: skip
        e_all = np.concatenate(errors)
        radii = [s["radius_m"] for s in per_seed]
        cover = [s["within_radius"] for s in per_seed]
        rows.append(
            {
                "people": n,
                "samples": int(e_all.size),
                "median_m": float(np.median(e_all)) if e_all.size else float("nan"),
                "q95_m": float(np.quantile(e_all, RADIUS_QUANTILE)) if e_all.size else float("nan"),
                "radius_m": {"mean": float(np.mean(radii)), "min": min(radii), "max": max(radii)},
                "within_radius": _share(np.concatenate(within)),
                "within_radius_per_seed": {"min": min(cover), "max": max(cover)},
                "within_default": _share(e_all <= DEFAULT_RADIUS_M),
                "within_also": {f"{r:g}": _share(e_all <= r) for r in args.also},
                "seeds": per_seed,
            }
        )
    return {
        "preset": args.preset,
        "seeds": list(args.seeds),
        "seconds": args.seconds,
        "crowd_overrides": crowd,
        "default_radius_m": DEFAULT_RADIUS_M,
        "quantile": RADIUS_QUANTILE,
        "rows": rows,
    }


def print_wradius(out: dict[str, Any]) -> None:
    crowd = ", ".join(f"{k}={v:g}" for k, v in out["crowd_overrides"].items()) or "default"
    print(
        f"W-only position radius — {out['preset']}, crowd {crowd}, seeds "
        f"{' '.join(map(str, out['seeds']))}, {out['seconds']:g} s: the error at each new RSS "
        "sample, and the share within the site's radius (measured on its calibration walk)"
    )
    print(
        f"{'people':>6}{'samples':>9}{'median m':>10}{'q95 m':>8}{'site radius m':>16}"
        f"{'within it':>11}{'per seed':>15}"
        + "".join(f"{'within ' + r + ' m':>13}" for r in out["rows"][0]["within_also"])
        + f"{'within ' + format(out['default_radius_m'], 'g') + ' m':>13}"
    )
    for r in out["rows"]:
        rad, ps = r["radius_m"], r["within_radius_per_seed"]
        print(
            f"{r['people']:>6}{r['samples']:>9}{r['median_m']:>10.2f}{r['q95_m']:>8.2f}"
            f"{rad['mean']:>8.2f} ({rad['min']:.2f}–{rad['max']:.2f})"
            f"{100 * r['within_radius']:>10.1f}%"
            f"{100 * ps['min']:>8.1f}–{100 * ps['max']:.1f}%"
            + "".join(f"{100 * v:>12.1f}%" for v in r["within_also"].values())
            + f"{100 * r['within_default']:>12.1f}%"
        )


def run(args: argparse.Namespace) -> int:
    out = run_wradius(args)
    if args.json:
        print(json.dumps(json_safe(out)))
    else:
        print_wradius(out)
    return 0


plugins.experiment(
    plugins.Entry(
        "wradius",
        "does the radio payload's error_m hold 95 % of the phones? (W-only position radius)",
        add_arguments,
        run,
    )
)
