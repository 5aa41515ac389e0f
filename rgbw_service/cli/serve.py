"""``rgbw-serve`` (also ``rgbw serve``): the live daemon on Zenoh."""

from __future__ import annotations

import argparse
import dataclasses
import gc
import logging
import math
import os
import socket
import sys
import tempfile
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rgbw_service.cli.signals import stop_on_signals
from rgbw_service.errors import InputError, RgbwError, SiteError, error_lines
from rgbw_service.methods import registry
from rgbw_service.serve.engine import (
    LocalizerEngine,
    TrackingEngine,
    build_engine,
    model_swapper,
    warm_up,
)
from rgbw_service.serve.node import ROLE, ServeNode
from rgbw_service.serve.selfcal import SelfCalibration
from rgbw_service.serve.service import DEFAULT_IDENTITY_TTL_MS, Service
from rgbw_service.site.capacity import grid_warning
from rgbw_service.site.model import Site, load_site
from rgbw_service.stream.frames import DEFAULT_WINDOW_MS
from rgbw_service.stream.fuser import DEFAULT_SKEW_MS, DEFAULT_WAIT_MS
from rgbw_service.transport.presence import live_idents
from rgbw_service.transport.publisher import ZenohPublisher
from rgbw_service.transport.zenoh_config import (
    add_zenoh_arguments,
    build_config,
    open_session,
    settings_from_args,
)

if TYPE_CHECKING:
    from rgbw_service.track.pipeline import TrackerConfig

log = logging.getLogger("rgbw.serve")

DEFAULT_METHOD = "cascade"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--site", type=Path, required=True, help="site file (or a recording dir)")
    p.add_argument("--model", type=Path, default=None, help="fitted radio model (rgbw calibrate)")
    p.add_argument(
        "--method", default=DEFAULT_METHOD, help=f"localization method (default {DEFAULT_METHOD})"
    )
    p.add_argument(
        "--identity",
        choices=("temporal", "hungarian", "greedy", "none"),
        default=None,
        help="device identity method on top of tracking (default temporal with --model, none "
        "without; none: detections only)",
    )
    p.add_argument(
        "--isolated-first",
        action="store_true",
        help="the tracker serves the confirmed tracks with no confirmed neighbour within its "
        "gate before the others (fewer tracks per person on a sparse site; docs/tracking.md)",
    )
    p.add_argument(
        "--no-self-calibration",
        dest="self_calibration",
        action="store_false",
        help="do not refit the radio model live from single-person moments",
    )
    p.add_argument(
        "--state-dir",
        type=Path,
        default=None,
        help="where self-calibrated models are saved (default: a temporary directory)",
    )
    p.add_argument("--camera", default=None, help="camera id (default: the site's first)")
    p.add_argument("--window-ms", type=int, default=DEFAULT_WINDOW_MS, help="RSS window, ms")
    p.add_argument(
        "--wait-ms", type=int, default=DEFAULT_WAIT_MS, help="how long a frame waits for RSS, ms"
    )
    p.add_argument(
        "--fixed-wait",
        dest="adaptive_wait",
        action="store_false",
        help="every frame waits --wait-ms (default: only as long as measured RSS delays need, "
        "at most --wait-ms)",
    )
    p.add_argument(
        "--skew-ms",
        type=int,
        default=DEFAULT_SKEW_MS,
        help="clocks (phones vs camera, or a camera's own steps) further apart than this are "
        f"clock faults: samples dropped and counted, time restarted (default {DEFAULT_SKEW_MS})",
    )
    p.add_argument(
        "--identity-ttl-s",
        type=float,
        default=DEFAULT_IDENTITY_TTL_MS / 1000,
        help="the state/identity queryable keeps a device this long after its last update, s "
        f"(default {DEFAULT_IDENTITY_TTL_MS // 1000})",
    )
    p.add_argument(
        "--no-radio",
        dest="radio",
        action="store_false",
        help="do not publish the phones' W-only positions (rgbw/<site>/radio/<device>, one per "
        "RSS sample)",
    )
    p.add_argument("--id", dest="ident", default=None, help="daemon id (default: host-pid)")
    p.add_argument(
        "--no-warm-up",
        dest="warm_up",
        action="store_false",
        help="do not run a throwaway engine on synthetic frames before announcing the daemon "
        "(the first real frames then pay for loading the compiled kernels)",
    )
    add_zenoh_arguments(p)


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "serve", help="run the live service on Zenoh (same as rgbw-serve)"
    )
    add_arguments(p)
    p.set_defaults(func=run)


def check_arguments(args: argparse.Namespace) -> Site:
    """Refuse bad flag values before a session is opened (InputError naming the flag); return
    the site."""
    if args.window_ms <= 0:
        raise InputError(f"--window-ms: expected a positive number of ms, got {args.window_ms}")
    if args.wait_ms < 0:
        raise InputError(f"--wait-ms: expected 0 or more ms, got {args.wait_ms}")
    if args.skew_ms <= 0:
        raise InputError(f"--skew-ms: expected a positive number of ms, got {args.skew_ms}")
    ttl = args.identity_ttl_s
    if not (math.isfinite(ttl) and round(1000 * ttl) > 0):
        raise InputError(
            f"--identity-ttl-s: expected a positive time, got {args.identity_ttl_s:g} s"
        )
    if args.identity not in (None, "none") and args.model is None:
        raise InputError(
            f"--identity {args.identity}: needs --model (tracking and identity read the phones "
            "through the radio model); without it rgbw-serve only localizes"
        )
    if args.identity is None:  # the default: identity wherever a model makes it possible
        args.identity = "temporal" if args.model is not None else "none"
    if getattr(args, "isolated_first", False) and args.identity == "none":
        raise InputError(
            "--isolated-first: a tracker option, and rgbw-serve tracks only with --model and "
            "an --identity other than none"
        )
    if args.state_dir is not None and not (
        args.self_calibration and args.model is not None and args.identity != "none"
    ):
        raise InputError(
            "--state-dir: only with self-calibration, which needs --model and an --identity "
            "other than none, and is off with --no-self-calibration"
        )
    site = load_site(args.site)
    try:
        site.camera(args.camera)
    except SiteError as exc:
        raise InputError(f"--camera: {exc}") from None
    info = registry.get(args.method)  # an unknown method is refused before anything starts
    if info.needs_model and args.model is None:
        raise InputError(
            f"--model: method {args.method!r} needs a fitted radio model (rgbw calibrate)"
        )
    if args.model is not None and not args.model.is_file():
        raise InputError(f"--model {args.model}: no such file (a model from rgbw calibrate)")
    slow = grid_warning(site) if info.family != "W only" else None
    if slow is not None:  # a grid too fine for the method to keep up: said once, at start
        log.warning("--method %s: %s", args.method, slow)
    return site


def tracking_of(args: argparse.Namespace) -> TrackerConfig:
    """The tracker's parameters the flags ask for: ``LOCALIZER_TRACKING``, with
    ``isolated_first`` from ``--isolated-first``."""
    from rgbw_service.track.pipeline import LOCALIZER_TRACKING

    return dataclasses.replace(
        LOCALIZER_TRACKING, isolated_first=bool(getattr(args, "isolated_first", False))
    )


def build_service(args: argparse.Namespace, publisher: Any) -> Service:
    site = check_arguments(args)
    identity = None if args.identity == "none" else args.identity
    tracking = tracking_of(args)

    def engine_of() -> LocalizerEngine | TrackingEngine:
        return build_engine(
            site, method=args.method, model=args.model, identity=identity, tracking=tracking
        )

    engine = engine_of()
    if getattr(args, "warm_up", True):
        spent = warm_up(
            engine_of,
            site,
            camera=args.camera,
        )
        log.info("warm-up on synthetic frames: %.2f s", spent)
    selfcal = None
    if args.self_calibration and isinstance(engine, TrackingEngine):
        state = args.state_dir or Path(tempfile.mkdtemp(prefix="rgbw-serve-"))
        selfcal = SelfCalibration(
            site, model_swapper(site, engine, method=args.method, directory=state)
        )
    return Service(
        site,
        engine,
        publisher,
        camera=args.camera,
        window_ms=args.window_ms,
        wait_ms=args.wait_ms,
        adaptive_wait=args.adaptive_wait,
        skew_ms=args.skew_ms,
        selfcal=selfcal,
        identity_ttl_ms=round(1000 * args.identity_ttl_s),
        radio=getattr(args, "radio", True),
    )


def warn_of_other_daemons(session: Any, site: str, ident: str) -> list[str]:
    """Warn when another ``rgbw-serve`` of ``site`` is alive: both publish the site's
    occupancy and identity keys, and a consumer cannot tell their outputs apart (a site has
    one daemon; ``docs/serve.md``). Returns the other daemons' ids."""
    others = [i for i in live_idents(session, site, ROLE) if i != ident]
    if others:
        log.warning(
            "rgbw-serve %s: another rgbw-serve of site %r is alive (%s; one that died without "
            "closing its session stays listed for some seconds): both would publish "
            "rgbw/%s/occupancy and rgbw/%s/identity/*, which consumers cannot tell apart; run "
            "one daemon per site",
            ident,
            site,
            ", ".join(others),
            site,
            site,
        )
    return others


def run(args: argparse.Namespace, stop: threading.Event | None = None) -> int:
    check_arguments(args)
    conf = build_config(settings_from_args(args))
    ident = args.ident or f"{socket.gethostname().split('.')[0]}-{os.getpid()}"
    stop = stop or threading.Event()
    with stop_on_signals(stop), open_session(conf) as session:
        publisher = ZenohPublisher(session)
        service = build_service(args, publisher)
        warn_of_other_daemons(session, service.site.site, ident)
        with ServeNode(session, service, ident=ident):
            # what start-up built (modules, model, site) lives as long as the daemon: kept out
            # of the garbage collector's full passes, which then only walk per-frame objects
            gc.collect()
            gc.freeze()
            service.start()
            log.warning(
                "rgbw-serve %s: site %s, camera %s, method %s, identity %s, self-calibration %s",
                ident,
                service.site.site,
                service.camera.id,
                args.method,
                args.identity,
                "on" if service.selfcal is not None else "off",
            )
            try:
                stop.wait()
            finally:
                service.stop()
                publisher.close()
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The parser of the ``rgbw-serve`` console script (its usage is in ``docs/serve.md``)."""
    p = argparse.ArgumentParser(prog="rgbw-serve", description="The rgbw live service on Zenoh.")
    add_arguments(p)
    p.add_argument("-v", "--verbose", action="count", default=0)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``rgbw-serve`` console script."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.WARNING - 10 * min(args.verbose, 2),
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    try:
        return run(args)
    except RgbwError as exc:
        print(*error_lines("rgbw-serve", exc), sep="\n", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
