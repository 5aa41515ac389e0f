"""The ``rgbw`` command line. Each sub-command lives in its own module of this package.

A command module defines ``register(subparsers) -> None`` which adds one parser and sets
``func`` (a callable taking the parsed namespace and returning the exit code). Add the module
to ``COMMANDS`` below; nothing is listed that does not work.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

from rgbw_service.errors import RgbwError

# Order is the order of `rgbw --help`.
COMMANDS: tuple[str, ...] = (
    "rgbw_service.cli.demo",
    "rgbw_service.cli.simulate",
    "rgbw_service.cli.calibrate",
    "rgbw_service.cli.eval",
    "rgbw_service.cli.serve",
    "rgbw_service.cli.replay",
    "rgbw_service.cli.record",
    "rgbw_service.cli.router",
    "rgbw_service.cli.camera",
    "rgbw_service.cli.experiment",
    "rgbw_service.cli.bench",
    "rgbw_service.cli.site",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rgbw",
        description="RGB-W: locate and track people from one RGB camera and their phones' RSS.",
    )
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more logging")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        module = importlib.import_module(name)
        # Commands that group plugins (experiment, bench) are listed only once one exists.
        if getattr(module, "available", lambda: True)():
            module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.WARNING - 10 * min(args.verbose, 2),
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        code: int = args.func(args)
    except RgbwError as exc:
        print(f"rgbw {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        # Last resort for the user's environment (a file that vanished, a full disk, no
        # permission): commands check what they can before the work; -vv shows the traceback.
        logging.getLogger(__name__).debug("OSError", exc_info=True)
        where = f"{exc.filename}: " if exc.filename is not None else ""
        print(f"rgbw {args.command}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"rgbw {args.command}: interrupted", file=sys.stderr)
        return 130
    return code


if __name__ == "__main__":
    sys.exit(main())
