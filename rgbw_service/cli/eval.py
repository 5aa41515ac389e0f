"""``rgbw eval RECORDING --method NAME [--model MODEL] [--json]``: score a method."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from rgbw_service import jsonout
from rgbw_service.cli.calibrate import print_left_out
from rgbw_service.cli.progress import Progress
from rgbw_service.errors import InputError, RecordingError
from rgbw_service.evaluation.breakdown import Breakdown
from rgbw_service.evaluation.localization import PAPER_THRESHOLD_M
from rgbw_service.evaluation.runner import RecordingScan, evaluate, scan_recording
from rgbw_service.methods import registry
from rgbw_service.radio.trilateration import MIN_ANTENNAS
from rgbw_service.recording.reader import Recording, TruthFrame
from rgbw_service.recording.writer import SITE
from rgbw_service.stream.frames import DEFAULT_WINDOW_MS, FrameBundle

# Flags of the localization task only (given with --task identity, they are refused).
_LOCALIZATION_ONLY = ("window_ms", "threshold", "tracked", "breakdown")


def register(sub: Any) -> None:
    methods = registry.available()
    listing = "; ".join(f"{m.name}: {m.summary}" for m in methods.values()) or "none yet"
    p: argparse.ArgumentParser = sub.add_parser(
        "eval",
        help="score a localization method on a recording",
        description="Run a method on a recording and score it against truth.csv. "
        f"Methods: {listing}",
    )
    p.add_argument("recording", type=Path, help="recording directory (rgbw.recording/1)")
    p.add_argument(
        "--task",
        choices=("localization", "identity"),
        default="localization",
        help="localization (default): score detections; identity: score device assignment "
        "(--method greedy|hungarian|temporal, --detector the localization method)",
    )
    p.add_argument("--method", required=True, help="method name (see above)")
    p.add_argument(
        "--detector",
        default=None,
        help="identity task: localization method giving the detections (default cascade), or "
        "noisy-truth[:SD:MISS] (truth with SD m of noise and a MISS share of misses)",
    )
    p.add_argument("--model", type=Path, default=None, help="fitted radio model (rgbw calibrate)")
    p.add_argument(
        "--window-ms",
        type=int,
        default=None,
        help=f"localization task: RSS window, ms (default {DEFAULT_WINDOW_MS})",
    )
    p.add_argument(
        "--threshold",
        type=float,
        default=None,
        help=f"localization task: true-positive distance, m (default {PAPER_THRESHOLD_M:g})",
    )
    p.add_argument(
        "--tracked",
        metavar="IDENTITY",
        choices=("temporal", "hungarian", "greedy"),
        default=None,
        help="localization task: score what rgbw-serve publishes — the method's detections "
        "through the tracker and this identity method (temporal, hungarian or greedy) — "
        "instead of the raw detections",
    )
    p.add_argument(
        "--breakdown",
        action="store_true",
        help="localization task: add recall and error by distance from the camera and by "
        "occlusion (by_range, by_visibility; see evaluation/breakdown.py)",
    )
    p.add_argument(
        "--json",
        action="store_true",
        help="print the scores as one strict JSON object on stdout (NaN as null)",
    )
    p.set_defaults(func=run)


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.3f}"
    return str(v)


def _check_args(args: argparse.Namespace) -> None:
    """Refuse bad or inapplicable flags before any work."""
    if args.task == "identity":
        from rgbw_service.track.pipeline import METHODS

        given = [n for n in _LOCALIZATION_ONLY if getattr(args, n) not in (None, False)]
        if given:
            flags = ", ".join("--" + n.replace("_", "-") for n in given)
            raise InputError(f"{flags}: not applicable to --task identity (localization task only)")
        if args.method not in METHODS:
            raise InputError(
                f"--method: expected one of {', '.join(METHODS)} for --task identity, "
                f"got {args.method!r}"
            )
        if args.model is None:
            raise InputError(
                "--model: the identity task needs a fitted radio model (rgbw calibrate)"
            )
        from rgbw_service.track.evaluate import check_detector

        check_detector(args.detector or "cascade")
        return
    info = registry.get(args.method)  # an unknown --method is refused before reading
    if args.model is not None and not info.needs_model and args.tracked is None:
        # a warning, not a refusal: one command line looped over every method stays valid
        print(
            f"rgbw eval: warning: --model: method {args.method!r} uses no radio model; "
            "the model is not used (only --tracked would use it, for identity)",
            file=sys.stderr,
        )
    if args.detector is not None:
        raise InputError("--detector: not applicable to --task localization (identity task only)")
    if args.tracked is not None and args.model is None:
        raise InputError("--model: --tracked needs a fitted radio model (rgbw calibrate)")
    if args.window_ms is not None and args.window_ms <= 0:
        raise InputError(f"--window-ms: expected a positive number of ms, got {args.window_ms}")
    if args.threshold is not None and not (math.isfinite(args.threshold) and args.threshold > 0):
        raise InputError(
            f"--threshold: expected a positive distance in metres, got {args.threshold}"
        )


def _scan(rec: Recording) -> RecordingScan:
    """Frames and left-out readings of the recording, its truth checked against the frames
    (both tasks need it); one without frames is refused."""
    scan = scan_recording(rec, truth=True)
    if scan.frames == 0:
        raise RecordingError(
            f"{rec.directory}: the recording has no frames of camera "
            f"{rec.site.camera(None).id!r} to score"
        )
    return scan


def _warn_unknown_cameras(rec: Recording, scan: RecordingScan) -> None:
    """Frames of a camera that ``site.json`` does not list are scored by no task: say so."""
    for camera, n in sorted(scan.unknown_cameras.items()):
        print(
            f"rgbw eval: warning: {rec.directory}: {n} frames of camera {camera!r}, which "
            f"{SITE} does not list (cameras: "
            f"{', '.join(c.id for c in rec.site.cameras)}): not scored "
            "(left out: unknown_camera_frames)",
            file=sys.stderr,
        )


def _warn_without_rss(rec: Recording, args: argparse.Namespace, scan: RecordingScan) -> None:
    """A method that uses W, on a recording without RSS, is scored without it: say so."""
    family = "identity" if args.task == "identity" else registry.get(args.method).family
    if scan.samples == 0 and family != "RGB only":
        print(
            f"rgbw eval: warning: {rec.directory}: the recording has no RSS samples: "
            f"{args.method} ({family}) runs without W",
            file=sys.stderr,
        )


def run(args: argparse.Namespace) -> int:
    _check_args(args)
    rec = Recording(args.recording)
    scan = _scan(rec)
    _warn_unknown_cameras(rec, scan)
    _warn_without_rss(rec, args, scan)
    if args.task == "identity":
        return _run_identity(rec, args, scan)
    if args.method == "trilateration" and len(rec.site.antennas) < MIN_ANTENNAS:
        print(
            f"rgbw eval: warning: trilateration needs ≥ {MIN_ANTENNAS} antennas, site "
            f"{rec.site.site!r} has {len(rec.site.antennas)}: it will detect nobody",
            file=sys.stderr,
        )
    if args.tracked is not None:
        from rgbw_service.serve.engine import EngineLocalizer, build_engine

        engine = build_engine(rec.site, method=args.method, model=args.model, identity=args.tracked)
        loc: Any = EngineLocalizer(engine)
        name = f"{args.method}+{args.tracked}"
    else:
        loc = registry.build(args.method, rec.site, args.model)
        name = args.method
    threshold = PAPER_THRESHOLD_M if args.threshold is None else args.threshold
    bd = Breakdown(rec.site, threshold=threshold) if args.breakdown else None
    with Progress(scan.frames, "eval") as progress:

        def on_frame(fb: FrameBundle, det: np.ndarray, tf: TruthFrame) -> None:
            if bd is not None:
                bd.add(det, tf.people_xy())
            progress.update(1)

        res = evaluate(
            rec,
            loc,
            method=name,
            window_ms=DEFAULT_WINDOW_MS if args.window_ms is None else args.window_ms,
            threshold=threshold,
            on_frame=on_frame,
        )
    out: dict[str, Any] = res.as_dict()
    if bd is not None:
        out.update(bd.as_dict())
    out["left_out"] = dict(sorted(scan.left_out.items()))
    if args.json:
        print(jsonout.dumps(out))
    else:
        left_out = out.pop("left_out")
        for k, v in out.items():
            if isinstance(v, dict):
                print(f"{k}: " + ", ".join(f"{kk}={_fmt(vv)}" for kk, vv in v.items()))
            elif isinstance(v, list):
                print(f"{k}:")
                for row in v:
                    print("  " + ", ".join(f"{kk}={_fmt(vv)}" for kk, vv in row.items()))
            else:
                print(f"{k}: {_fmt(v)}")
        print_left_out(left_out)
    return 0


def _run_identity(rec: Recording, args: argparse.Namespace, scan: RecordingScan) -> int:
    from rgbw_service.track.evaluate import identity_summary, is_noisy_truth, run_recording

    detector = args.detector or "cascade"
    # a localizer runs over every frame first, then the tracker and the identity method
    passes = 1 if is_noisy_truth(detector) else 2
    with Progress(passes * scan.frames, "eval") as progress:
        run_ = run_recording(
            rec,
            model=args.model,
            detector=detector,
            methods=(args.method,),
            progress=lambda: progress.update(1),
        )
    out = identity_summary(run_, args.method)
    left_out = dict(sorted(scan.left_out.items()))
    if args.json:
        print(jsonout.dumps({**out, "left_out": left_out}))
    else:
        for k, v in out.items():
            print(f"{k}: {_fmt(v)}")
        print_left_out(left_out)
    return 0
