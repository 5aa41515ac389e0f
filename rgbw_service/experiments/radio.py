"""``rgbw experiment fig2`` and ``fig8``: the W pipeline's radius and localization errors.

Both fit the radio model on one simulated calibration walk (one person with a phone walking the
whole area, §6.1) and evaluate it on crowd sessions simulated with *other* seeds: nothing is
reported on the data a model was fitted on. Recordings and the model are cached in
``--workdir`` (default: a temporary directory).
"""

from __future__ import annotations

import argparse
import json
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rgbw_service.cli import plugins
from rgbw_service.experiments.args import (
    add_scene_arguments,
    check_calibration_walk,
    check_distinct,
    check_plot,
    check_sim,
    json_safe,
)
from rgbw_service.radio.model import ModelParams, RadioModel, fit_model, load_model
from rgbw_service.radio.samples import LabelledSamples, labelled_samples
from rgbw_service.radio.study import PAPER_FIG2_MEAN_M, STAGES, fig2_numbers, fig8_numbers
from rgbw_service.recording.reader import Recording

STEP_LABELS = {
    "closed-trilateration": "closed form + trilateration",
    "corrected-trilateration": "corrected + trilateration",
    "rings": "ring images",
    "rings-current": "rings + noise detection (current time)",
    "full": "rings + noise detection (temporal)",
}


@dataclass(frozen=True)
class Setup:
    model: RadioModel
    calibration: Recording
    tests: tuple[Recording, ...]


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_scene_arguments(p, people=10, seconds=60.0, seeds=(21, 22, 23), calibration_seconds=600.0)
    p.add_argument("--no-grid", dest="grid", action="store_false", help="fixed SVM C and γ")
    p.add_argument("--workdir", type=Path, default=None, help="cache of recordings and model")
    p.add_argument("--plot", type=Path, default=None, help="draw the figure to this file")
    p.add_argument("--json", action="store_true", help="print the numbers as JSON")


def _simulate(out: Path, **kw: Any) -> Recording:
    from rgbw_service.sim import SimConfig, simulate

    if not (out / "stream.msgpack").is_file():
        simulate(SimConfig(**kw), out)
    return Recording(out)


def prepare(args: argparse.Namespace, workdir: Path) -> Setup:
    """Simulate (or reuse) the calibration walk and the crowd sessions; fit (or reuse) the model."""
    check_args(args)
    cal_dir = (
        workdir / f"calib-{args.preset}-{args.calibration_seconds:g}s-seed{args.calibration_seed}"
    )
    cal = _simulate(
        cal_dir,
        preset=args.preset,
        calibration=True,
        seconds=args.calibration_seconds,
        seed=args.calibration_seed,
    )
    tests = tuple(
        _simulate(
            workdir / f"crowd-{args.preset}-{args.people}p-{args.seconds:g}s-seed{s}",
            preset=args.preset,
            people=args.people,
            seconds=args.seconds,
            seed=s,
        )
        for s in args.seeds
    )
    model_path = cal_dir / ("radio.model" if args.grid else "radio-nogrid.model")
    if model_path.is_file():
        model = load_model(model_path, cal.site)
    else:
        model = fit_model(cal.site, labelled_samples(cal), ModelParams(svc_grid=args.grid))
        model.save(model_path)
    return Setup(model, cal, tests)


def check_args(args: argparse.Namespace) -> None:
    """Refuse bad arguments before the calibration walk is simulated (InputError naming the
    flag): the simulator configs it will build, repeated or shared seeds, ``--plot``."""
    check_distinct("--seeds", args.seeds)
    check_calibration_walk(args)
    flags = {"people": "--people", "seconds": "--seconds", "seed": "--seeds"}
    for s in args.seeds:
        cfg = {"preset": args.preset, "people": args.people, "seconds": args.seconds, "seed": s}
        check_sim(cfg, flags)
    check_plot(args.plot)


def _workdir(args: argparse.Namespace) -> tuple[Path, tempfile.TemporaryDirectory[str] | None]:
    if args.workdir is not None:
        args.workdir.mkdir(parents=True, exist_ok=True)
        return args.workdir, None
    tmp = tempfile.TemporaryDirectory(prefix="rgbw-radio-")
    return Path(tmp.name), tmp


def _config(args: argparse.Namespace) -> dict[str, Any]:
    return {
        "preset": args.preset,
        "people": args.people,
        "seconds": args.seconds,
        "seeds": list(args.seeds),
        "calibration_seconds": args.calibration_seconds,
        "calibration_seed": args.calibration_seed,
        "svc_grid": args.grid,
    }


# -- fig2 -------------------------------------------------------------------------------------
def run_fig2(args: argparse.Namespace) -> int:
    check_args(args)
    workdir, tmp = _workdir(args)
    try:
        setup = prepare(args, workdir)
        test = LabelledSamples.concat([labelled_samples(r) for r in setup.tests])
        res = fig2_numbers(setup.model, setup.calibration.site, test)
    finally:
        if tmp is not None:
            tmp.cleanup()
    res["config"] = _config(args)
    if args.json:
        print(json.dumps(json_safe(res)))
    else:
        print(f"Fig. 2 — radius error (estimate − truth, m) on {res['readings']} held-out readings")
        print(f"{'stage':<16}{'n':>7}{'mean':>8}{'median':>8}{'MAE':>7}{'>1.5m':>7}{'paper':>7}")
        for st in STAGES:
            s = res["stages"][st]
            o = s["overall"]
            print(
                f"{st:<16}{o['n']:>7}{o['mean']:>8.2f}{o['median']:>8.2f}{s['mae_m']:>7.2f}"
                f"{o['outlier_share']:>7.2f}{PAPER_FIG2_MEAN_M[st]:>7.1f}"
            )
        print("per true-distance bin: mean (median) error, m")
        bins = res["stages"]["closed_form"]["bins"]
        print(f"{'stage':<16}" + "".join(f"{b['lo_m']:>5g}–{b['hi_m']:<5g}" for b in bins))
        for st in STAGES:
            cells = [
                f"{b['mean']:>5.1f}({b['median']:.1f})" if b["n"] else f"{'–':>11}"
                for b in res["stages"][st]["bins"]
            ]
            print(f"{st:<16}" + "".join(f"{c:>11}" for c in cells))
    if args.plot is not None:
        _plot_fig2(res, args.plot)
    return 0


def _plot_fig2(res: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), sharey=True)
    for ax, st in zip(axes, STAGES, strict=True):
        bins = res["stages"][st]["bins"]
        xs = [0.5 * (b["lo_m"] + b["hi_m"]) for b in bins]
        ax.errorbar(
            xs,
            [b["median"] for b in bins],
            yerr=[
                [b["median"] - b["q25"] for b in bins],
                [b["q75"] - b["median"] for b in bins],
            ],
            fmt="o",
            capsize=4,
            label="median, 25–75 %",
        )
        ax.plot(xs, [b["mean"] for b in bins], "r+", ms=10, label="mean")
        ax.axhline(PAPER_FIG2_MEAN_M[st], color="gray", ls="--", label="paper mean")
        ax.axhline(0, color="k", lw=0.5)
        ax.set_title(f"{st} (mean {res['stages'][st]['overall']['mean']:.2f} m)")
        ax.set_xlabel("true distance (m)")
    axes[0].set_ylabel("radius error (m)")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# -- fig8 -------------------------------------------------------------------------------------
def run_fig8(args: argparse.Namespace) -> int:
    check_args(args)
    workdir, tmp = _workdir(args)
    try:
        setup = prepare(args, workdir)
        res = fig8_numbers(setup.model, setup.tests)
    finally:
        if tmp is not None:
            tmp.cleanup()
    res["config"] = _config(args)
    if args.json:
        print(json.dumps(json_safe(res)))
    else:
        print("Fig. 8 — W-only localization error per device-frame, held-out crowd sessions")
        print(f"{'step':<42}{'mean':>7}{'median':>8}{'coverage':>10}{'common':>8}")
        for step, s in res["steps"].items():
            print(
                f"{STEP_LABELS[step]:<42}{s['mean_m']:>7.2f}{s['median_m']:>8.2f}"
                f"{s['coverage']:>10.3f}{s['common_mean_m']:>8.2f}"
            )
        print(
            f"paper, full pipeline: {res['paper_full_m']} m; 'common' = the "
            f"{res['common_device_frames']} device-frames every step localizes"
        )
    if args.plot is not None:
        _plot_fig8(res, args.plot)
    return 0


def _plot_fig8(res: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = list(res["steps"])
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.bar(range(len(steps)), [res["steps"][s]["mean_m"] for s in steps], color="tab:blue")
    ax.axhline(res["paper_full_m"], color="gray", ls="--", label="paper, full pipeline")
    ax.set_xticks(range(len(steps)), [STEP_LABELS[s] for s in steps], rotation=20, ha="right")
    ax.set_ylabel("mean localization error (m)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


plugins.experiment(
    plugins.Entry(
        "fig2", "radius error per stage and distance (paper Fig. 2)", add_arguments, run_fig2
    )
)
plugins.experiment(
    plugins.Entry(
        "fig8", "W-only localization error per pipeline step (Fig. 8)", add_arguments, run_fig8
    )
)
