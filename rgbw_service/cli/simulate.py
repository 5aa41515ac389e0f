"""``rgbw simulate``: write a simulated recording (``docs/simulator.md``).

A write that fails (a full disk, a directory that cannot be written) removes what this run
wrote (a shorter recording whose ``meta.json`` says ``--seconds`` must not pass for a whole
one) and exits with an error naming the file and the cause (code 2), as Ctrl-C does with 130.
OpenCV reports no failed write of the ``--video`` file: its frame count is checked instead.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from rgbw_service.cli.progress import Progress
from rgbw_service.errors import InputError, RecordingError
from rgbw_service.recording.output import RECORDING_FILES, check_output
from rgbw_service.recording.writer import reason
from rgbw_service.sim import SimConfig, render_video, simulate
from rgbw_service.site.default import default_site
from rgbw_service.site.model import Site, load_site

VIDEO_SUFFIXES = (".avi", ".mkv")
"""What OpenCV writes MJPG video to (``docs/simulator.md``)."""


def register(subparsers: Any) -> None:
    """Add the ``simulate`` parser."""
    p: argparse.ArgumentParser = subparsers.add_parser(
        "simulate",
        help="write a simulated RGB-W recording (crowd, foreground masks, RSS, truth)",
        description=(
            "Simulate the paper's data collection (§6.1): a crowd at about 1 person/m² seen "
            "obliquely by one camera, phones heard by up to four antennas. Same seed, same bytes."
        ),
    )
    p.add_argument(
        "--preset",
        choices=("indoor", "outdoor"),
        default="indoor",
        help="the paper's set-up to simulate (default indoor)",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="replace the recording in a non-empty -o directory (only a recording's files) "
        "and an existing --video file",
    )
    p.add_argument(
        "--people",
        type=int,
        default=None,
        help="people in the scene, 1 to 60 (default 10; not with --calibration)",
    )
    p.add_argument(
        "--w-fraction",
        type=float,
        default=None,
        help="share of people with a phone (default 1; not with --calibration)",
    )
    p.add_argument(
        "--outsiders",
        type=int,
        default=None,
        help="people with a phone outside the area, heard through a wall, 0 to 500 (default 0; "
        "not with --calibration; docs/simulator.md, Outsiders)",
    )
    p.add_argument(
        "--antennas",
        type=int,
        default=None,
        help="antennas, 1 to 4 (default 4, or the --site file's)",
    )
    p.add_argument(
        "--site",
        metavar="FILE",
        default=None,
        help="simulate on this site (an rgbw.site/1 file or a recording directory): its ground, "
        "camera (pose and mask size), person model and antennas; default the embedded 8 × 8 m lab",
    )
    p.add_argument("--seconds", type=float, default=60.0, help="duration, s (default 60)")
    p.add_argument(
        "--fps", type=float, default=15.0, help="camera frame rate, frames/s (default 15)"
    )
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument(
        "--calibration",
        action="store_true",
        help="the labelled-data session instead: one person with a phone walking the whole area",
    )
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="recording directory")
    p.add_argument(
        "--video",
        metavar="FILE",
        default=None,
        help="also render the RGB video of the site's first camera to FILE (MJPG: .avi, "
        "byte-identical for one seed; or .mkv, whose container header differs between runs)",
    )
    p.add_argument(
        "--video-scale",
        type=int,
        default=None,
        metavar="N",
        help="with --video: video resolution / mask resolution (default 4: 640×480 for 160×120 "
        "masks)",
    )
    p.add_argument(
        "--video-lead-in",
        type=int,
        default=None,
        metavar="N",
        help=(
            "with --video: empty-room frames before the recording's first frame, for the camera "
            "agent's learning period (default 30 = rgbw camera's --learning-frames; video frame "
            "i shows recording frame i − N)"
        ),
    )
    p.set_defaults(func=run)


def site_from_args(args: argparse.Namespace) -> Site | None:
    """The ``--site`` file's site (None without it); a site the simulator cannot simulate
    (not 1 to 4 antennas) or an ``--antennas`` that disagrees with it raises InputError."""
    if args.site is None:
        return None
    site = load_site(args.site)
    n = len(site.antennas)
    if not 1 <= n <= 4:  # SimConfig.antennas: the simulator's radio needs 1 to 4 antennas
        raise InputError(
            f"--site {args.site}: the simulator simulates sites with 1 to 4 antennas; "
            f"this site lists {n}"
        )
    if args.antennas is not None and args.antennas != n:
        raise InputError(
            f"--antennas: expected the {n} antennas of --site {args.site}, got {args.antennas}"
        )
    return site


def _first_non_directory(path: Path) -> Path | None:
    """``path`` or the first of its parents that exists and is not a directory, if any."""
    for p in (path, *path.parents):
        if p.exists():
            return None if p.is_dir() else p
    return None


def check_paths(args: argparse.Namespace, site: Site | None) -> list[Path]:
    """Check ``-o`` and the ``--video`` flags before anything is simulated; return the files of
    an old recording in ``-o`` that ``--force`` replaces (:func:`check_output`)."""
    out = Path(args.output)
    blocker = _first_non_directory(out)
    if blocker is not None:
        what = "it is a file" if blocker == out else f"{blocker} is a file"
        raise InputError(f"-o/--output {out}: expected a directory (new or existing); {what}")
    video_here = args.video is not None and Path(args.video).resolve().parent == out.resolve()
    stale = check_output(
        out,
        force=args.force,
        flag="-o/--output",
        also=(Path(args.video).name,) if video_here else (),
    )
    if args.video is None:
        for flag, given in (
            ("--video-scale", args.video_scale),
            ("--video-lead-in", args.video_lead_in),
        ):
            if given is not None:
                raise InputError(f"{flag}: only with --video (there is no video to render)")
        return stale
    video = Path(args.video)
    if video.suffix.lower() not in VIDEO_SUFFIXES:
        raise InputError(
            f"--video: expected a file name ending in {' or '.join(VIDEO_SUFFIXES)} "
            f"(MJPG video), got {args.video!r}"
        )
    if video.is_dir():
        raise InputError(f"--video: expected a file name, got the directory {args.video!r}")
    blocker = _first_non_directory(video.parent)
    if blocker is not None:
        raise InputError(f"--video {video}: {blocker} is a file, not a directory")
    if video.exists() and not video_here and not args.force:  # in -o, check_output did this
        raise InputError(f"--video {video}: the file exists; pass --force to replace it")
    if args.video_scale is not None and args.video_scale < 1:
        raise InputError(f"--video-scale: expected a positive integer, got {args.video_scale}")
    if args.video_lead_in is not None and args.video_lead_in < 0:
        raise InputError(
            f"--video-lead-in: expected a number of frames ≥ 0, got {args.video_lead_in}"
        )
    cam = (site or default_site()).camera()
    scale = 4 if args.video_scale is None else args.video_scale
    if max(cam.width, cam.height) * scale > 4096:
        raise InputError(
            f"--video-scale: {scale} × the mask size {cam.width}×{cam.height} of camera "
            f"{cam.id} exceeds 4096 pixels"
        )
    return stale


def config_from_args(args: argparse.Namespace, site: Site | None = None) -> SimConfig:
    """The :class:`SimConfig` of parsed arguments (with ``site``: its antenna count); bad
    values raise InputError."""
    if args.calibration:  # the walk is one person with a phone: the crowd's flags mean nothing
        crowd = (
            ("--people", args.people),
            ("--w-fraction", args.w_fraction),
            ("--outsiders", args.outsiders),
        )
        given = [flag for flag, value in crowd if value is not None]
        if given:
            raise InputError(
                f"{', '.join(given)}: not with --calibration (the calibration walk is one "
                "person with a phone)"
            )
    antennas = args.antennas
    if antennas is None:
        antennas = len(site.antennas) if site is not None else 4
    fields = {
        "preset": args.preset,
        "people": 10 if args.people is None else args.people,
        "w_fraction": 1.0 if args.w_fraction is None else args.w_fraction,
        "antennas": antennas,
        "seconds": args.seconds,
        "fps": args.fps,
        "seed": args.seed,
        "calibration": args.calibration,
        "outsiders": 0 if args.outsiders is None else args.outsiders,
    }
    try:
        return SimConfig(**fields)
    except ValidationError as exc:
        lines = []
        for err in exc.errors(include_url=False):  # every bad flag, one line each
            name = str(err["loc"][0]) if err["loc"] else "config"
            flag = "--" + name.replace("_", "-")
            msg = err["msg"].removeprefix("Value error, ")
            lines.append(f"{flag}: {msg[0].lower() + msg[1:]} (got {err.get('input')!r})")
        raise InputError("\n".join(lines)) from None


def _interrupted(what: str) -> int:
    """Ctrl-C: say what was removed (``what``), exit code 130 (as ``rgbw`` for an interrupt)."""
    print(f"rgbw simulate: interrupted: {what}", file=sys.stderr)
    return 130


def _remove_recording(out: Path, *, existed: bool) -> None:
    """Remove an interrupted run's recording files from ``out`` (all this run's: an old
    recording's were removed before it started), and ``out`` itself if the run created it."""
    for name in RECORDING_FILES:
        (out / name).unlink(missing_ok=True)
    if not existed and out.is_dir() and not any(out.iterdir()):
        out.rmdir()


def _write_failed(what: str, cause: str, remove: Callable[[], None]) -> RecordingError:
    """The error of a write that failed (``cause``: naming the file); ``remove`` deletes what
    the run wrote (``what``, in words)."""
    try:
        remove()
        done = f"removed {what}"
    except OSError as exc:
        done = f"could not remove {what} ({reason(exc)}): delete it"
    return RecordingError(f"{cause}; {done}")


def _cause(exc: OSError | RecordingError) -> str:
    """A failed write in words, naming the file (the writer's errors do)."""
    if isinstance(exc, RecordingError) or exc.filename is None:
        return str(exc)
    return f"{exc.filename}: cannot write: {reason(exc)}"


def _video_frames(path: str | Path) -> int:
    """The frames of a video file that can be read back (decoded one by one: the header's
    frame count is written at the start of the file and survives a cut-off end)."""
    import cv2

    cap = cv2.VideoCapture(str(path))
    n = 0
    try:
        while cap.isOpened() and cap.read()[0]:
            n += 1
    finally:
        cap.release()
    return n


def run(args: argparse.Namespace) -> int:
    site = site_from_args(args)
    config = config_from_args(args, site)
    stale = check_paths(args, site)  # before the long work
    for path in stale:  # --force: the old recording's files
        path.unlink()
    output = Path(args.output)
    existed = output.exists()
    try:
        with Progress(config.n_frames, "simulate") as progress:
            out = simulate(config, args.output, site=site, progress=progress)
    except KeyboardInterrupt:
        # a shorter recording whose meta.json says --seconds must not pass for a whole one
        _remove_recording(output, existed=existed)
        return _interrupted(f"removed the incomplete recording in {output}")
    except (OSError, RecordingError) as exc:
        raise _write_failed(
            f"the incomplete recording in {output}",
            _cause(exc),
            lambda: _remove_recording(output, existed=existed),
        ) from None
    print(f"wrote {out} ({config.n_frames} frames, {config.seconds:g} s, preset {config.preset})")
    if args.video is not None:
        scale = 4 if args.video_scale is None else args.video_scale
        lead = 30 if args.video_lead_in is None else args.video_lead_in
        try:
            with Progress(lead + config.n_frames, "video") as progress:
                video = render_video(
                    config,
                    args.video,
                    site=site,
                    scale=scale,
                    lead_in=lead,
                    progress=progress,
                )
        except KeyboardInterrupt:
            Path(args.video).unlink(missing_ok=True)
            return _interrupted(
                f"removed the incomplete video {args.video} (the recording is whole)"
            )
        except OSError as exc:
            raise _write_failed(
                f"the incomplete video {args.video} (the recording is whole)",
                _cause(exc),
                lambda: Path(args.video).unlink(missing_ok=True),
            ) from None
        frames = _video_frames(video)
        if frames != lead + config.n_frames:
            raise _write_failed(
                f"the incomplete video {args.video} (the recording is whole)",
                f"--video {args.video}: cannot write: the file holds {frames} of its "
                f"{lead + config.n_frames} frames (OpenCV reports no failed write: a full disk?)",
                lambda: Path(args.video).unlink(missing_ok=True),
            )
        print(
            f"wrote {video} ({lead} empty frames, then the recording's {config.n_frames}; "
            f"{scale}× the mask size)"
        )
    return 0
