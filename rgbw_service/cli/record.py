"""``rgbw record --site SITE -o DIR [--outputs] [--force]``: write the live inputs as a recording.

SIGINT or SIGTERM stops the recording cleanly (every record received is written). An existing
non-empty ``-o`` directory is refused unless ``--force``, which replaces a recording
there (its known files are removed once the session is open) but refuses a directory holding
anything else (:func:`~rgbw_service.recording.output.check_output`). At the end it prints
``wrote N records; late L, invalid I, future F``: the messages left out, by reason
(:mod:`rgbw_service.serve.record`). A write that fails (a full disk) stops the recording: the
summary counts the records the file keeps (whole, readable), and the command exits with an
error naming the file, the cause and the messages not written (code 2).
"""

from __future__ import annotations

import argparse
import queue
import threading
import time
from pathlib import Path
from typing import Any

from rgbw_service.cli.signals import stop_on_signals
from rgbw_service.errors import InputError
from rgbw_service.recording.output import check_output
from rgbw_service.serve.record import Recorder
from rgbw_service.site.model import load_site
from rgbw_service.transport._compat import undeclare
from rgbw_service.transport.zenoh_config import (
    add_zenoh_arguments,
    build_config,
    open_session,
    settings_from_args,
)
from rgbw_service.wire import keys


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "record", help="record a site's live inputs (and outputs) from Zenoh"
    )
    p.add_argument("--site", type=Path, required=True, help="site file")
    p.add_argument("-o", "--output", type=Path, required=True, help="recording directory")
    p.add_argument(
        "--outputs", action="store_true", help="also record occupancy, identity and radio"
    )
    p.add_argument(
        "--seconds",
        type=float,
        default=None,
        help="stop after this long, s (default: at Ctrl-C or SIGTERM)",
    )
    p.add_argument("--reorder-ms", type=int, default=2000, help="reorder buffer, ms (default 2000)")
    p.add_argument(
        "--force",
        action="store_true",
        help="replace the recording in an existing -o directory (refused if it holds other files)",
    )
    add_zenoh_arguments(p)
    p.set_defaults(func=run)


def check_arguments(args: argparse.Namespace) -> None:
    """Refuse bad flag values before anything is opened (InputError naming the flag)."""
    if args.seconds is not None and not args.seconds > 0:
        raise InputError(f"--seconds: expected a positive number of seconds, got {args.seconds:g}")
    if args.reorder_ms < 0:
        raise InputError(f"--reorder-ms: expected 0 or more ms, got {args.reorder_ms}")


def run(args: argparse.Namespace, stop: threading.Event | None = None) -> int:
    check_arguments(args)
    site = load_site(args.site)
    stale = check_output(args.output, force=args.force)  # before any session
    conf = build_config(settings_from_args(args))
    # SIGTERM too (kill, a service manager): stopping writes the reorder buffer and closes the
    # file; dying on it would lose the last records and leave a truncated tail
    stop = stop or threading.Event()
    inbox: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
    exprs = list(keys.inputs_all(site.site))
    if args.outputs:
        exprs += list(keys.outputs_all(site.site))
    # the session first: one that cannot open leaves no directory or empty recording in -o
    with stop_on_signals(stop), open_session(conf) as session:
        try:
            for path in stale:  # the old recording's files, now that recording can start
                path.unlink()
            rec = Recorder(args.output, site, reorder_ms=args.reorder_ms)
        except OSError as exc:
            raise InputError(f"-o {args.output}: cannot write the recording: {exc}") from None
        deadline = None if args.seconds is None else time.monotonic() + args.seconds
        subs = [
            session.declare_subscriber(
                e, lambda s: inbox.put((str(s.key_expr), s.payload.to_bytes()))
            )
            for e in exprs
        ]
        try:
            while rec.error is None and not stop.is_set():
                if deadline is not None and time.monotonic() >= deadline:
                    break
                try:
                    key, data = inbox.get(timeout=0.1)
                except queue.Empty:
                    continue
                rec.add(key, data)
        finally:
            for s in subs:
                undeclare(s)
            while True:
                try:
                    rec.add(*inbox.get_nowait())
                except queue.Empty:
                    break
            rec.close()  # a failed write is kept in rec.error
    c = rec.counters
    print(
        f"wrote {c['written']} records; late {c['late']}, invalid {c['invalid']}, "
        f"future {c['future']}"
    )
    failure = rec.failure()
    if failure is not None:
        raise failure
    return 0
