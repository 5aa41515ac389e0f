"""``rgbw demo`` (``make demo``): the whole product live on the embedded default site."""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
import tempfile
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from rgbw_service import jsonout
from rgbw_service.errors import InputError


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "demo",
        help="simulate a crowded site and run the live service on it over in-process Zenoh",
    )
    p.add_argument("--people", type=int, default=10, help="people in the scene (default 10)")
    p.add_argument(
        "--seconds", type=float, default=20.0, help="length of the live scene, s (default 20)"
    )
    p.add_argument(
        "--seed", type=int, default=7, help="scene seed (default 7; the calibration uses another)"
    )
    p.add_argument(
        "--method",
        default="cascade",
        help="localization method (default cascade, as rgbw-serve; ring-only is the lightest: "
        "the demo runs the replay, the service and the console in one process)",
    )
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        default=Path("out/demo"),
        help="write the pictures here (default out/demo)",
    )
    p.add_argument(
        "--json",
        action="store_true",
        help="print the final figures as one strict JSON object on stdout (NaN as null); "
        "the steps and the live view go to stderr",
    )
    p.set_defaults(func=run)


def _f(v: float) -> str:
    return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.1%}"


def check_args(args: argparse.Namespace) -> None:
    """Refuse bad flags before the demo simulates anything."""
    from rgbw_service.methods import registry
    from rgbw_service.sim import SimConfig

    try:
        SimConfig(people=args.people, seconds=args.seconds, seed=args.seed)
    except ValidationError as exc:
        err = exc.errors(include_url=False)[0]
        flag = "--" + str(err["loc"][0]) if err["loc"] else "--people"
        msg = err["msg"].removeprefix("Value error, ")
        raise InputError(f"{flag}: {msg[0].lower() + msg[1:]} (got {err.get('input')!r})") from None
    registry.get(args.method)
    if args.output.exists() and not args.output.is_dir():
        raise InputError(f"--output {args.output}: not a directory (the pictures go there)")


def plotting_available() -> bool:
    """Whether matplotlib (the ``plot`` extra) is installed: the demo's pictures need it."""
    import importlib.util

    return importlib.util.find_spec("matplotlib") is not None


def run(args: argparse.Namespace) -> int:
    from rgbw_service.demo.live import run_demo

    check_args(args)
    pictures = plotting_available()
    if not pictures:  # said before the work, not found after it
        print(
            "rgbw demo: warning: matplotlib is not installed (pip install 'rgbw[plot]'): the "
            f"figures are printed, no pictures are written to {args.output}",
            file=sys.stderr,
        )
    # with --json, stdout carries the JSON alone: the demo's steps and live view go to stderr
    console = contextlib.redirect_stdout(sys.stderr) if args.json else contextlib.nullcontext()
    with tempfile.TemporaryDirectory(prefix="rgbw-demo-") as tmp, console:
        res = run_demo(
            Path(tmp),
            people=args.people,
            seconds=args.seconds,
            seed=args.seed,
            method=args.method,
            out=args.output,
            pictures=pictures,
        )
    if args.json:
        print(jsonout.dumps(res))
        return 0
    live, off = res["live"], res["offline"]
    print()
    print(f"method {res['method']} on {args.people} people, {args.seconds:g} s (seed {args.seed})")
    print(
        f"  live over Zenoh: recall {_f(live['recall'])}, precision {_f(live['precision'])}, "
        f"{live['frames']} frames, latency p50 {live['latency_ms']['p50']:.1f} ms / p99 "
        f"{live['latency_ms']['p99']:.1f} ms, skipped {live['frames_skipped']}"
    )
    raw = res["offline_detections"]
    print(
        f"  offline, same engine (rgbw eval --tracked temporal): recall {_f(off['recall'])}, "
        f"precision {_f(off['precision'])}, mean error {off['mean_error_m']:.2f} m"
    )
    print(
        f"  offline, raw detections (rgbw eval): recall {_f(raw['recall'])}, "
        f"precision {_f(raw['precision'])}, mean error {raw['mean_error_m']:.2f} m"
    )
    for p in res["pictures"]:
        print(f"  wrote {p}")
    return 0
