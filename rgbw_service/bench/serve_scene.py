"""The scene of ``rgbw bench serve`` and ``rgbw bench gil``: a simulated calibration walk, a
crowd and its fitted model (cached in the work directory), the publishing schedule with extra
devices, retimed and looped, and per-daemon copies of the site."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rgbw_service.recording.reader import Recording
from rgbw_service.wire import codec, keys


@dataclass(frozen=True)
class Prepared:
    site: Path
    model: Path
    recording: Path
    calibration: Path


def _rgbw(*args: str) -> None:
    subprocess.run([sys.executable, "-m", "rgbw_service.cli.main", *args], check=True)


def prepare(
    workdir: Path, *, people: int, seconds: float, seed: int, outsiders: int = 0
) -> Prepared:
    """Simulate a calibration walk and a crowd, fit the radio model (cached in ``workdir``,
    under names that hold every setting they were made with, so a rerun with other settings
    does not reuse them). ``outsiders``: phones heard from outside the area, simulated with
    the crowd (``rgbw simulate --outsiders``)."""
    calib, model = workdir / f"calib-{seed + 1000}", workdir / f"model-{seed + 1000}.rgbw"
    crowd = workdir / f"crowd-{people}-{seconds:g}s-seed{seed}"
    if outsiders:
        crowd = crowd.with_name(f"{crowd.name}-outsiders{outsiders}")
    if not (calib / "stream.msgpack").exists():
        _rgbw(
            "simulate",
            "--calibration",
            "--seed",
            str(seed + 1000),
            "--seconds",
            "120",
            "-o",
            str(calib),
        )
    if not model.exists():
        _rgbw("calibrate", str(calib), "-o", str(model))
    if not (crowd / "stream.msgpack").exists():
        _rgbw(
            "simulate",
            "--people",
            str(people),
            "--seed",
            str(seed),
            "--seconds",
            str(seconds),
            *(("--outsiders", str(outsiders)) if outsiders else ()),
            "-o",
            str(crowd),
        )
    return Prepared(site=crowd / "site.json", model=model, recording=crowd, calibration=calib)


def schedule(
    rec: Recording, *, extra_devices: int, rate_hz: float, seed: int
) -> Iterator[tuple[int, str, bytes]]:
    """The recording's records plus extra devices' RSS, in time order: ``(t, key, bytes)``."""
    rng = np.random.default_rng(seed)
    site = rec.site
    ants = site.antenna_ids
    records = [(p["t"], k, codec.pack(p)) for _, k, p in rec.iter_raw()]
    if not records:
        return
    t0, t1 = records[0][0], records[-1][0]
    extra: list[tuple[int, str, bytes]] = []
    period = 1000.0 / rate_hz
    for i in range(extra_devices):
        dev = f"02:00:00:{i // 65536:02x}:{(i // 256) % 256:02x}:{i % 256:02x}"
        t = t0 + rng.uniform(0, period)
        while t < t1:
            rss = {a: float(np.round(rng.uniform(-95, -65))) for a in ants}
            s = codec.RssSample(t=int(t), device=dev, rss=rss)
            extra.append((int(t), keys.rss(site.site, dev), codec.encode(s)))
            t += period * rng.uniform(0.8, 1.2)
    merged = sorted(records + extra, key=lambda e: e[0])
    yield from merged


def retimed(items: list[tuple[int, str, bytes]], start_ms: int) -> list[tuple[int, str, bytes]]:
    """Capture times shifted so that the first record is at ``start_ms`` (about when it will be
    published), as a live camera and live phones would stamp them."""
    if not items:
        return items
    off = start_ms - items[0][0]
    out = []
    for t, key, data in items:
        p = codec.unpack(data)
        p["t"] = t + off
        out.append((t + off, key, codec.pack(p)))
    return out


def looped(
    items: list[tuple[int, str, bytes]], minutes: float | None
) -> Iterator[tuple[int, str, bytes]]:
    """The schedule, repeated with times shifted by its span until ``minutes`` have passed."""
    yield from items
    if minutes is None or not items:
        return
    span = items[-1][0] - items[0][0] + 67
    total = minutes * 60_000
    k = 1
    while k * span < total:
        for t, key, data in items:
            p = codec.unpack(data)
            p["t"] = t + k * span
            yield t + k * span, key, codec.pack(p)
        k += 1


def site_copy(prep: Prepared, k: int, workdir: Path) -> tuple[Path, str, Path]:
    """A copy of the site with the id suffixed by ``k`` (one daemon per copy) and a radio
    model fitted for it on the same calibration walk (models are tied to their site)."""
    from rgbw_service.radio.model import fit_model
    from rgbw_service.radio.samples import labelled_samples
    from rgbw_service.site.model import load_site

    site = load_site(prep.site)
    name = f"{site.site}{k}"
    copy = site.model_copy(update={"site": name})
    path = workdir / f"site-{name}.json"
    path.write_text(copy.to_json())
    model = workdir / f"{prep.model.stem}-{name}.rgbw"
    if not model.exists():
        fit_model(copy, labelled_samples(Recording(prep.calibration))).save(model)
    return path, name, model
