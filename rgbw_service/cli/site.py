"""``rgbw site init | calibrate-camera | show``: set up a site file (``docs/site_tools.md``).

Every value has a flag, so the commands are scriptable. ``site init`` asks a question only when
stdin is a terminal and the flag was not given; otherwise a missing required value is an error
and the others take their defaults.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from pydantic import ValidationError

from rgbw_service.cli.paths import check_out
from rgbw_service.errors import InputError
from rgbw_service.site import ground_coverage, load_site, parse_site
from rgbw_service.site.calibrate import (
    Intrinsics,
    calibrate_camera,
    load_points,
    rescale_P,
)
from rgbw_service.site.camera import camera_center
from rgbw_service.site.model import KEY_CHUNK_RULE, Ground, Site, is_key_chunk
from rgbw_service.site.setup import (
    AntennaSpec,
    CameraSpec,
    SiteSpec,
    check_plot_path,
    describe,
    plot_site,
    starter_site,
)

T = TypeVar("T")
Ask = Callable[[str], str]


# -- value parsers (flag or answer text → value; errors name the flag) ------------------------
def _floats(text: str, n: int, flag: str, what: str | None = None) -> tuple[float, ...]:
    expected = what or f"{n} comma-separated numbers"
    parts = [p.strip() for p in text.split(",")]
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        raise InputError(f"{flag}: expected {expected}, got {text!r}") from None
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise InputError(f"{flag}: expected {expected}, got {text!r}")
    return vals


def _number(flag: str, expected: str, ok: Callable[[float], bool]) -> Callable[[str], float]:
    """A parser of one finite number for ``flag``; ``ok`` is its range, ``expected`` in words."""

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise InputError(f"{flag}: expected {expected}, got {text!r}") from None
        if not (math.isfinite(v) and ok(v)):
            raise InputError(f"{flag}: expected {expected}, got {text!r}")
        return v

    return parse


# The ranges of the site model (docs/site.md) and of pinhole_P, checked when a value is given
parse_step = _number("--step", "a grid step in metres, 0 < step ≤ 5", lambda v: 0.0 < v <= 5.0)
parse_height = _number(
    "--camera-height", "a height above the ground in metres, > 0", lambda v: v > 0.0
)
parse_tilt = _number(
    "--camera-tilt", "degrees below the horizon, in (-90, 90)", lambda v: -90.0 < v < 90.0
)
parse_hfov = _number(
    "--camera-hfov", "a field of view in degrees, in (0, 180)", lambda v: 0.0 < v < 180.0
)
parse_rss0 = _number("--rss0", "an RSS at 1 m in dBm, from -120 to 0", lambda v: -120.0 <= v <= 0.0)
parse_beta = _number("--beta", "a path-loss exponent in (1, 6]", lambda v: 1.0 < v <= 6.0)
_parse_yaw_deg = _number(
    "--camera-yaw", "a heading in degrees from +x, or 'centre'", lambda v: True
)


def parse_site_id(text: str) -> str:
    if not is_key_chunk(text):
        raise InputError(f"--site: expected {KEY_CHUNK_RULE}, got {text!r}")
    return text


def parse_area(text: str) -> tuple[float, float, float, float]:
    x0, y0, x1, y1 = _floats(text, 4, "--area", "4 comma-separated numbers X0,Y0,X1,Y1")
    if not (x1 > x0 and y1 > y0):
        raise InputError(f"--area: expected X0,Y0,X1,Y1 with X1 > X0 and Y1 > Y0, got {text!r}")
    return x0, y0, x1, y1


def parse_xy(text: str) -> tuple[float, float]:
    x, y = _floats(text, 2, "--camera-at", "2 comma-separated numbers X,Y")
    return x, y


def parse_yaw(text: str) -> float | None:
    """A heading in degrees, or None (``centre``) to look at the centre of the area."""
    if text.strip().lower() in ("centre", "center"):
        return None
    return _parse_yaw_deg(text)


def parse_size(text: str, flag: str = "--mask") -> tuple[int, int]:
    w, sep, h = text.lower().partition("x")
    if not sep or not w.strip().isdigit() or not h.strip().isdigit():
        raise InputError(f"{flag}: expected WIDTHxHEIGHT in pixels, e.g. 160x120, got {text!r}")
    width, height = int(w), int(h)
    if not (0 < width <= 4096 and 0 < height <= 4096):
        raise InputError(f"{flag}: expected a width and a height of 1 to 4096 pixels, got {text!r}")
    return width, height


def parse_antenna(text: str) -> AntennaSpec:
    """``ID:X,Y`` or ``ID:X,Y,Z``."""
    ident, sep, rest = text.partition(":")
    if not sep or not ident:
        raise InputError(f"--antenna: expected ID:X,Y[,Z], got {text!r}")
    if not is_key_chunk(ident):
        raise InputError(f"--antenna: expected an ID that is {KEY_CHUNK_RULE}, got {ident!r}")
    nums = rest.split(",")
    vals = _floats(rest, len(nums) if len(nums) in (2, 3) else 2, f"--antenna {ident}")
    if len(vals) == 3 and not 0.0 <= vals[2] <= 50.0:
        raise InputError(f"--antenna {ident}: expected a height Z of 0 to 50 m, got {text!r}")
    return AntennaSpec(ident, *vals)


def parse_antennas(texts: list[str]) -> tuple[AntennaSpec, ...]:
    antennas = tuple(parse_antenna(t) for t in texts)
    seen: set[str] = set()
    for a in antennas:
        if a.id in seen:
            raise InputError(f"--antenna: the id {a.id!r} is given twice")
        seen.add(a.id)
    return antennas


def parse_intrinsics(text: str) -> Intrinsics:
    what = "FX,FY,CX,CY in pixels with focal lengths FX, FY > 0"
    fx, fy, cx, cy = _floats(text, 4, "--intrinsics", what)
    if not (fx > 0.0 and fy > 0.0):
        raise InputError(f"--intrinsics: expected {what}, got {text!r}")
    return Intrinsics(fx=fx, fy=fy, cx=cx, cy=cy)


class _Required:
    """The default of a value that has none: it must be given or answered."""


REQUIRED = _Required()


def _ask(
    ask: Ask, question: str, parse: Callable[[str], T], default: T | _Required, shown: str = ""
) -> T:
    """Ask until the answer parses (each answer is checked when given); Enter keeps the
    default, shown as ``[shown]``. End of input raises InputError."""
    suffix = f" [{shown}]" if shown else ""
    while True:
        try:
            answer = ask(f"{question}{suffix}: ").strip()
        except EOFError:
            print(file=sys.stderr)  # end the unanswered prompt's line
            raise InputError(
                f"end of input before an answer to {question!r}; "
                "give the values as flags instead (rgbw site init --help)"
            ) from None
        if not answer:
            if isinstance(default, _Required):
                print("  an answer is needed (there is no default)", file=sys.stderr)
                continue
            return default
        try:
            return parse(answer)
        except InputError as exc:
            print(f"  {exc}", file=sys.stderr)


CAMERA_FLAGS = ("camera_at", "camera_height", "camera_tilt", "camera_hfov", "camera_yaw", "mask")
"""The flags (``Namespace`` names) of ``site init``'s camera: a blind camera is asked again."""


def grid_problem(area: tuple[float, float, float, float], step: float) -> str | None:
    """Why ``step`` cannot grid ``area`` (the site model's rule: each side a whole number of
    steps, at most 4 000 000 points), or None."""
    x0, y0, x1, y1 = area
    try:
        Ground(x_min=x0, x_max=x1, y_min=y0, y_max=y1, step=step)
    except ValidationError as exc:
        reason = exc.errors(include_url=False)[0]["msg"].removeprefix("Value error, ")
        return f"--step: {reason} (expected a step that grids the area {x0:g},{y0:g},{x1:g},{y1:g})"
    return None


def blind_camera(site: Site) -> str | None:
    """Why ``site init`` refuses the site's camera (it sees none of the ground), or None."""
    cam = site.camera()
    if ground_coverage(cam, site.ground) > 0.0:
        return None
    return (
        f"camera {cam.id} sees none of the ground area (check --camera-at, --camera-yaw, "
        "--camera-tilt, --camera-hfov and --camera-height)"
    )


def spec_from_args(ns: argparse.Namespace, *, interactive: bool, ask: Ask = input) -> SiteSpec:
    """The :class:`SiteSpec` of ``site init``'s flags, asking for what is missing on a TTY.

    Every value is checked when it is given or answered; InputError names its flag. An
    answered step that does not grid the area is asked again at once. A camera that sees
    none of the ground is refused unless ``--force`` as soon as it is known, before the
    antennas; on a terminal its questions (those without a flag) are asked again, with the
    last answers as defaults.
    """

    def value(
        name: str,
        question: str,
        default: Any,
        parse: Callable[[str], Any],
        shown: str | None = None,
    ) -> Any:
        given = getattr(ns, name)
        if given is not None:
            return parse(given)
        if interactive:
            if shown is None:
                shown = "" if default is REQUIRED else str(default)
            return _ask(ask, question, parse, default, shown)
        if default is REQUIRED:
            raise InputError(
                f"--{name.replace('_', '-')}: required (or run on a terminal to be asked)"
            )
        return default

    site = value("site", "site id (letters, digits, '_.:-')", REQUIRED, parse_site_id)
    area = value("area", "ground area x_min,y_min,x_max,y_max (m)", REQUIRED, parse_area)
    while True:
        step = value("step", "grid step (m)", 0.1, parse_step)
        problem = grid_problem(area, step)
        if problem is None or not interactive or ns.step is not None:
            break  # a --step flag that does not fit is refused by parse_site, naming the field
        print(f"  {problem}; asking again", file=sys.stderr)
    camera = CameraSpec(x=area[0], y=area[1])  # then the last answers, when asked again
    while True:
        at = value(
            "camera_at",
            "camera position x,y (m)",
            (camera.x, camera.y),
            parse_xy,
            f"{camera.x:g},{camera.y:g}",
        )
        height = value(
            "camera_height", "camera height above the ground (m)", camera.height, parse_height
        )
        tilt = value(
            "camera_tilt", "camera tilt below the horizon (deg)", camera.tilt_deg, parse_tilt
        )
        hfov = value(
            "camera_hfov", "camera horizontal field of view (deg)", camera.hfov_deg, parse_hfov
        )
        yaw = value(
            "camera_yaw",
            "camera heading, deg from +x (empty: towards the centre)",
            camera.yaw_deg,
            parse_yaw,
            "centre" if camera.yaw_deg is None else f"{camera.yaw_deg:g}",
        )
        mask = value(
            "mask",
            "mask size WIDTHxHEIGHT (px)",
            (camera.width, camera.height_px),
            parse_size,
            f"{camera.width}x{camera.height_px}",
        )
        camera = CameraSpec(
            x=at[0], y=at[1], height=height, yaw_deg=yaw, tilt_deg=tilt, hfov_deg=hfov,
            width=mask[0], height_px=mask[1],
        )  # fmt: skip
        blind = blind_camera(starter_site(SiteSpec(site=site, area=area, step=step, camera=camera)))
        if blind is None or ns.force:  # run_init warns about a blind camera written with --force
            break
        if not interactive or all(getattr(ns, name) is not None for name in CAMERA_FLAGS):
            raise InputError(f"{blind}; pass --force to write the site anyway")
        print(f"  {blind}; asking the camera's questions again", file=sys.stderr)
    # --rss0 and --beta are checked even without antennas: a bad value is never dropped silently
    rss0 = parse_rss0(ns.rss0) if ns.rss0 is not None else AntennaSpec.rss0
    beta = parse_beta(ns.beta) if ns.beta is not None else AntennaSpec.beta
    if ns.antenna is not None:
        antennas = parse_antennas(ns.antenna)
    elif interactive:
        antennas = _ask(
            ask,
            "antennas ID:X,Y[,Z] separated by spaces (empty: none)",
            lambda s: parse_antennas(s.split()),
            (),
        )
    else:
        antennas = ()
    antennas = tuple(replace(a, rss0=rss0, beta=beta) for a in antennas)
    return SiteSpec(site=site, area=area, step=step, camera=camera, antennas=antennas)


# -- output files ---------------------------------------------------------------------------
def _write(out: Path, text: str, flag: str = "--out") -> None:
    try:
        out.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise InputError(f"{flag} {out}: cannot write the file: {exc.strerror}") from None


# -- commands ---------------------------------------------------------------------------------
def run_init(ns: argparse.Namespace) -> int:
    out = check_out(ns.out, force=ns.force)  # before any question is asked
    # refuses a blind camera unless --force, as soon as the camera is known
    site = starter_site(spec_from_args(ns, interactive=sys.stdin.isatty()))
    blind = blind_camera(site)
    if blind is not None:
        print(f"warning: {blind}", file=sys.stderr)
    text = site.to_json()
    parse_site(json.loads(text), source=str(out))  # what is written loads back
    _write(out, text)
    print(describe(site))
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
    i.add_argument("--out", default="site.json", help="file to write (default site.json)")
    i.add_argument(
        "--force",
        action="store_true",
        help="overwrite --out if it exists; write a camera that sees none of the ground",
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
    c.add_argument("--out", help="where to write the updated site (with --site)")
    c.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    c.set_defaults(func=run_calibrate)

    s = sub.add_parser("show", help="describe a site; --plot draws its top view")
    s.add_argument("site", metavar="SITE", help="a site file or a recording directory")
    s.add_argument("--plot", metavar="FILE", help="write the top view here (.png, .svg, .pdf)")
    s.set_defaults(func=run_show)
