#!/usr/bin/env python3
"""A location-based-service consumer of rgbw-serve, in plain zenoh + msgpack.

It needs nothing from rgbw: `pip install eclipse-zenoh msgpack`, then

    python lbs_consumer.py --site lab --connect tcp/127.0.0.1:7447 [--seconds 10] [--radio]

It asks for the current state first (late joiner), then prints every occupancy update and
every identity update as they arrive, one line each (flushed, so a pipe or a log file gets
them at once), until --seconds have passed or Ctrl-C. With --radio it also prints each
phone's own W-only position (rgbw/<site>/radio/<device>: one per RSS sample, so many lines
where many phones are heard).

Zenoh runs subscriber callbacks in its own threads, several at once: here they only hand the
payload to a queue, and the main thread decodes and prints. Printing from the callbacks
themselves would block Zenoh while stdout is slow, and two threads printing at once can
garble the output.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import queue
import time
from typing import Any

import msgpack
import zenoh


def occupancy_line(occ: dict[str, Any]) -> str:
    lag = occ["published"] - occ["t"]
    people = ", ".join(
        f"({p['x']:.1f}, {p['y']:.1f})" + "".join(f" {d}" for d in _devices(p))
        for p in occ["people"]
    )
    return f"t={occ['t']} +{lag} ms: {len(occ['people'])} people {people}"


def _devices(p: dict[str, Any]) -> list[str]:
    """Every device of a person (a phone and a watch); older daemons send only ``device``."""
    if "devices" in p:
        return [d["device"] for d in p["devices"]]
    return [p["device"]] if p["device"] else []


def identity_line(m: dict[str, Any]) -> str:
    return (
        f"{m['device']}: ({m['x']:.2f}, {m['y']:.2f}) ±{m['error_m']:.1f} m, "
        f"track {m['track']}, confidence {m['confidence']:.2f}"
    )


def radio_line(m: dict[str, Any]) -> str:
    return (
        f"{m['device']} by its rings: ({m['x']:.2f}, {m['y']:.2f}) ±{m['error_m']:.1f} m, "
        f"{m['rings']} rings"
    )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--site", default="lab")
    ap.add_argument("--connect", action="append", default=[])
    ap.add_argument("--seconds", type=float, default=None, help="stop after this long")
    ap.add_argument("--radio", action="store_true", help="also print the phones' W-only positions")
    args = ap.parse_args()

    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("peer"))
    conf.insert_json5("scouting/multicast/enabled", "false")
    if args.connect:
        conf.insert_json5("connect/endpoints", json.dumps(args.connect))

    with zenoh.open(conf) as session:
        # 1. Late joiner: the last occupancy and every device's last position.
        for reply in session.get(f"rgbw/{args.site}/state/occupancy", timeout=2.0):
            if reply.ok is not None:
                occ = msgpack.unpackb(reply.ok.payload.to_bytes(), raw=False)
                print(f"state: {len(occ['people'])} people at t={occ['t']}", flush=True)
            elif reply.err is not None:  # before the first frame: "no occupancy published yet"
                print(f"state: {reply.err.payload.to_bytes().decode(errors='replace')}", flush=True)
        for reply in session.get(f"rgbw/{args.site}/state/identity/*", timeout=2.0):
            if reply.ok is not None:
                ident = msgpack.unpackb(reply.ok.payload.to_bytes(), raw=False)
                print(
                    f"state: {ident['device']} at ({ident['x']:.2f}, {ident['y']:.2f})", flush=True
                )

        # 2. Live updates. The callbacks run in Zenoh's threads: they only queue the bytes.
        inbox: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
        subs = [
            session.declare_subscriber(
                f"rgbw/{args.site}/occupancy",
                lambda s: inbox.put(("occupancy", s.payload.to_bytes())),
            ),
            session.declare_subscriber(
                f"rgbw/{args.site}/identity/*",
                lambda s: inbox.put(("identity", s.payload.to_bytes())),
            ),
        ]
        if args.radio:
            subs.append(
                session.declare_subscriber(
                    f"rgbw/{args.site}/radio/*",
                    lambda s: inbox.put(("radio", s.payload.to_bytes())),
                )
            )
        lines = {"occupancy": occupancy_line, "identity": identity_line, "radio": radio_line}
        end = None if args.seconds is None else time.monotonic() + args.seconds
        with contextlib.suppress(KeyboardInterrupt):
            while end is None or time.monotonic() < end:
                left = 0.5 if end is None else min(0.5, max(end - time.monotonic(), 0.0))
                try:
                    kind, data = inbox.get(timeout=left)
                except queue.Empty:
                    continue
                m = msgpack.unpackb(data, raw=False)
                print(lines[kind](m), flush=True)
        for s in subs:
            s.undeclare()
        time.sleep(0.05)


if __name__ == "__main__":
    main()
