"""``rgbw eval RECORDING --method NAME [--model MODEL] [--json]``: score a method."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from rgbw_service.errors import InputError
from rgbw_service.evaluation.breakdown import Breakdown
from rgbw_service.evaluation.runner import evaluate
from rgbw_service.methods import registry
from rgbw_service.recording.reader import Recording
from rgbw_service.stream.frames import DEFAULT_WINDOW_MS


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
        default="cascade",
        help="identity task: localization method giving the detections (or noisy-truth)",
    )
    p.add_argument("--model", type=Path, default=None, help="fitted radio model (rgbw calibrate)")
    p.add_argument("--window-ms", type=int, default=DEFAULT_WINDOW_MS, help="RSS window, ms")
    p.add_argument("--threshold", type=float, default=1.0, help="true-positive distance, m")
    p.add_argument(
        "--tracked",
        metavar="IDENTITY",
        choices=("temporal", "hungarian", "greedy"),
        default=None,
        help="localization task: score what rgbw-serve publishes — the method's detections "
        "through the tracker and this identity method — instead of the raw detections",
    )
    p.add_argument(
        "--breakdown",
        action="store_true",
        help="localization task: add recall and error by distance from the camera and by "
        "occlusion (by_range, by_visibility; see evaluation/breakdown.py)",
    )
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=run)


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.3f}"
    return str(v)


def _json_safe(v: Any) -> Any:
    """NaN (a score with nothing to count) becomes null: strict JSON has no NaN."""
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _json_safe(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_json_safe(x) for x in v]
    return v


def run(args: argparse.Namespace) -> int:
    rec = Recording(args.recording)
    if args.task == "identity":
        return _run_identity(rec, args)
    if args.tracked is not None:
        from rgbw_service.serve.engine import EngineLocalizer, build_engine

        if args.model is None:
            raise InputError("--model: --tracked needs a fitted radio model (rgbw calibrate)")
        engine = build_engine(rec.site, method=args.method, model=args.model, identity=args.tracked)
        loc: Any = EngineLocalizer(engine)
        name = f"{args.method}+{args.tracked}"
    else:
        loc = registry.build(args.method, rec.site, args.model)
        name = args.method
    bd = Breakdown(rec.site, threshold=args.threshold) if args.breakdown else None
    res = evaluate(
        rec,
        loc,
        method=name,
        window_ms=args.window_ms,
        threshold=args.threshold,
        on_frame=None if bd is None else (lambda fb, det, tf: bd.add(det, tf.people_xy())),
    )
    out: dict[str, Any] = res.as_dict()
    if bd is not None:
        out.update(bd.as_dict())
    if args.json:
        print(json.dumps(_json_safe(out)))
    else:
        for k, v in out.items():
            if isinstance(v, dict):
                print(f"{k}: " + ", ".join(f"{kk}={_fmt(vv)}" for kk, vv in v.items()))
            elif isinstance(v, list):
                print(f"{k}:")
                for row in v:
                    print("  " + ", ".join(f"{kk}={_fmt(vv)}" for kk, vv in row.items()))
            else:
                print(f"{k}: {_fmt(v)}")
    return 0


def _run_identity(rec: Recording, args: argparse.Namespace) -> int:
    from rgbw_service.track.evaluate import identity_summary, run_recording
    from rgbw_service.track.pipeline import METHODS

    if args.method not in METHODS:
        raise InputError(f"--method: expected one of {', '.join(METHODS)} for --task identity")
    if args.model is None:
        raise InputError("--model: the identity task needs a fitted radio model (rgbw calibrate)")
    run_ = run_recording(rec, model=args.model, detector=args.detector, methods=(args.method,))
    out = identity_summary(run_, args.method)
    if args.json:
        print(json.dumps(_json_safe(out)))
    else:
        for k, v in out.items():
            print(f"{k}: {_fmt(v)}")
    return 0
