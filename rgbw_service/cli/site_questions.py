"""``site init``'s values: each from its flag or, on a terminal, from a question (checked when
answered), giving the :class:`~rgbw_service.site.setup.SiteSpec` of the site to write.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from dataclasses import replace
from typing import Any, TypeVar

from pydantic import ValidationError

from rgbw_service.cli.site_values import (
    parse_antennas,
    parse_area,
    parse_beta,
    parse_height,
    parse_hfov,
    parse_rss0,
    parse_site_id,
    parse_size,
    parse_step,
    parse_tilt,
    parse_xy,
    parse_yaw,
)
from rgbw_service.errors import InputError, SiteError
from rgbw_service.site import ground_coverage
from rgbw_service.site.model import Ground, Site
from rgbw_service.site.setup import AntennaSpec, CameraSpec, SiteSpec, starter_site

T = TypeVar("T")
Ask = Callable[[str], str]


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
    answered step that does not grid the area is asked again at once; a ``--step`` flag (or,
    without a terminal, the default) that does not is a SiteError naming ``--step``. A camera
    that sees none of the ground is refused unless ``--allow-blind-camera``, as soon as it is
    known, before the antennas; on a terminal its questions (those without a flag) are asked
    again, with the last answers as defaults.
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
        if problem is None:
            break
        if not interactive or ns.step is not None:  # a --step flag (or the default) that does
            raise SiteError(problem)  # not fit (an impossible site): before the camera's questions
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
        if blind is None or ns.allow_blind_camera:  # run_init warns about a blind camera kept
            break
        if not interactive or all(getattr(ns, name) is not None for name in CAMERA_FLAGS):
            raise InputError(f"{blind}; pass --allow-blind-camera to write the site anyway")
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
