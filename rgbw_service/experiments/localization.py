"""``rgbw experiment table1``, ``table2`` and ``fig7``: localization (paper §6.2).

Every run simulates (or reuses, in ``--workdir``) one calibration walk and fits the radio model
on it, then simulates crowd sessions with *other* seeds and scores every method on them at the
paper's 1 m threshold, micro-averaged over the seeds. ``--stride k`` scores every k-th frame
(the radio pipeline still sees every frame, so its temporal state is that of a live run).

Table 1 also reports recall and precision at 0.5 m, and a ``chance`` row that is not a method
but a measurement of the metric: as many points as there are people (the true count), drawn
uniformly over the crowd's extent (the truth's bounding box grown by 0.5 m) in every frame.
At about 1 person/m² a point within 1 m of *someone* is likely, so a method must beat this row
to show that it locates people rather than the crowd.
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rgbw_service.cli import plugins
from rgbw_service.cli.progress import Progress
from rgbw_service.errors import InputError
from rgbw_service.evaluation import iter_frames, match_frame, paired_truth
from rgbw_service.experiments.args import (
    add_extra_methods,
    add_scene_arguments,
    check_calibration_seed,
    check_calibration_walk,
    check_distinct,
    check_methods,
    check_plot,
    check_positive_int,
    check_sim,
    json_safe,
)
from rgbw_service.experiments.paper import PAPER_TABLE1, PAPER_TABLE2
from rgbw_service.localize.localizer import SparseLocalizer
from rgbw_service.methods.base import Localizer
from rgbw_service.methods.registry import available
from rgbw_service.recording.reader import Recording

CHANCE = "chance"
"""The diagnostic row of Table 1 (module text): not a method, it is given the true count."""
TABLE1_METHODS = (*PAPER_TABLE1, "cascade-device", "cascade-detected", "rgbw-complete")
"""The paper's Table 1 rows, then our RGB-W methods beyond it (no paper figure)."""
FIG7_METHODS = (
    "o-lasso",
    "scoop",
    "asp",
    "ring-only",
    "rgbw-asp",
    "cascade",
    "cascade-device",
    "rgbw-complete",
)
HALF_M = 0.5
"""The second, stricter threshold of Table 1, metres."""


def add_common(p: argparse.ArgumentParser, *, people: int = 12) -> None:
    add_scene_arguments(
        p, people=people, seconds=20.0, seeds=(31, 32, 33), calibration_seconds=300.0
    )
    p.add_argument(
        "--stride", type=int, default=5, help="score every k-th frame (default: %(default)s)"
    )
    p.add_argument("--workdir", type=Path, default=None, help="cache of recordings and model")
    p.add_argument("--json", action="store_true", help="print the numbers as JSON")


def _simulate(out: Path, **kw: Any) -> Recording:
    from rgbw_service.sim import SimConfig, simulate

    if not (out / "stream.msgpack").is_file():
        simulate(SimConfig(**kw), out)
    return Recording(out)


def calibration_model(args: argparse.Namespace, workdir: Path) -> Path:
    """Simulate the calibration walk and fit the radio model (cached); returns the model path."""
    from rgbw_service.radio.model import fit_model
    from rgbw_service.radio.modelfile import save_model
    from rgbw_service.radio.samples import labelled_samples

    check_calibration_seed(args.calibration_seed, args.seeds)
    tag = f"{args.preset}-{args.calibration_seconds:g}s-seed{args.calibration_seed}"
    path = workdir / f"model-{tag}.json"
    if not path.is_file():
        cal = _simulate(
            workdir / f"calib-{tag}",
            preset=args.preset,
            calibration=True,
            seconds=args.calibration_seconds,
            seed=args.calibration_seed,
        )
        save_model(fit_model(cal.site, labelled_samples(cal)), path)
    return path


def crowd(args: argparse.Namespace, workdir: Path, seed: int, **kw: Any) -> Recording:
    cfg: dict[str, Any] = {"preset": args.preset, "people": args.people, "seconds": args.seconds}
    cfg.update(kw)
    tag = "-".join(f"{k}{v:g}" if isinstance(v, float) else f"{k}{v}" for k, v in cfg.items())
    return _simulate(workdir / f"crowd-{tag}-seed{seed}", seed=seed, **cfg)


def score(
    recording: Recording, localizer: Localizer, stride: int, progress: Progress | None = None
) -> tuple[int, int, int, int]:
    """(true positives at 1 m, detections, people, true positives at 0.5 m) over every
    ``stride``-th frame."""
    tp = nd = nt = tp_half = 0
    for k, (fb, tf) in enumerate(paired_truth(iter_frames(recording), recording)):
        if k % stride:
            if isinstance(localizer, SparseLocalizer):
                if localizer.pipeline is not None:
                    localizer.observe(fb)  # keep the radio pipeline's temporal state
            else:
                localizer.localize(fb)
            continue
        det = localizer.localize(fb)
        m = match_frame(det, tf.xy)
        tp, nd, nt = tp + m.tp, nd + m.n_detections, nt + m.n_truth
        tp_half += match_frame(det, tf.xy, HALF_M).tp
        if progress is not None:
            progress.update(1)
    return tp, nd, nt, tp_half


def score_chance(
    recording: Recording, stride: int, seed: int, progress: Progress | None = None
) -> tuple[int, int, int, int]:
    """:func:`score` of the ``chance`` row (module text): N = the true count, uniform points."""
    rng = np.random.default_rng(seed)
    tp = nd = nt = tp_half = 0
    for k, tf in enumerate(recording.truth_frames()):
        if k % stride:
            continue
        truth = np.asarray(tf.xy, dtype=float).reshape(-1, 2)
        if len(truth):
            lo, hi = truth.min(axis=0) - HALF_M, truth.max(axis=0) + HALF_M
            det = rng.uniform(lo, hi, size=truth.shape)
        else:
            det = np.zeros((0, 2))
        m = match_frame(det, truth)
        tp, nd, nt = tp + m.tp, nd + m.n_detections, nt + m.n_truth
        tp_half += match_frame(det, truth, HALF_M).tp
        if progress is not None:
            progress.update(1)
    return tp, nd, nt, tp_half


def evaluate_methods(
    recs: list[Recording], model: Path, methods: tuple[str, ...], stride: int, label: str
) -> dict[str, dict[str, float]]:
    """Recall and precision (%) of each method, micro-averaged over the recordings."""
    reg = available()
    frames = sum(len(range(0, _n_frames(r), stride)) for r in recs)
    out: dict[str, dict[str, float]] = {}
    with Progress(frames * len(methods), label) as prog:
        for name in methods:
            if name not in reg and name != CHANCE:
                raise InputError(f"unknown localization method {name!r}")
            tot = np.zeros(4, dtype=np.int64)
            for i, rec in enumerate(recs):
                if name == CHANCE:
                    tot += np.array(score_chance(rec, stride, seed=i, progress=prog))
                    continue
                loc = reg[name].factory(rec.site, model if reg[name].needs_model else None)
                tot += np.array(score(rec, loc, stride, prog))
            tp, nd, nt, tp_half = (int(v) for v in tot)
            out[name] = {
                "recall": 100.0 * tp / max(nt, 1),
                "precision": 100.0 * tp / max(nd, 1),
                "recall_0.5m": 100.0 * tp_half / max(nt, 1),
                "precision_0.5m": 100.0 * tp_half / max(nd, 1),
                "family": "diagnostic" if name == CHANCE else reg[name].family,  # type: ignore[dict-item]
            }
    return out


def _n_frames(rec: Recording) -> int:
    return sum(1 for _ in rec.truth_frames()) or 1


def check_args(
    args: argparse.Namespace,
    *,
    people: Sequence[int],
    people_flag: str = "--people",
    w_fractions: Sequence[float] = (1.0,),
) -> None:
    """Refuse bad arguments before the calibration walk is simulated: the calibration walk's
    and every crowd session's simulator config (``people`` × ``w_fractions`` × ``--seeds``),
    ``--stride``, repeated seeds and ``--plot``."""
    check_positive_int("--stride", args.stride)
    check_distinct("--seeds", args.seeds)
    check_calibration_walk(args)
    flags = {"people": people_flag, "seconds": "--seconds", "seed": "--seeds"}
    flags["w_fraction"] = "--fractions"
    for n in people:
        for frac in w_fractions:
            for seed in args.seeds:
                cfg = {"preset": args.preset, "people": n, "seconds": args.seconds}
                check_sim({**cfg, "w_fraction": frac, "seed": seed}, flags)
    check_plot(getattr(args, "plot", None))


def _workdir(args: argparse.Namespace) -> tuple[Path, tempfile.TemporaryDirectory[str] | None]:
    if args.workdir is not None:
        args.workdir.mkdir(parents=True, exist_ok=True)
        return args.workdir, None
    tmp = tempfile.TemporaryDirectory(prefix="rgbw-loc-")
    return Path(tmp.name), tmp


def run_table1(args: argparse.Namespace) -> int:
    check_methods("--extra-methods", args.extra_methods, rows=(*TABLE1_METHODS, CHANCE))
    check_args(args, people=[args.people])
    wd, tmp = _workdir(args)
    try:
        model = calibration_model(args, wd)
        recs = [crowd(args, wd, s) for s in args.seeds]
        methods = (*TABLE1_METHODS, *args.extra_methods, CHANCE)
        res = evaluate_methods(recs, model, methods, args.stride, "table1")
    finally:
        if tmp is not None:
            tmp.cleanup()
    rows = [
        {
            "method": k,
            **v,
            "paper_recall": PAPER_TABLE1.get(k, (float("nan"),) * 2)[0],
            "paper_precision": PAPER_TABLE1.get(k, (float("nan"),) * 2)[1],
        }
        for k, v in res.items()
    ]
    if args.json:
        print(json.dumps(json_safe({"config": _cfg(args), "rows": rows}), indent=2))
        return 0
    print(f"Table 1 — {args.people} people, seeds {args.seeds}, {args.seconds:g} s")
    print(
        f"{'family':10s} {'method':16s} {'R 1 m':>7s} {'P 1 m':>7s}   "
        f"{'paper R':>7s} {'paper P':>7s}   {'R 0.5 m':>7s} {'P 0.5 m':>7s}"
    )
    for r in rows:
        print(
            f"{r['family']:10s} {r['method']:16s} {r['recall']:6.1f}% {r['precision']:6.1f}%   "
            f"{_pct(r['paper_recall'])} {_pct(r['paper_precision'])}   "
            f"{r['recall_0.5m']:6.1f}% {r['precision_0.5m']:6.1f}%"
        )
    return 0


def _pct(v: object) -> str:
    """A percentage in a 7-wide column; ``—`` where the paper has no figure (not ``nan%``)."""
    if not isinstance(v, (int, float)) or math.isnan(v):
        return f"{'—':>7s}"
    return f"{v:6.1f}%"


def run_table2(args: argparse.Namespace) -> int:
    check_distinct("--fractions", args.fractions)
    check_methods("--methods", args.methods)
    check_args(args, people=[args.people], w_fractions=args.fractions)
    wd, tmp = _workdir(args)
    rows = []
    try:
        model = calibration_model(args, wd)
        for frac in args.fractions:
            recs = [crowd(args, wd, s, w_fraction=frac) for s in args.seeds]
            res = evaluate_methods(
                recs, model, tuple(args.methods), args.stride, f"table2 {frac:.0%}"
            )
            paper = PAPER_TABLE2.get(round(frac, 1), (float("nan"), float("nan")))
            for name in args.methods:
                rows.append(
                    {
                        "w_fraction": frac,
                        "method": name,
                        **res[name],
                        "paper_recall": paper[0],
                        "paper_precision": paper[1],
                    }
                )
    finally:
        if tmp is not None:
            tmp.cleanup()
    if args.json:
        print(json.dumps(json_safe({"config": _cfg(args), "rows": rows}), indent=2))
        return 0
    print(f"Table 2 — {args.people} people, seeds {args.seeds} (paper: its cascade)")
    print(
        f"{'W-enabled':>9s} {'method':16s} {'recall':>7s} {'prec.':>7s}   "
        f"{'paper R':>7s} {'paper P':>7s}"
    )
    for r in rows:
        print(
            f"{r['w_fraction']:9.0%} {r['method']:16s} {r['recall']:6.1f}% "
            f"{r['precision']:6.1f}%   {_pct(r['paper_recall'])} {_pct(r['paper_precision'])}"
        )
    return 0


def run_fig7(args: argparse.Namespace) -> int:
    check_distinct("--counts", args.counts)
    check_methods("--extra-methods", args.extra_methods, rows=FIG7_METHODS)
    check_args(args, people=args.counts, people_flag="--counts")
    wd, tmp = _workdir(args)
    points: dict[str, list[dict[str, float]]] = {}
    try:
        model = calibration_model(args, wd)
        for n in args.counts:
            recs = [crowd(args, wd, s, people=n) for s in args.seeds]
            methods = (*FIG7_METHODS, *args.extra_methods)
            res = evaluate_methods(recs, model, methods, args.stride, f"fig7 {n} people")
            for k, v in res.items():
                points.setdefault(k, []).append({"people": n, **v})
    finally:
        if tmp is not None:
            tmp.cleanup()
    if args.plot is not None:
        _plot_fig7(points, args.plot)
    if args.json:
        print(json.dumps(json_safe({"config": _cfg(args), "points": points}), indent=2))
        return 0
    print(f"Fig. 7 — recall / precision against the number of people, seeds {args.seeds}")
    w = max([len("method"), *map(len, points)])  # the longest method name (a plugin's too)
    print(f"{'method':{w}s} " + " ".join(f"{n:>11d}" for n in args.counts))
    for k, pts in points.items():
        print(f"{k:{w}s} " + " ".join(f"{p['recall']:5.1f}/{p['precision']:5.1f}" for p in pts))
    return 0


def _plot_fig7(points: dict[str, list[dict[str, float]]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for k, pts in points.items():
        n = [p["people"] for p in pts]
        axes[0].plot(n, [p["recall"] for p in pts], marker="o", label=k)
        axes[1].plot(n, [p["precision"] for p in pts], marker="o", label=k)
    for ax, name in zip(axes, ("recall (%)", "precision (%)"), strict=True):
        ax.set_xlabel("number of people")
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _cfg(args: argparse.Namespace) -> dict[str, Any]:
    keep = (
        "preset",
        "people",
        "seconds",
        "seeds",
        "stride",
        "calibration_seconds",
        "calibration_seed",
    )
    return {k: getattr(args, k) for k in keep}


def _add_table2(p: argparse.ArgumentParser) -> None:
    add_common(p)
    p.add_argument(
        "--fractions",
        type=float,
        nargs="+",
        default=[1.0, 0.8, 0.6, 0.4, 0.2, 0.0],
        help="shares of the people who carry a phone, one column each (default: 1 0.8 … 0)",
    )
    p.add_argument(
        "--methods",
        nargs="+",
        default=["cascade", "rgbw-complete"],
        metavar="NAME",
        help="methods to sweep (default: cascade rgbw-complete; the paper's Table 2 is its "
        "cascade; any name rgbw eval --method knows, e.g. cascade-device or a plugin's)",
    )


def _add_fig7(p: argparse.ArgumentParser) -> None:
    add_common(p)
    p.add_argument(
        "--counts",
        type=int,
        nargs="+",
        default=[2, 4, 6, 8, 10, 12],
        help="crowd sizes, one column each (default: 2 4 6 8 10 12)",
    )
    p.add_argument("--plot", type=Path, default=None, help="draw the figure to this file")
    add_extra_methods(p)


def _add_table1(p: argparse.ArgumentParser) -> None:
    add_common(p)
    add_extra_methods(p)


plugins.experiment(
    plugins.Entry(
        "table1", "Table 1: recall and precision of every method", _add_table1, run_table1
    )
)
plugins.experiment(
    plugins.Entry(
        "table2", "Table 2: the cascade against the W-enabled share", _add_table2, run_table2
    )
)
plugins.experiment(
    plugins.Entry(
        "fig7", "Fig. 7: recall and precision against the number of people", _add_fig7, run_fig7
    )
)
