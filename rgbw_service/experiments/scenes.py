"""What the per-seed experiments (``table3``, ``wradius``) share: one calibration walk per scene
seed (seed + ``--calib-offset``), the scenes' names in ``--workdir``, ``--crowd`` overrides, the
tuning seeds they refuse by default, and the flags for all of that."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rgbw_service.errors import InputError
from rgbw_service.recording.reader import Recording
from rgbw_service.track.overrides import split_override

TUNING_SEEDS = frozenset(range(1, 10)) | frozenset(range(500, 504))
"""Seeds used for tuning: 1–9 (the tracklet model), 500–503 (with real localizers, issue #5;
the W-only position radius's fallback, session 15)."""


def calibration_config(preset: str, seed: int, seconds: float) -> dict[str, Any]:
    """The simulator config of a calibration walk."""
    return {"preset": preset, "calibration": True, "seed": seed, "seconds": seconds}


def crowd_overrides(preset: str, items: list[str]) -> dict[str, float]:
    """``--crowd NAME=VALUE`` items as a dict, each checked against the preset's
    ``CrowdParams`` (the field's name and range); the error names the field."""
    from pydantic import ValidationError

    from rgbw_service.sim.config import CrowdParams, SimConfig

    fields = sorted(CrowdParams.model_fields)
    out: dict[str, float] = {}
    for item in items:
        name, text = split_override("--crowd", item, fields, out)
        try:
            out[name] = float(text)
        except ValueError:
            raise InputError(f"--crowd {name}: expected a number, got {text!r}") from None
    base = SimConfig.model_validate({"preset": preset}).crowd.model_dump()
    try:
        CrowdParams.model_validate({**base, **out})
    except ValidationError as e:
        err = e.errors()[0]
        where = ".".join(str(x) for x in err["loc"]) or "crowd"
        raise InputError(f"--crowd {where}: {err['msg']}") from None
    return out


def scene_name(
    preset: str, n: int, seed: int, seconds: float, crowd: dict[str, float], outsiders: int = 0
) -> str:
    """The directory name of one scene in ``--workdir``."""
    tag = "".join(f"-{k}{v:g}" for k, v in sorted(crowd.items()))
    tag += f"-outsiders{outsiders}" if outsiders else ""
    return f"scene-{preset}-{n}-{seed}-{seconds:g}s{tag}"


def crowd_block(preset: str, crowd: dict[str, float]) -> dict[str, Any] | None:
    """The preset's whole crowd block with the ``--crowd`` overrides (None: no override)."""
    from rgbw_service.sim import SimConfig

    if not crowd:
        return None
    return {**SimConfig.model_validate({"preset": preset}).crowd.model_dump(), **crowd}


def scene_config(
    args: argparse.Namespace, people: int, seed: int, crowd: dict[str, Any] | None
) -> dict[str, Any]:
    """The simulator config of one scene (``crowd``: the whole crowd block, or None;
    ``args.outsiders`` when the experiment has that flag)."""
    scene: dict[str, Any] = {"preset": args.preset, "people": people, "seed": seed}
    scene["seconds"] = args.seconds
    if getattr(args, "outsiders", 0):
        scene["outsiders"] = args.outsiders
    if crowd is not None:
        scene["crowd"] = crowd
    return scene


def check_per_seed(args: argparse.Namespace, crowd: dict[str, Any] | None) -> None:
    """Every calibration walk and scene the run will simulate, checked before the first one
    (InputError naming the flag that set a bad field)."""
    from rgbw_service.experiments.args import check_sim

    calib_flags = {"seed": "--calib-offset (+ --seeds)", "seconds": "--calib-seconds"}
    scene_flags = {"people": "--people", "seed": "--seeds", "seconds": "--seconds"}
    scene_flags["outsiders"] = "--outsiders"
    for seed in args.seeds:
        walk = calibration_config(args.preset, args.calib_offset + seed, args.calib_seconds)
        check_sim(walk, calib_flags)
        for n in args.people:
            check_sim(scene_config(args, n, seed, crowd), scene_flags)


def calibration_walk(workdir: Path, preset: str, seed: int, seconds: float) -> Recording:
    """Calibration walk ``seed`` in ``workdir`` (``calib-PRESET-SEED``), simulated if missing."""
    from rgbw_service.sim import SimConfig, simulate

    directory = workdir / f"calib-{preset}-{seed}"
    if not (directory / "stream.msgpack").is_file():
        simulate(SimConfig.model_validate(calibration_config(preset, seed, seconds)), directory)
    return Recording(directory)


def simulated_scene(
    workdir: Path,
    args: argparse.Namespace,
    people: int,
    seed: int,
    crowd: dict[str, float],
) -> Recording:
    """One scene in ``workdir`` (:func:`scene_name`), simulated if missing."""
    from rgbw_service.sim import SimConfig, simulate

    outsiders = getattr(args, "outsiders", 0)
    directory = workdir / scene_name(args.preset, people, seed, args.seconds, crowd, outsiders)
    if not directory.exists():
        config = scene_config(args, people, seed, crowd_block(args.preset, crowd))
        simulate(SimConfig.model_validate(config), directory)
    return Recording(directory)


def refuse_tuning_seeds(args: argparse.Namespace) -> None:
    """``--seeds`` among :data:`TUNING_SEEDS` without ``--allow-tuning-seeds``: InputError."""
    bad = TUNING_SEEDS & set(args.seeds)
    if bad and not args.allow_tuning_seeds:
        raise InputError(
            f"--seeds: {sorted(bad)} were used for tuning; pass --allow-tuning-seeds to use them"
        )


def add_per_seed_arguments(
    p: argparse.ArgumentParser, *, people: Sequence[int], seeds: Sequence[int]
) -> None:
    """``--people``, ``--seeds``, ``--seconds``, ``--preset``, ``--calib-offset``,
    ``--calib-seconds``, ``--crowd``, ``--workdir`` and ``--allow-tuning-seeds``."""
    listed = " ".join(map(str, people))
    p.add_argument(
        "--people",
        type=int,
        nargs="+",
        default=list(people),
        help=f"crowd sizes, one row each (default: {listed})",
    )
    p.add_argument(
        "--seeds",
        type=int,
        nargs="+",
        default=list(seeds),
        help=f"scene seeds, one scene per seed and crowd size (default: "
        f"{' '.join(map(str, seeds))}; the tuning seeds 1-9 and 500-503 need "
        "--allow-tuning-seeds)",
    )
    p.add_argument("--seconds", type=float, default=40.0, help="scene length, s (default 40)")
    p.add_argument(
        "--preset",
        choices=("indoor", "outdoor"),
        default="indoor",
        help="simulator preset (default: indoor)",
    )
    p.add_argument(
        "--calib-offset",
        type=int,
        default=50_000,
        help="each scene seed S gets its own radio model, fitted on the calibration walk of seed "
        "S + this offset (default 50000); the other experiments take one --calibration-seed",
    )
    p.add_argument(
        "--calib-seconds",
        "--calibration-seconds",
        dest="calib_seconds",
        type=float,
        default=120.0,
        help="length of each seed's calibration walk, s (default 120; --calibration-seconds as "
        "for the other experiments)",
    )
    p.add_argument(
        "--crowd",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override a field of the preset's crowd model for the scenes (repeatable; e.g. "
        "repulse_a=6; see docs/simulator.md)",
    )
    p.add_argument("--workdir", type=Path, default=None, help="keep recordings (and models) here")
    p.add_argument(
        "--allow-tuning-seeds",
        action="store_true",
        help="accept the seeds the parameters were tuned on (their scores are not held-out)",
    )
