#!/usr/bin/env python3
"""A location-based-service consumer of rgbw-serve, in plain zenoh + msgpack.

It needs nothing from rgbw: `pip install eclipse-zenoh msgpack`, then

    python lbs_consumer.py --site lab --connect tcp/127.0.0.1:7447 [--seconds 10]

It asks for the current state first (late joiner), then prints every occupancy update and
every identity update as they arrive.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import threading
import time

import msgpack
import zenoh


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--site", default="lab")
    ap.add_argument("--connect", action="append", default=[])
    ap.add_argument("--seconds", type=float, default=None, help="stop after this long")
    args = ap.parse_args()

    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("peer"))
    conf.insert_json5("scouting/multicast/enabled", "false")
    if args.connect:
        conf.insert_json5("connect/endpoints", json.dumps(args.connect))

    done = threading.Event()
    with zenoh.open(conf) as session:
        # 1. Late joiner: the last occupancy and every device's last position.
        for reply in session.get(f"rgbw/{args.site}/state/occupancy", timeout=2.0):
            if reply.ok is not None:
                occ = msgpack.unpackb(reply.ok.payload.to_bytes(), raw=False)
                print(f"state: {len(occ['people'])} people at t={occ['t']}")
        for reply in session.get(f"rgbw/{args.site}/state/identity/*", timeout=2.0):
            if reply.ok is not None:
                ident = msgpack.unpackb(reply.ok.payload.to_bytes(), raw=False)
                print(f"state: {ident['device']} at ({ident['x']:.2f}, {ident['y']:.2f})")

        # 2. Live updates. Callbacks must not block: print and return.
        def on_occupancy(sample: zenoh.Sample) -> None:
            occ = msgpack.unpackb(sample.payload.to_bytes(), raw=False)
            lag = occ["published"] - occ["t"]
            people = ", ".join(
                f"({p['x']:.1f}, {p['y']:.1f})" + (f" {p['device']}" if p["device"] else "")
                for p in occ["people"]
            )
            print(f"t={occ['t']} +{lag} ms: {len(occ['people'])} people {people}")

        def on_identity(sample: zenoh.Sample) -> None:
            m = msgpack.unpackb(sample.payload.to_bytes(), raw=False)
            print(
                f"{m['device']}: ({m['x']:.2f}, {m['y']:.2f}) ±{m['error_m']:.1f} m, "
                f"track {m['track']}, confidence {m['confidence']:.2f}"
            )

        subs = [
            session.declare_subscriber(f"rgbw/{args.site}/occupancy", on_occupancy),
            session.declare_subscriber(f"rgbw/{args.site}/identity/*", on_identity),
        ]
        with contextlib.suppress(KeyboardInterrupt):
            done.wait(args.seconds)
        for s in subs:
            s.undeclare()
        time.sleep(0.05)


if __name__ == "__main__":
    main()
