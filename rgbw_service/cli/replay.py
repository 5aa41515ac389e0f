"""``rgbw replay RECORDING [--speed X] [--loop] [--retime] [--outputs]``: a simulated site on
the bus.

The whole recording is read once before the session opens (:func:`check_recording`): a
malformed record stops the command before anything is published. Only the recording's inputs
are published unless ``--outputs``. Before the first record, the
command waits (``--wait-subscribers``, default 5 s) until Zenoh knows a subscriber of the first
record's key, then :data:`SETTLE_S` more: Zenoh reports *whether* a subscriber matches, not how
many, and on a peer mesh the other subscribers (found by gossip) declare themselves a few
milliseconds later; without the wait the first records reach no one or only some.
"""

from __future__ import annotations

import argparse
import math
import sys
import threading
import time
from pathlib import Path
from typing import Any

import zenoh

from rgbw_service.cli.signals import stop_on_signals
from rgbw_service.errors import InputError
from rgbw_service.recording.reader import Recording
from rgbw_service.serve.replay import ReplayStats, first_record, replay, retime_offset
from rgbw_service.transport._compat import is_matching, undeclare
from rgbw_service.transport.publisher import ZenohPublisher
from rgbw_service.transport.zenoh_config import (
    add_zenoh_arguments,
    build_config,
    open_session,
    settings_from_args,
)

DEFAULT_WAIT_SUBSCRIBERS_S = 5.0
SETTLE_S = 0.5
"""After the first subscriber is known, how long the rest of a peer mesh gets to declare its
subscribers before the first record is published, s."""


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "replay", help="publish a recording onto Zenoh with its original timing"
    )
    p.add_argument("recording", type=Path, help="recording directory (rgbw.recording/1)")
    p.add_argument(
        "--speed", type=float, default=1.0, help="time factor (2 = twice as fast; default 1)"
    )
    p.add_argument("--loop", action="store_true", help="start again at the end, times shifted")
    p.add_argument(
        "--retime", action="store_true", help="shift all times so the first record is now"
    )
    p.add_argument(
        "--outputs",
        action="store_true",
        help="also publish the occupancy and identity outputs a recording made with "
        "`rgbw record --outputs` holds (default: inputs only)",
    )
    p.add_argument(
        "--wait-subscribers",
        type=float,
        default=DEFAULT_WAIT_SUBSCRIBERS_S,
        metavar="S",
        help="before the first record, wait at most S seconds for a subscriber, then "
        f"{SETTLE_S:g} s for the rest of the mesh (0: publish at once; "
        f"default {DEFAULT_WAIT_SUBSCRIBERS_S:g})",
    )
    add_zenoh_arguments(p)
    p.set_defaults(func=run)


def check_arguments(args: argparse.Namespace) -> None:
    """Refuse bad flag values before anything is opened (InputError naming the flag)."""
    if not args.speed > 0:
        raise InputError(f"--speed: expected a positive factor, got {args.speed:g}")
    wait = args.wait_subscribers
    if not (math.isfinite(wait) and wait >= 0):
        raise InputError(f"--wait-subscribers: expected 0 or more seconds, got {wait:g}")


def wait_for_subscribers(
    session: zenoh.Session, key: str, timeout_s: float, stop: threading.Event
) -> bool:
    """Wait until ``session`` knows a subscriber matching ``key`` (at most ``timeout_s``), then
    :data:`SETTLE_S` more; False when none came (or ``stop`` was set)."""
    probe = session.declare_publisher(key)
    try:
        deadline = time.monotonic() + timeout_s
        while not is_matching(probe):
            if stop.is_set() or time.monotonic() >= deadline:
                return False
            stop.wait(0.01)
    finally:
        undeclare(probe)
    stop.wait(SETTLE_S)
    return not stop.is_set()


def check_recording(rec: Recording) -> None:
    """Read the whole stream once before anything is published: a malformed record (or a
    truncated tail) raises RecordingError naming it now, not after a long replay, and no
    payload other readers would refuse reaches the bus."""
    for _ in rec.messages():
        pass


def run(args: argparse.Namespace) -> int:
    check_arguments(args)
    rec = Recording(args.recording)
    check_recording(rec)
    # Ctrl-C or SIGTERM ends the replay at once (also in a long gap between two records: the
    # schedule waits on ``stop``) and it still prints its summary
    stop = threading.Event()
    conf = build_config(settings_from_args(args))
    first = first_record(rec, outputs=args.outputs)
    with (
        stop_on_signals(stop),
        open_session(conf) as session,
        ZenohPublisher(session) as pub,
    ):
        if first is not None and args.wait_subscribers > 0:
            found = wait_for_subscribers(session, first[0], args.wait_subscribers, stop)
            if not found and not stop.is_set():
                print(
                    f"rgbw replay: warning: no subscriber of {first[0]} after "
                    f"{args.wait_subscribers:g} s (--wait-subscribers); publishing anyway",
                    file=sys.stderr,
                )
        offset = retime_offset(rec, outputs=args.outputs) if args.retime else 0
        stats = (
            ReplayStats()  # interrupted while waiting
            if stop.is_set()
            else replay(
                rec,
                pub,
                speed=args.speed,
                loop=args.loop,
                offset_ms=offset,
                outputs=args.outputs,
                sleep=stop.wait,
                should_stop=stop.is_set,
            )
        )
    skipped = (
        f"; skipped {stats.skipped_outputs} recorded output records (--outputs publishes them)"
        if stats.skipped_outputs
        else ""
    )
    print(
        f"published {stats.published} records in {stats.passes} pass(es); "
        f"worst lag behind schedule {stats.late_ms_max:.1f} ms{skipped}"
    )
    return 0
