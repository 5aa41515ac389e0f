"""The ``phone-bridge`` command line: ``serve``, ``token add|list|remove``, ``openapi``."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Sequence
from pathlib import Path

from pydantic import ValidationError

from phone_bridge.settings import BridgeSettings
from phone_bridge.tokens import TokenStore, add_token, read_token_file, remove_token
from rgbw_service.cli.main import broken_pipe
from rgbw_service.errors import InputError, RgbwError, error_lines, format_validation_error
from rgbw_service.site import load_site
from rgbw_service.transport import add_zenoh_arguments, settings_from_args


def _limits(path: str | None) -> BridgeSettings:
    if path is None:
        return BridgeSettings()
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputError(f"--limits {path}: cannot read: {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise InputError(
            f"--limits {path}: not valid JSON: {exc.msg} at line {exc.lineno}"
        ) from None
    try:
        return BridgeSettings.model_validate(data)
    except ValidationError as exc:
        raise InputError(format_validation_error(exc, source=path)) from None


def _serve(ns: argparse.Namespace) -> int:
    from phone_bridge.server import ServeOptions, default_ident, serve

    options = ServeOptions(
        host=ns.host,
        port=ns.port,
        tls_cert=None if ns.tls_cert is None else Path(ns.tls_cert),
        tls_key=None if ns.tls_key is None else Path(ns.tls_key),
        ident=ns.id or default_ident(),
        log_level="debug" if ns.verbose else "info",
    )
    return serve(
        site=load_site(ns.site),
        tokens=TokenStore.load(Path(ns.tokens)),
        zenoh_settings=settings_from_args(ns),
        options=options,
        settings=_limits(ns.limits),
    )


def _token_add(ns: argparse.Namespace) -> int:
    secret, entry = add_token(Path(ns.tokens), name=ns.name, sites=list(ns.site))
    print(secret)
    print(
        f"token {entry.name!r} (id {entry.id}) for site(s) {', '.join(entry.sites)} stored in "
        f"{ns.tokens}; the secret above is shown only now",
        file=sys.stderr,
    )
    return 0


def _token_list(ns: argparse.Namespace) -> int:
    for t in read_token_file(Path(ns.tokens)).tokens:
        print(f"{t.id}  {t.name}  sites={','.join(t.sites)}  created={t.created}")
    return 0


def _token_remove(ns: argparse.Namespace) -> int:
    entry = remove_token(Path(ns.tokens), name=ns.name)
    print(f"removed token {entry.name!r} (id {entry.id})", file=sys.stderr)
    return 0


def _openapi(ns: argparse.Namespace) -> int:
    from phone_bridge.openapi import openapi_text

    text = openapi_text()
    if ns.out is None:
        sys.stdout.write(text)
    else:
        Path(ns.out).write_text(text, encoding="utf-8")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="phone-bridge",
        description="HTTP ingest of phones' RSS samples into rgbw's Zenoh key space.",
    )
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more logging")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    s = sub.add_parser("serve", help="run the HTTP bridge")
    s.add_argument(
        "--site", required=True, metavar="SITE", help="the site file (site id, antenna ids)"
    )
    s.add_argument("--tokens", required=True, metavar="FILE", help="the tokens file")
    s.add_argument("--host", default="127.0.0.1", help="address to listen on (default: 127.0.0.1)")
    s.add_argument("--port", type=int, default=8080, help="TCP port (default: 8080)")
    s.add_argument("--tls-cert", metavar="FILE", help="serve HTTPS with this PEM certificate")
    s.add_argument("--tls-key", metavar="FILE", help="the certificate's PEM private key")
    s.add_argument("--limits", metavar="FILE", help="JSON of limits (see docs/phone_bridge.md)")
    s.add_argument(
        "--id", help="this bridge's id in rgbw/<site>/alive/bridge/<id> (default: hostname)"
    )
    add_zenoh_arguments(s)
    s.set_defaults(func=_serve)

    t = sub.add_parser("token", help="manage bearer tokens")
    tsub = t.add_subparsers(dest="token_command", metavar="ACTION", required=True)
    a = tsub.add_parser("add", help="create a token; prints its secret once")
    a.add_argument(
        "--tokens", required=True, metavar="FILE", help="the tokens file (created if missing)"
    )
    a.add_argument("--name", required=True, help="who the token is for, e.g. ios-app")
    a.add_argument(
        "--site", required=True, action="append", help="a site it may write (repeatable)"
    )
    a.set_defaults(func=_token_add)
    ls = tsub.add_parser("list", help="list tokens (never their secrets)")
    ls.add_argument("--tokens", required=True, metavar="FILE")
    ls.set_defaults(func=_token_list)
    rm = tsub.add_parser("remove", help="revoke a token (restart the bridge to apply)")
    rm.add_argument("--tokens", required=True, metavar="FILE")
    rm.add_argument("--name", required=True)
    rm.set_defaults(func=_token_remove)

    o = sub.add_parser("openapi", help="print the OpenAPI description (JSON)")
    o.add_argument("--out", metavar="FILE", help="write it here instead of stdout")
    o.set_defaults(func=_openapi)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    ns = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.WARNING - 10 * min(ns.verbose + 1, 2),
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    if not getattr(ns, "func", None):
        parser.print_help()
        return 2
    try:
        code: int = ns.func(ns)
        sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's exit
    except RgbwError as exc:
        print(*error_lines(f"phone-bridge {ns.command}", exc), sep="\n", file=sys.stderr)
        return 2
    except BrokenPipeError:
        return broken_pipe()
    except KeyboardInterrupt:
        return 130
    return code


if __name__ == "__main__":
    sys.exit(main())
