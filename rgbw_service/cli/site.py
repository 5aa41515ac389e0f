"""``rgbw site init | calibrate-camera | show``: set up a site file (``docs/site_tools.md``).

Every value has a flag, so the commands are scriptable. ``site init`` asks a question only when
stdin is a terminal and the flag was not given; otherwise a missing required value is an error
and the others take their defaults.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from rgbw_service.errors import InputError
from rgbw_service.site import load_site, parse_site
from rgbw_service.site.calibrate import (
    Intrinsics,
    calibrate_camera,
    load_points,
    rescale_P,
)
from rgbw_service.site.camera import camera_center
from rgbw_service.site.setup import (
    AntennaSpec,
    CameraSpec,
    SiteSpec,
    describe,
    plot_site,
    starter_site,
)

T = TypeVar("T")
Ask = Callable[[str], str]


# -- value parsers (flag text → value; errors name the flag) ----------------------------------
def _floats(text: str, n: int, flag: str) -> tuple[float, ...]:
    parts = [p.strip() for p in text.split(",")]
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        raise InputError(f"{flag}: expected {n} comma-separated numbers, got {text!r}") from None
    if len(vals) != n:
        raise InputError(f"{flag}: expected {n} comma-separated numbers, got {text!r}")
    return vals


def parse_area(text: str) -> tuple[float, float, float, float]:
    x0, y0, x1, y1 = _floats(text, 4, "--area")
    return x0, y0, x1, y1


def parse_xy(text: str) -> tuple[float, float]:
    x, y = _floats(text, 2, "--camera-at")
    return x, y


def parse_size(text: str, flag: str = "--mask") -> tuple[int, int]:
    w, sep, h = text.lower().partition("x")
    if not sep or not w.strip().isdigit() or not h.strip().isdigit():
        raise InputError(f"{flag}: expected WIDTHxHEIGHT in pixels, e.g. 160x120, got {text!r}")
    return int(w), int(h)


def parse_antenna(text: str) -> AntennaSpec:
    """``ID:X,Y`` or ``ID:X,Y,Z``."""
    ident, sep, rest = text.partition(":")
    if not sep or not ident:
        raise InputError(f"--antenna: expected ID:X,Y[,Z], got {text!r}")
    nums = rest.split(",")
    vals = _floats(rest, len(nums) if len(nums) in (2, 3) else 2, f"--antenna {ident}")
    return AntennaSpec(ident, *vals)


def parse_antennas(text: str) -> tuple[AntennaSpec, ...]:
    return tuple(parse_antenna(t) for t in text.split())


def _argtype(parse: Callable[[str], T]) -> Callable[[str], T]:
    """``parse`` for argparse's ``type=``: its message is shown as is."""

    def wrapped(text: str) -> T:
        try:
            return parse(text)
        except InputError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    wrapped.__name__ = parse.__name__
    return wrapped


def _ask(ask: Ask, question: str, default: str | None, parse: Callable[[str], T]) -> T:
    """Ask until the answer parses; Enter keeps the default."""
    suffix = f" [{default}]" if default is not None else ""
    while True:
        answer = ask(f"{question}{suffix}: ").strip()
        if not answer and default is not None:
            answer = default
        if not answer:
            continue
        try:
            return parse(answer)
        except (InputError, ValueError) as exc:
            print(f"  {exc}", file=sys.stderr)


def spec_from_args(ns: argparse.Namespace, *, interactive: bool, ask: Ask = input) -> SiteSpec:
    """The :class:`SiteSpec` of ``site init``'s flags, asking for what is missing on a TTY."""
    d_cam = CameraSpec()

    def value(
        name: str,
        question: str,
        default: Any,
        parse: Callable[[str], Any],
        shown: str | None = None,
    ) -> Any:
        given = getattr(ns, name)
        if given is not None:
            return given
        if interactive:
            return _ask(
                ask,
                question,
                shown if shown is not None else (None if default is None else str(default)),
                parse,
            )
        if default is None:
            raise InputError(
                f"--{name.replace('_', '-')}: required (or run on a terminal to be asked)"
            )
        return default

    site = value("site", "site id (letters, digits, '_.:-')", None, str)
    area = value("area", "ground area x_min,y_min,x_max,y_max (m)", None, parse_area)
    step = value("step", "grid step (m)", 0.1, float)
    at = value(
        "camera_at",
        "camera position x,y (m)",
        (area[0], area[1]),
        parse_xy,
        f"{area[0]:g},{area[1]:g}",
    )
    height = value("camera_height", "camera height above the ground (m)", d_cam.height, float)
    tilt = value("camera_tilt", "camera tilt below the horizon (deg)", d_cam.tilt_deg, float)
    hfov = value("camera_hfov", "camera horizontal field of view (deg)", d_cam.hfov_deg, float)
    yaw = value(
        "camera_yaw",
        "camera heading, deg from +x (empty: towards the centre)",
        "centre",
        lambda s: s,
    )
    mask = value(
        "mask",
        "mask size WIDTHxHEIGHT (px)",
        (d_cam.width, d_cam.height_px),
        parse_size,
        f"{d_cam.width}x{d_cam.height_px}",
    )
    if ns.antenna is not None:
        antennas = tuple(parse_antenna(a) for a in ns.antenna)
    elif interactive:
        antennas = _ask(
            ask,
            "antennas ID:X,Y[,Z] separated by spaces (empty: none)",
            "",
            lambda s: parse_antennas(s) if s else (),
        )
    else:
        antennas = ()
    antennas = tuple(replace(a, rss0=ns.rss0, beta=ns.beta) for a in antennas)
    yaw_deg = None if yaw in ("centre", "center", None) else float(yaw)
    camera = CameraSpec(
        x=at[0], y=at[1], height=height, yaw_deg=yaw_deg, tilt_deg=tilt, hfov_deg=hfov,
        width=mask[0], height_px=mask[1],
    )  # fmt: skip
    return SiteSpec(site=site, area=area, step=step, camera=camera, antennas=antennas)


# -- commands ---------------------------------------------------------------------------------
def run_init(ns: argparse.Namespace) -> int:
    out = Path(ns.out)
    if out.exists() and not ns.force:
        raise InputError(f"--out {out}: the file exists; pass --force to overwrite it")
    site = starter_site(spec_from_args(ns, interactive=sys.stdin.isatty()))
    text = site.to_json()
    parse_site(json.loads(text), source=str(out))  # what is written loads back
    out.write_text(text, encoding="utf-8")
    print(describe(site))
    print(f"wrote {out}", file=sys.stderr)
    return 0


def run_calibrate(ns: argparse.Namespace) -> int:
    pts = load_points(ns.points)
    intr = pts.intrinsics
    if ns.hfov is not None and ns.intrinsics is not None:
        raise InputError("--hfov, --intrinsics: give one of them, not both")
    if ns.hfov is not None:
        intr = Intrinsics.from_hfov(ns.hfov, pts.image)
    elif ns.intrinsics is not None:
        fx, fy, cx, cy = _floats(ns.intrinsics, 4, "--intrinsics")
        intr = Intrinsics(fx=fx, fy=fy, cx=cx, cy=cy)
    cal = calibrate_camera(pts.world, pts.pixels, size=pts.image, intrinsics=intr)
    site = load_site(ns.site) if ns.site else None
    cam = site.camera(ns.camera) if site is not None else None
    mask = parse_size(ns.mask) if ns.mask else ((cam.width, cam.height) if cam else None)
    P = cal.P if mask is None else rescale_P(cal.P, pts.image, mask)
    c = camera_center(cal.P)
    print(f"method: {cal.method}, {len(pts.points)} points")
    print(
        f"reprojection error: rms {cal.rms:.3f} px, max {cal.max_error:.3f} px "
        f"(image {pts.image.width}×{pts.image.height})"
    )
    worst = int(np.argmax(cal.errors))
    label = pts.points[worst].label or f"point {worst}"
    print(f"worst: {label} ({cal.errors[worst]:.3f} px)")
    print(f"camera centre: ({c[0]:.3f}, {c[1]:.3f}, {c[2]:.3f}) m")
    size = f"{mask[0]}×{mask[1]} mask" if mask else f"{pts.image.width}×{pts.image.height} image"
    print(f"P ({size}):")
    print(json.dumps(np.round(P, 9).tolist()))
    if cal.rms > 0.01 * max(pts.image.width, pts.image.height):
        print(
            "warning: the reprojection error is large; check the correspondences", file=sys.stderr
        )
    if site is not None and cam is not None and mask is not None:
        if ns.out is None:
            raise InputError("--out: required with --site (where to write the updated site)")
        data = site.model_dump(mode="json", by_alias=True)
        for cd in data["cameras"]:
            if cd["id"] == cam.id:
                cd.update(width=mask[0], height=mask[1], P=P.tolist())
        new = parse_site(data, source=ns.out)
        Path(ns.out).write_text(new.to_json(), encoding="utf-8")
        print(f"wrote {ns.out} with camera {cam.id}'s new P", file=sys.stderr)
    return 0


def run_show(ns: argparse.Namespace) -> int:
    site = load_site(ns.site)
    print(describe(site))
    if ns.plot:
        print(f"wrote {plot_site(site, ns.plot)}", file=sys.stderr)
    return 0


def register(subparsers: Any) -> None:
    """Add ``rgbw site`` and its actions."""
    p = subparsers.add_parser("site", help="set up a site file: init, calibrate-camera, show")
    sub = p.add_subparsers(dest="site_command", metavar="ACTION", required=True)

    i = sub.add_parser("init", help="write a starter site.json from flags (or questions on a TTY)")
    i.add_argument("--site", help="site id (a key-expression chunk), e.g. lab")
    i.add_argument(
        "--area", type=_argtype(parse_area), help="ground area X_MIN,Y_MIN,X_MAX,Y_MAX in metres"
    )
    i.add_argument("--step", type=float, help="grid step in metres (default 0.1)")
    i.add_argument(
        "--camera-at",
        type=_argtype(parse_xy),
        help="camera position X,Y (default: the area's first corner)",
    )
    i.add_argument("--camera-height", type=float, help="camera height in metres (default 3)")
    i.add_argument("--camera-tilt", type=float, help="degrees below the horizon (default 35)")
    i.add_argument(
        "--camera-hfov", type=float, help="horizontal field of view in degrees (default 90)"
    )
    i.add_argument("--camera-yaw", help="heading in degrees from +x (default: towards the centre)")
    i.add_argument(
        "--mask", type=_argtype(parse_size), help="mask size WIDTHxHEIGHT (default 160x120)"
    )
    i.add_argument(
        "--antenna",
        action="append",
        metavar="ID:X,Y[,Z]",
        help="an antenna (repeatable; z defaults to 2.5 m)",
    )
    i.add_argument(
        "--rss0", type=float, default=-55.0, help="antennas' RSS at 1 m, dBm (default -55)"
    )
    i.add_argument(
        "--beta", type=float, default=3.5, help="antennas' path-loss exponent (default 3.5)"
    )
    i.add_argument("--out", default="site.json", help="file to write (default site.json)")
    i.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    i.set_defaults(func=run_init)

    c = sub.add_parser("calibrate-camera", help="compute P from world↔pixel correspondences")
    c.add_argument("--points", required=True, help="the points file (rgbw.calib-points/1)")
    c.add_argument(
        "--hfov", type=float, help="intrinsics from the horizontal field of view, degrees"
    )
    c.add_argument("--intrinsics", metavar="FX,FY,CX,CY", help="intrinsics in pixels of the image")
    c.add_argument(
        "--mask",
        help="give P for a mask of WIDTHxHEIGHT (default: the image's, or the site camera's)",
    )
    c.add_argument("--site", help="a site file whose camera gets the new P (with --out)")
    c.add_argument("--camera", help="which camera of --site (default: the first)")
    c.add_argument("--out", help="where to write the updated site")
    c.set_defaults(func=run_calibrate)

    s = sub.add_parser("show", help="describe a site; --plot draws its top view")
    s.add_argument("site", metavar="SITE", help="a site file or a recording directory")
    s.add_argument("--plot", metavar="FILE", help="write the top view here (.png, .svg, .pdf)")
    s.set_defaults(func=run_show)
