"""``rgbw site init | calibrate-camera | show``: set up a site file (``docs/site_tools.md``).

Every value has a flag, so the commands are scriptable. ``site init`` asks a question only when
stdin is a terminal and the flag was not given; otherwise a missing required value is an error
and the others take their defaults.

The questions and their answers' checks are in :mod:`rgbw_service.cli.site_questions`, the value
parsers in :mod:`rgbw_service.cli.site_values`.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from rgbw_service.cli.paths import check_out
from rgbw_service.cli.site_questions import Ask, blind_camera, spec_from_args
from rgbw_service.cli.site_values import parse_intrinsics, parse_size
from rgbw_service.errors import InputError
from rgbw_service.recording.writer import reason, write_atomically
from rgbw_service.site import load_site, parse_site
from rgbw_service.site.calibrate import (
    Intrinsics,
    calibrate_camera,
    load_points,
    mask_aspect_problem,
    rescale_P,
)
from rgbw_service.site.camera import camera_center
from rgbw_service.site.capacity import grid_warning
from rgbw_service.site.model import Site
from rgbw_service.site.setup import check_plot_path, describe, plot_site, starter_site

__all__ = ["Ask", "register", "run_calibrate", "run_init", "run_show", "spec_from_args"]


# -- output files ---------------------------------------------------------------------------
def _write(out: Path, text: str, flag: str = "--out") -> None:
    """Write ``out`` atomically: a write that fails leaves a file there (``--force``) whole."""
    try:
        write_atomically(out, text.encode("utf-8"))
    except OSError as exc:
        raise InputError(
            f"{flag} {out}: cannot write the file: {reason(exc)} (an existing file is left as "
            "it was)"
        ) from None


def _warn_of_grid(site: Site) -> None:
    """On stderr, a grid finer than the sparse localizers keep up with (``site/capacity.py``)."""
    slow = grid_warning(site)
    if slow is not None:
        print(f"warning: {slow}", file=sys.stderr)


# -- commands ---------------------------------------------------------------------------------
def run_init(ns: argparse.Namespace) -> int:
    out = check_out(ns.out, force=ns.force)  # before any question is asked
    # refuses a blind camera unless --allow-blind-camera, as soon as the camera is known
    site = starter_site(spec_from_args(ns, interactive=sys.stdin.isatty()))
    blind = blind_camera(site)
    if blind is not None:
        print(f"warning: {blind}", file=sys.stderr)
    text = site.to_json()
    parse_site(json.loads(text), source=str(out))  # what is written loads back
    _write(out, text)
    print(describe(site))
    _warn_of_grid(site)
    print(f"wrote {out}", file=sys.stderr)
    return 0


def run_calibrate(ns: argparse.Namespace) -> int:
    # every flag is checked before the (possibly slow) fit
    if ns.hfov is not None and ns.intrinsics is not None:
        raise InputError("--hfov, --intrinsics: give one of them, not both")
    if ns.site is None:
        for flag, given in (("--out", ns.out), ("--camera", ns.camera), ("--force", ns.force)):
            if given:
                raise InputError(
                    f"{flag}: only with --site (the site file whose camera gets the new P); "
                    "without --site the command only prints P"
                )
    elif ns.out is None:
        raise InputError("--out: required with --site (where to write the updated site)")
    if ns.hfov is not None and not 0.0 < ns.hfov < 180.0:
        raise InputError(f"--hfov: expected a field of view in degrees, in (0, 180), got {ns.hfov}")
    given_intr = parse_intrinsics(ns.intrinsics) if ns.intrinsics is not None else None
    mask = parse_size(ns.mask) if ns.mask is not None else None
    out = check_out(ns.out, force=ns.force) if ns.out is not None else None
    site = load_site(ns.site) if ns.site else None
    cam = site.camera(ns.camera) if site is not None else None
    if mask is None and cam is not None:
        mask = (cam.width, cam.height)
    pts = load_points(ns.points)
    if mask is not None and (problem := mask_aspect_problem(pts.image, mask)) is not None:
        if ns.mask is None and cam is not None:  # the site camera's mask
            raise InputError(
                f"--site {ns.site}: camera {cam.id}'s mask: {problem}; pass --mask with the "
                "image's aspect ratio"
            )
        raise InputError(f"--mask: {problem}")
    intr = pts.intrinsics
    if ns.hfov is not None:
        intr = Intrinsics.from_hfov(ns.hfov, pts.image)
    elif given_intr is not None:
        intr = given_intr
    cal = calibrate_camera(pts.world, pts.pixels, size=pts.image, intrinsics=intr)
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
    if site is not None and cam is not None and mask is not None and out is not None:
        data = site.model_dump(mode="json", by_alias=True)
        for cd in data["cameras"]:
            if cd["id"] == cam.id:
                cd.update(width=mask[0], height=mask[1], P=P.tolist())
        new = parse_site(data, source=str(out))
        _write(out, new.to_json())
        print(f"wrote {out} with camera {cam.id}'s new P", file=sys.stderr)
    return 0


def run_show(ns: argparse.Namespace) -> int:
    site = load_site(ns.site)
    if ns.plot:
        check_plot_path(ns.plot)  # before anything is drawn
    print(describe(site))
    _warn_of_grid(site)
    if ns.plot:
        print(f"wrote {plot_site(site, ns.plot)}", file=sys.stderr)
    return 0


def register(subparsers: Any) -> None:
    """Add ``rgbw site`` and its actions."""
    p = subparsers.add_parser("site", help="set up a site file: init, calibrate-camera, show")
    sub = p.add_subparsers(dest="site_command", metavar="ACTION", required=True)

    i = sub.add_parser("init", help="write a starter site.json from flags (or questions on a TTY)")
    i.add_argument("--site", help="site id (a key-expression chunk), e.g. lab")
    i.add_argument("--area", help="ground area X_MIN,Y_MIN,X_MAX,Y_MAX in metres")
    i.add_argument("--step", help="grid step in metres, in (0, 5] (default 0.1)")
    i.add_argument("--camera-at", help="camera position X,Y (default: the area's first corner)")
    i.add_argument("--camera-height", help="camera height in metres, > 0 (default 3)")
    i.add_argument("--camera-tilt", help="degrees below the horizon, in (-90, 90) (default 35)")
    i.add_argument(
        "--camera-hfov", help="horizontal field of view in degrees, in (0, 180) (default 90)"
    )
    i.add_argument(
        "--camera-yaw", help="heading in degrees from +x, or 'centre' (default: the centre)"
    )
    i.add_argument("--mask", help="mask size WIDTHxHEIGHT, 1 to 4096 px each (default 160x120)")
    i.add_argument(
        "--antenna",
        action="append",
        metavar="ID:X,Y[,Z]",
        help="an antenna (repeatable; z defaults to 2.5 m)",
    )
    i.add_argument("--rss0", help="antennas' RSS at 1 m, dBm, -120 to 0 (default -55)")
    i.add_argument("--beta", help="antennas' path-loss exponent, in (1, 6] (default 3.5)")
    i.add_argument(
        "-o",
        "--out",
        "--output",
        dest="out",
        default="site.json",
        help="file to write (default site.json; -o and --output as for the other commands)",
    )
    i.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    i.add_argument(
        "--allow-blind-camera",
        action="store_true",
        help="write the site even if its camera sees none of the ground area (with a warning)",
    )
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
    c.add_argument(
        "-o", "--out", "--output", dest="out", help="where to write the updated site (with --site)"
    )
    c.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    c.set_defaults(func=run_calibrate)

    s = sub.add_parser("show", help="describe a site; --plot draws its top view")
    s.add_argument("site", metavar="SITE", help="a site file or a recording directory")
    s.add_argument("--plot", metavar="FILE", help="write the top view here (.png, .svg, .pdf)")
    s.set_defaults(func=run_show)
