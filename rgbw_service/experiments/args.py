"""Checks of the experiments' arguments, run before any scene is simulated (that takes minutes).

Each raises :class:`~rgbw_service.errors.InputError` naming the flag, what it expects and what
it got; the command then exits with code 2.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from rgbw_service.errors import InputError
from rgbw_service.jsonout import json_safe as json_safe


def add_scene_arguments(
    p: argparse.ArgumentParser,
    *,
    people: int,
    seconds: float,
    seeds: Sequence[int],
    calibration_seconds: float,
) -> None:
    """The flags of the crowd sessions and the calibration walk that table1/2, fig2/7/8
    simulate (table3 has its own: one calibration walk per seed)."""
    p.add_argument(
        "--preset",
        choices=("indoor", "outdoor"),
        default="indoor",
        help="simulator preset (default: %(default)s)",
    )
    p.add_argument(
        "--people",
        type=int,
        default=people,
        help="people in each crowd session (default: %(default)s)",
    )
    p.add_argument(
        "--seconds",
        type=float,
        default=seconds,
        help="length of each crowd session, s (default: %(default)g)",
    )
    p.add_argument(
        "--seeds",
        type=int,
        nargs="+",
        default=list(seeds),
        help=f"crowd seeds (default: {' '.join(map(str, seeds))})",
    )
    p.add_argument(
        "--calibration-seconds",
        type=float,
        default=calibration_seconds,
        help="length of the calibration walk the model is fitted on, s (default: %(default)g)",
    )
    p.add_argument(
        "--calibration-seed",
        type=int,
        default=2,
        help="seed of the calibration walk, not one of --seeds (default: %(default)s)",
    )


def check_sim(config: Mapping[str, Any], flags: Mapping[str, str]) -> None:
    """Refuse a simulator config that ``SimConfig`` would refuse, naming the flag that set
    each bad field (``flags``: field → flag), one line per problem."""
    from pydantic import ValidationError

    from rgbw_service.sim import SimConfig

    try:
        SimConfig.model_validate(dict(config))
    except ValidationError as e:
        lines = []
        for err in e.errors(include_url=False):
            field = str(err["loc"][0]) if err["loc"] else ""
            where = ".".join(str(x) for x in err["loc"][1:])
            flag = flags.get(field, field) + (f" {where}" if where else "")
            lines.append(f"{flag}: {err['msg']} (got {err.get('input')!r})")
        raise InputError("\n".join(lines)) from None


def check_distinct(flag: str, values: Sequence[Any]) -> None:
    """Refuse a value given twice (it would count its scenes twice in the averages)."""
    seen = [v for i, v in enumerate(values) if v in values[:i]]
    if seen:
        raise InputError(f"{flag}: expected distinct values, got {sorted(set(seen))} twice")


def check_methods(flag: str, names: Sequence[str], *, rows: Sequence[str] = ()) -> None:
    """Refuse a localization method the registry does not know (a plugin's included), one given
    twice, or one that is already among the experiment's own ``rows``."""
    from rgbw_service.methods import registry

    check_distinct(flag, names)
    for name in names:
        registry.get(name, flag=flag)
        if name in rows:
            raise InputError(f"{flag}: {name!r} is already one of this experiment's methods")


def add_extra_methods(p: argparse.ArgumentParser) -> None:
    """``--extra-methods``: more registered methods (e.g. a plugin's) scored beside the
    experiment's own."""
    p.add_argument(
        "--extra-methods",
        nargs="+",
        default=[],
        metavar="NAME",
        help="more localization methods to score beside the paper's (any name rgbw eval "
        "--method knows, a plugin's included; docs/localization.md)",
    )


def check_positive_int(flag: str, value: int) -> None:
    if value < 1:
        raise InputError(f"{flag}: expected an integer ≥ 1, got {value}")


def check_calibration_seed(calibration_seed: int, seeds: Sequence[int]) -> None:
    """The calibration walk must not share a seed with a scored session."""
    if calibration_seed in seeds:
        raise InputError(
            f"--calibration-seed: expected a seed that is not one of --seeds {list(seeds)}, "
            f"got {calibration_seed}"
        )


def check_calibration_walk(args: Any) -> None:
    """The calibration walk of ``args`` (``--preset``, ``--calibration-seconds``,
    ``--calibration-seed``, not one of ``--seeds``), as ``rgbw experiment table1 … fig8``
    simulate it."""
    check_calibration_seed(args.calibration_seed, args.seeds)
    config = {"preset": args.preset, "calibration": True, "seed": args.calibration_seed}
    config["seconds"] = args.calibration_seconds
    check_sim(config, {"seconds": "--calibration-seconds", "seed": "--calibration-seed"})


def check_plot(path: Path | None) -> None:
    """``--plot``: a format matplotlib writes, in a writable directory (None: no plot)."""
    if path is None:
        return
    from rgbw_service.cli.paths import check_file_to_write
    from rgbw_service.site.setup import check_plot_path

    check_plot_path(path)
    check_file_to_write(path, "--plot", "an image file")
