"""The ``rgbw`` command line. Each sub-command lives in its own module of this package.

A command module defines ``register(subparsers) -> None`` which adds one parser and sets
``func`` (a callable taking the parsed namespace and returning the exit code). Add the module
to ``COMMANDS`` below; nothing is listed that does not work.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
from collections.abc import Sequence

from rgbw_service.errors import RgbwError, error_lines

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
    parser.add_argument(
        "-v", "--verbose", action="count", default=0, help="more logging (-vv: debug)"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        module = importlib.import_module(name)
        # Commands that group plugins (experiment, bench) are listed only once one exists.
        if getattr(module, "available", lambda: True)():
            module.register(sub)
    _add_verbose_after(parser)
    return parser


def _add_verbose_after(parser: argparse.ArgumentParser) -> None:
    """``-v`` also after the command (``rgbw eval REC -v`` as ``rgbw -v eval REC``): added to
    every command's own parser (the innermost: ``rgbw site init``, ``rgbw bench rings``). Its
    count is kept apart (``verbose_after``) and added to the count before the command. Each
    innermost parser also records its name (``command_prog``), which prefixes its errors."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in dict.fromkeys(action.choices.values()):  # aliases share a parser
                _add_verbose_after(child)
            return
    parser.set_defaults(command_prog=parser.prog)
    if "-v" not in parser._option_string_actions:
        parser.add_argument(
            "-v",
            "--verbose",
            dest="verbose_after",
            action="count",
            default=0,
            help="more logging (-vv: debug), as rgbw -v",
        )


def verbosity(args: argparse.Namespace) -> int:
    """How many ``-v`` were given, before and after the command."""
    return int(args.verbose) + int(getattr(args, "verbose_after", 0))


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.WARNING - 10 * min(verbosity(args), 2),
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    prog = getattr(args, "command_prog", f"rgbw {args.command}")  # e.g. "rgbw site init"
    try:
        code: int = args.func(args)
        sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's exit
    except RgbwError as exc:
        print(*error_lines(prog, exc), sep="\n", file=sys.stderr)
        return 2
    except BrokenPipeError:
        return broken_pipe()
    except OSError as exc:
        # Last resort for the user's environment (a file that vanished, a full disk, no
        # permission): commands check what they can before the work; -vv shows the traceback.
        logging.getLogger(__name__).debug("OSError", exc_info=True)
        where = f"{exc.filename}: " if exc.filename is not None else ""
        print(f"{prog}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return _interrupted(prog)
    except SystemError as exc:
        # Ctrl-C while compiled code (Numba) calls back into Python reaches us as a SystemError
        # whose cause is the KeyboardInterrupt
        if not _from_interrupt(exc):
            raise
        return _interrupted(prog)
    return code


def broken_pipe() -> int:
    """The reader of stdout went away (``rgbw eval … --json | head``): end quietly, as a
    command killed by SIGPIPE would (exit 141), not with an error. stdout is pointed at
    /dev/null first, so that flushing it at exit raises nothing more."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    return 141


def _interrupted(prog: str) -> int:
    print(f"{prog}: interrupted", file=sys.stderr)
    return 130


def _from_interrupt(exc: BaseException) -> bool:
    """Whether ``exc`` was raised because of a KeyboardInterrupt (its cause or context)."""
    seen: set[int] = set()
    cur: BaseException | None = exc
    while cur is not None and id(cur) not in seen:
        if isinstance(cur, KeyboardInterrupt):
            return True
        seen.add(id(cur))
        cur = cur.__cause__ or cur.__context__
    return False


if __name__ == "__main__":
    sys.exit(main())
