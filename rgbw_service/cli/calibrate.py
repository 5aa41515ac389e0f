"""``rgbw calibrate RECORDING -o MODEL``: fit the radio model on a calibration walk (§3, §6.1).

The truth comes from the recording's ``truth.csv``; the model (correction, noise classifiers,
bound regressors, fingerprints, the W-only position radius) is written as
``rgbw.radio-model/2`` (``docs/radio.md``).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from rgbw_service.cli.paths import check_out
from rgbw_service.errors import InputError
from rgbw_service.radio.model import MIN_SAMPLES, fit_model
from rgbw_service.radio.params import ModelParams
from rgbw_service.radio.position_radius import DEFAULT_RADIUS_M
from rgbw_service.radio.samples import area_coverage, labelled_samples
from rgbw_service.recording.reader import Recording

LOW_COVERAGE = 0.5
"""A walk whose labelled positions fall in fewer than this share of the area's 1 m cells gets
a warning."""


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "calibrate",
        help="fit the radio model (correction, noise SVMs, bound SVRs) on a calibration walk",
        description="Fit the per-antenna radio model of §3 on a recording with truth.csv.",
    )
    p.add_argument("recording", type=Path, help="calibration recording (rgbw.recording/1)")
    p.add_argument("-o", "--output", type=Path, required=True, help="model file to write")
    p.add_argument("--force", action="store_true", help="overwrite -o if it exists")
    p.add_argument(
        "--lags",
        type=int,
        default=ModelParams.lags,
        help=f"time steps of Eq. 4 (default {ModelParams.lags})",
    )
    p.add_argument(
        "--window-ms",
        type=int,
        default=ModelParams.window_ms,
        help=f"max age of a lag, ms (default {ModelParams.window_ms})",
    )
    p.add_argument(
        "--no-grid",
        dest="grid",
        action="store_false",
        help="skip the cross-validated choice of the SVM's C and γ",
    )
    p.add_argument("--seed", type=int, default=0, help="subsampling seed (default 0)")
    p.add_argument(
        "--radius-folds",
        type=int,
        default=ModelParams.radius_folds,
        metavar="K",
        help="measure the W-only position radius (the radio payload's error_m) by K-fold over "
        f"time blocks of the walk, K more fits; 0: not measured, the model then says "
        f"{DEFAULT_RADIUS_M:g} m (default {ModelParams.radius_folds})",
    )
    p.set_defaults(func=run)


def check_args(args: argparse.Namespace) -> None:
    """Refuse bad flags and an output that cannot be written (or exists, unless ``--force``),
    before the fit."""
    if args.lags < 1:
        raise InputError(f"--lags: expected a number of time steps ≥ 1, got {args.lags}")
    if args.window_ms <= 0:
        raise InputError(f"--window-ms: expected a positive number of ms, got {args.window_ms}")
    if args.seed < 0:
        raise InputError(f"--seed: expected an integer ≥ 0, got {args.seed}")
    if args.radius_folds < 0 or args.radius_folds == 1:
        raise InputError(
            f"--radius-folds: expected 0 (not measured) or an integer ≥ 2, got {args.radius_folds}"
        )
    check_out(args.output, force=args.force, flag="--output", what="a model file")


def print_left_out(left_out: Mapping[str, int]) -> None:
    """The readings left out, by reason, on stderr: ``left out: REASON: N`` (docs/recording.md;
    ``rgbw eval`` prints its own the same way)."""
    for k, v in sorted(left_out.items()):
        print(f"left out: {k}: {v}", file=sys.stderr)


def run(args: argparse.Namespace) -> int:
    check_args(args)
    rec = Recording(args.recording)
    counters: Counter[str] = Counter()
    samples = labelled_samples(rec, counters=counters)
    if len(samples) < MIN_SAMPLES:
        print_left_out(counters)
        raise InputError(
            f"{args.recording}: expected a calibration walk with at least {MIN_SAMPLES} RSS "
            f"samples of a phone whose carrier is in truth.csv, got {len(samples)} (rgbw "
            "simulate --calibration makes one)"
        )
    params = ModelParams(
        lags=args.lags,
        window_ms=args.window_ms,
        svc_grid=args.grid,
        seed=args.seed,
        radius_folds=args.radius_folds,
    )
    # The fit is the long part (the SVMs' grid search) and reports no steps: say what runs.
    tty = sys.stderr.isatty()
    if tty:
        grid = ", choosing the SVMs' C and γ" if args.grid else ""
        folds = args.radius_folds
        radius = f", then {folds} more for the W-only position radius" if folds else ""
        print(
            f"calibrate: fitting {len(rec.site.antennas)} antennas on {len(samples)} samples"
            f"{grid}{radius} ...",
            end="",
            file=sys.stderr,
            flush=True,
        )
    t0, done = time.monotonic(), ""
    try:
        model = fit_model(rec.site, samples, params)
        done = f" {time.monotonic() - t0:.1f} s"
    finally:
        if tty:  # end the line, also before an error message
            print(done, file=sys.stderr)
    model.save(args.output)
    print(f"fitted on {len(samples)} samples of site {rec.site.site!r} → {args.output}")
    for j, a in enumerate(model.antenna_ids):
        print(
            f"  {a}: a={model.a_[j]:.4g} b={model.b_[j]:.4g} "
            f"noise share={model.info_['noise_share'][j]:.2f}"
        )
    covered, cells = area_coverage(samples, rec.site.ground)
    print(f"  walk coverage: {covered} of the area's {cells} 1 m cells ({covered / cells:.0%})")
    if covered < LOW_COVERAGE * cells:
        print(
            f"rgbw calibrate: warning: the walk covers only {covered / cells:.0%} of the area "
            "(1 m cells): the model and its W-only position radius hold for the part it "
            "covered; walk the whole area (docs/radio.md)",
            file=sys.stderr,
        )
    pr = model.position_radius_
    if pr is not None:
        print(
            f"  W-only position radius: {pr.m:.2f} m holds {pr.quantile:.0%} of {pr.samples} "
            f"positions not fitted on ({pr.folds} folds; median error {pr.median_m:.2f} m)"
        )
    else:
        why = (
            "--radius-folds 0"
            if not args.radius_folds
            else "too few samples for the folds, or a fold could not be fitted: -v says which"
        )
        print(
            f"  W-only position radius: not measured ({why}); the model says {DEFAULT_RADIUS_M:g} m"
        )
    print_left_out(counters)
    return 0
