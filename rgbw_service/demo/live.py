"""``rgbw demo``: the product end to end on the embedded default, with no router and no hardware.

1. simulate a calibration walk and fit the radio model on it (``rgbw calibrate``);
2. simulate a crowded scene (another seed: the model never saw it);
3. open one in-process Zenoh peer session on loopback (multicast scouting off);
4. run the live service on it (fuser → localizer → tracker → identity → publishers);
5. replay the scene onto the session in real time, as cameras and phones would publish it;
6. a consumer on the same bus scores each occupancy message against the truth as it arrives and
   the console view shows people seen, devices heard, live recall and precision, latency
   percentiles and frames skipped;
7. at the end: the same scene scored offline (``rgbw eval``) beside the live score, the
   ground-truth and foreground pictures, and a snapshot laid out like the paper's Fig. 6.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from rgbw_service.demo.snapshot import draw_fig6
from rgbw_service.demo.view import LiveView
from rgbw_service.evaluation.localization import LocalizationTally
from rgbw_service.recording.reader import Recording, TruthFrame
from rgbw_service.serve.engine import build_engine, warm_up
from rgbw_service.serve.node import ServeNode
from rgbw_service.serve.replay import replay, retime_offset
from rgbw_service.serve.service import Service
from rgbw_service.stream.frames import FrameBundle
from rgbw_service.transport import ZenohPublisher, build_config, loopback_settings, open_session
from rgbw_service.transport._compat import undeclare
from rgbw_service.wire import codec, keys
from rgbw_service.wire.codec import PersonOut


@dataclass
class LiveScore:
    """What the consumer side of the demo has seen so far."""

    tally: LocalizationTally = field(default_factory=LocalizationTally)
    latency_ms: list[float] = field(default_factory=list)
    people_seen: int = 0
    with_device: int = 0
    lock: threading.Lock = field(default_factory=threading.Lock)


def _truth_by_t(rec: Recording) -> dict[int, TruthFrame]:
    return {f.t: f for f in rec.truth_frames()}


def _pct(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


def run_demo(
    workdir: Path,
    *,
    people: int = 10,
    seconds: float = 20.0,
    seed: int = 7,
    calib_seed: int = 1007,
    method: str = "cascade",
    out: Path | None = None,
    pictures: bool = True,
) -> dict[str, Any]:
    """Run the live demo; returns the final figures (also printed by the CLI). ``pictures``:
    draw them into ``out`` (needs matplotlib, the ``plot`` extra)."""
    from rgbw_service.cli.progress import Progress
    from rgbw_service.radio.model import fit_model
    from rgbw_service.radio.samples import labelled_samples
    from rgbw_service.sim import SimConfig, simulate

    out = out or workdir
    calib_dir, scene_dir, model_path = workdir / "calib", workdir / "scene", workdir / "model.rgbw"
    cal_cfg = SimConfig(calibration=True, seconds=120.0, seed=calib_seed)
    scene_cfg = SimConfig(people=people, seconds=seconds, seed=seed)
    print(f"1/4 simulating a calibration walk ({cal_cfg.seconds:g} s, seed {calib_seed}) ...")
    with Progress(cal_cfg.n_frames, "simulate") as p:
        simulate(cal_cfg, calib_dir, progress=p)
    print("2/4 fitting the radio model on it (rgbw calibrate) ...")
    calib = Recording(calib_dir)
    fit_model(calib.site, labelled_samples(calib)).save(model_path)
    print(f"3/4 simulating a crowded scene ({people} people, {seconds:g} s, seed {seed}) ...")
    with Progress(scene_cfg.n_frames, "simulate") as p:
        simulate(scene_cfg, scene_dir, progress=p)
    rec = Recording(scene_dir)
    site = rec.site
    truth = _truth_by_t(rec)
    offset = 0  # set just before the replay starts: latency must not include the set-up
    score = LiveScore()
    last: dict[str, Any] = {}
    view = LiveView()

    def on_output(frame: FrameBundle, people_out: list[PersonOut], now: int) -> None:
        last["frame"], last["people"] = frame, people_out

    engine = build_engine(site, method=method, model=model_path)
    warm_up(lambda: build_engine(site, method=method, model=model_path), site)
    settings = loopback_settings()
    print(
        f"4/4 live: replaying onto Zenoh (in-process peer on {settings.listen[0]}), "
        f"rgbw-serve with {method} + tracking + identity"
    )
    with open_session(build_config(settings)) as session:
        publisher = ZenohPublisher(session)
        service = Service(site, engine, publisher, on_output=on_output)

        def on_occupancy(sample: zenoh.Sample) -> None:
            received = time.time_ns() // 1_000_000
            t, _, ppl = codec.decode_occupancy(sample.payload.to_bytes())
            tf = truth.get(t - offset)
            det = np.array([[p.x, p.y] for p in ppl]).reshape(-1, 2)
            with score.lock:
                score.tally.add(det, tf.people_xy() if tf is not None else np.zeros((0, 2)))
                score.latency_ms.append(received - t)
                score.people_seen = len(ppl)
                score.with_device = sum(1 for p in ppl if p.device)

        sub = session.declare_subscriber(keys.occupancy(site.site), on_occupancy)
        with ServeNode(session, service, ident="demo"):
            service.start()
            stop = threading.Event()
            offset = retime_offset(rec)
            rp = threading.Thread(
                target=lambda: replay(rec, ZenohPublisher(session), offset_ms=offset),
                daemon=True,
            )
            rp.start()
            while rp.is_alive():
                rp.join(0.25)
                view.show(_lines(score, service, seconds))
            time.sleep(0.5)
            service.drain()
            time.sleep(0.3)
            stop.set()
            service.stop()
            view.show(_lines(score, service, seconds), force=True)
        undeclare(sub)
        publisher.close()
    return _finish(rec, method, model_path, score, service, last, out, draw=pictures)


def _share(v: float) -> str:
    """A share as a 6-wide percentage, ``—`` while undefined (nothing detected or no truth yet)."""
    return f"{'—':>6s}" if math.isnan(v) else f"{v:6.1%}"


def _lines(score: LiveScore, service: Service, seconds: float) -> list[str]:
    with score.lock:
        t = score.tally
        lat = list(score.latency_ms)
        seen, dev = score.people_seen, score.with_device
    c = service.snapshot()["counters"]
    return [
        f"frames {t.frames:5d}  people seen {seen:3d} ({dev} with a device)  devices heard "
        f"{c.get('rss_received', 0)} samples",
        f"live recall {_share(t.recall)}  precision {_share(t.precision)}  (1 m, vs truth)",
        f"latency p50 {_pct(lat, 50):6.1f} ms  p99 {_pct(lat, 99):6.1f} ms  "
        f"frames skipped {c.get('frames_skipped', 0)}  invalid {c.get('invalid', 0)}",
    ]


def _finish(
    rec: Recording,
    method: str,
    model_path: Path,
    score: LiveScore,
    service: Service,
    last: dict[str, Any],
    out: Path,
    draw: bool = True,
) -> dict[str, Any]:
    from rgbw_service.evaluation.runner import evaluate
    from rgbw_service.methods import registry
    from rgbw_service.serve.engine import EngineLocalizer

    # The same engine offline (what `rgbw eval --tracked temporal` prints), and the raw
    # detections of the localization method (`rgbw eval`).
    engine = build_engine(rec.site, method=method, model=model_path)
    offline = evaluate(rec, EngineLocalizer(engine), method=f"{method}+temporal").as_dict()
    raw = evaluate(rec, registry.build(method, rec.site, model_path), method=method).as_dict()
    pictures: list[str] = []
    if draw:
        out.mkdir(parents=True, exist_ok=True)
    frame = last.get("frame")
    if draw and frame is not None:
        tf = next((f for f in rec.truth_frames() if f.t == frame.t), None)
        engine_w = getattr(service.engine, "w", None)
        fw = getattr(engine_w, "last", None)
        ring = None if fw is None else np.asarray(fw.image)
        pictures.append(
            str(
                draw_fig6(
                    out / "snapshot_fig6.png",
                    rec.site,
                    mask=frame.mask,
                    ring_image=ring,
                    people=last.get("people", []),
                    truth_xy=None if tf is None else tf.people_xy(),
                    title=f"{method} at t={frame.t}",
                )
            )
        )
    if draw:
        pictures += _truth_and_foreground(rec, out)
    with score.lock:
        t = score.tally
        lat = list(score.latency_ms)
    snap = service.snapshot()
    counters = snap["counters"]
    return {
        "method": method,
        "live": {
            "frames": t.frames,
            "recall": t.recall,
            "precision": t.precision,
            "latency_ms": {"p50": _pct(lat, 50), "p99": _pct(lat, 99)},
            "frames_skipped": counters.get("frames_skipped", 0),
            "engine_ms": snap.get("engine_ms"),
            "service_latency_ms": snap.get("latency_ms"),
            "rss_delay_ms": snap.get("rss_delay_ms"),
        },
        "offline": offline,
        "offline_detections": raw,
        "pictures": pictures,
    }


def _truth_and_foreground(rec: Recording, out: Path) -> list[str]:
    """The ground-truth top view and the foreground masks of a few frames, as PNGs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rgbw_service.wire.codec import FgFrame

    frames = [m for _, _, m in rec.messages() if isinstance(m, FgFrame)]
    truth = {f.t: f for f in rec.truth_frames()}
    picks = [frames[i] for i in np.linspace(0, len(frames) - 1, 4).astype(int)]
    fig, axes = plt.subplots(2, len(picks), figsize=(3.2 * len(picks), 6.2))
    g = rec.site.ground
    for j, f in enumerate(picks):
        axes[0, j].imshow(f.mask, cmap="gray", interpolation="nearest")
        axes[0, j].set_title(f"foreground t={f.t % 100000}")
        axes[0, j].axis("off")
        tf = truth.get(f.t)
        ax = axes[1, j]
        if tf is not None:
            ax.scatter(tf.xy[:, 0], tf.xy[:, 1], c=tf.person % 20, cmap="tab20", s=30)
        ax.set_xlim(g.x_min, g.x_max)
        ax.set_ylim(g.y_min, g.y_max)
        ax.set_aspect("equal")
        ax.set_title("ground truth (top view)")
    fig.tight_layout()
    path = out / "truth_and_foreground.png"
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return [str(path)]
