"""Scene: determinism, ordering, phones, occlusion, foreground degradation, CLI, recording."""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from rgbw_service.cli.main import main
from rgbw_service.errors import InputError
from rgbw_service.recording.reader import Recording, TruthRow
from rgbw_service.sim import META_SCHEMA, SimConfig, SimItem, clean_masks, generate, simulate
from rgbw_service.site.camera import person_rects
from rgbw_service.site.default import default_site
from rgbw_service.wire.codec import FgFrame, RssSample

SITE = default_site()
_CHUNK = r"^[A-Za-z0-9_][A-Za-z0-9_.:\-]*$"


@pytest.fixture(scope="module")
def scene() -> list[SimItem]:
    return list(generate(SimConfig(seconds=12.0, seed=4)))


def test_same_seed_same_bytes_other_seed_other_bytes(tmp_path: Path) -> None:
    cfg = SimConfig(seconds=3.0, seed=7, people=12)
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    simulate(cfg, a)
    simulate(cfg, b)
    simulate(cfg.model_copy(update={"seed": 8}), c)
    for name in ("stream.msgpack", "truth.csv", "site.json", "meta.json"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    assert (a / "stream.msgpack").read_bytes() != (c / "stream.msgpack").read_bytes()


def test_items_are_time_ordered_and_frames_on_the_clock(scene: list[SimItem]) -> None:
    cfg = SimConfig(seconds=12.0, seed=4)
    ts = [i.t for i in scene]
    assert ts == sorted(ts)
    frames = [i for i in scene if isinstance(i, FgFrame)]
    assert [f.t for f in frames] == [cfg.frame_time(k) for k in range(cfg.n_frames)]
    assert all(f.mask.shape == (120, 160) and f.mask.dtype == bool for f in frames)
    rss = [i for i in scene if isinstance(i, RssSample)]
    assert rss and max(s.t for s in rss) < cfg.end_time
    for s in rss:
        assert s.rss and set(s.rss) <= set(SITE.antenna_ids)
        assert all(float(v).is_integer() and -100.0 <= v <= -10.0 for v in s.rss.values())


def test_truth_rows_are_people_in_the_area_per_frame(scene: list[SimItem]) -> None:
    rows = [i for i in scene if isinstance(i, TruthRow)]
    by_t: dict[int, list[TruthRow]] = defaultdict(list)
    for r in rows:
        by_t[r.t].append(r)
        g = SITE.ground
        assert g.x_min <= r.x < g.x_max and g.y_min <= r.y < g.y_max
    assert set(by_t) == {i.t for i in scene if isinstance(i, FgFrame)}
    for rs in by_t.values():
        assert len({r.person for r in rs}) == len(rs)


def test_device_ids_look_like_macs_or_idfas(scene: list[SimItem]) -> None:
    import re

    devices = {i.device for i in scene if isinstance(i, RssSample)}
    assert len(devices) >= 8
    mac = re.compile(r"^[0-9A-F]{2}(:[0-9A-F]{2}){5}$")
    idfa = re.compile(r"^[0-9A-F]{8}-[0-9A-F]{4}-4[0-9A-F]{3}-[89AB][0-9A-F]{3}-[0-9A-F]{12}$")
    assert all(mac.match(d) or idfa.match(d) for d in devices)
    assert all(re.match(_CHUNK, d) for d in devices)


@pytest.mark.parametrize("fraction", [0.0, 0.5, 1.0])
def test_w_fraction_is_honoured(fraction: float) -> None:
    items = list(generate(SimConfig(seconds=1.0, fps=5.0, w_fraction=fraction, seed=3)))
    first = [i for i in items if isinstance(i, TruthRow) and i.t == items[0].t]
    with_phone = sum(r.device is not None for r in first)
    assert with_phone == round(fraction * len(first))
    heard = {i.device for i in items if isinstance(i, RssSample)}
    assert heard <= {r.device for r in items if isinstance(r, TruthRow) and r.device}
    assert (len(heard) == 0) == (fraction == 0.0)


def test_each_phone_samples_at_2_to_5_hz(scene: list[SimItem]) -> None:
    times: dict[str, list[int]] = defaultdict(list)
    for i in scene:
        if isinstance(i, RssSample):
            times[i.device].append(i.t)
    rates = [
        (len(v) - 1) / ((v[-1] - v[0]) / 1000.0) for v in times.values() if v[-1] - v[0] > 8000
    ]
    assert len(rates) >= 6
    assert all(1.8 <= r <= 5.2 for r in rates), rates
    assert max(rates) - min(rates) > 0.8, "rates differ between phones"
    gaps = np.diff(next(iter(times.values())))
    assert gaps.std() > 0, "intervals are jittered"


def test_people_occlude_each_other(scene: list[SimItem]) -> None:
    rows = [i for i in scene if isinstance(i, TruthRow)]
    by_t: dict[int, list[TruthRow]] = defaultdict(list)
    for r in rows:
        by_t[r.t].append(r)
    cam = SITE.camera()
    occluded = []
    for rs in by_t.values():
        rects, vis = person_rects(cam, SITE.person, np.array([[r.x, r.y] for r in rs]))
        area = (rects[:, 2] - rects[:, 0]) * (rects[:, 3] - rects[:, 1])
        for i in np.flatnonzero(vis):
            best = 0.0
            for j in np.flatnonzero(vis):
                if i != j:
                    iw = min(rects[i, 2], rects[j, 2]) - max(rects[i, 0], rects[j, 0])
                    ih = min(rects[i, 3], rects[j, 3]) - max(rects[i, 1], rects[j, 1])
                    best = max(best, max(iw, 0) * max(ih, 0) / area[i])
            occluded.append(best > 0.3)
    assert float(np.mean(occluded)) >= 0.5


def test_foreground_is_degraded_clean_silhouettes() -> None:
    cfg = SimConfig(seconds=3.0, seed=4)
    noisy = [i for i in generate(cfg) if isinstance(i, FgFrame)]
    clean = list(clean_masks(cfg))
    assert [f.t for f in clean] == [f.t for f in noisy]
    c = np.stack([f.mask for f in clean])
    n = np.stack([f.mask for f in noisy])
    assert c.any(axis=(1, 2)).all(), "people are visible in every frame"
    iou = (c & n).sum() / (c | n).sum()
    assert 0.4 < iou < 0.95, iou
    assert (n & ~c).sum() > 0.05 * c.sum(), "shadows, speckle and false blobs add pixels"
    assert (c & ~n).sum() > 0.01 * c.sum(), "holes remove pixels"
    # silhouettes are bodies, not the dictionary's rectangles: heads are narrower than torsos
    assert c.mean() < 0.5


def test_given_site_must_match_antennas() -> None:
    with pytest.raises(InputError):
        next(generate(SimConfig(antennas=4), site=default_site(antennas=2)))
    item = next(generate(SimConfig(antennas=2, seconds=1.0), site=default_site(antennas=2)))
    assert isinstance(item, FgFrame)


def test_cli_writes_a_valid_recording(tmp_path: Path) -> None:
    out = tmp_path / "rec"
    code = main(
        [
            "simulate",
            "--seconds",
            "2",
            "--people",
            "5",
            "--antennas",
            "2",
            "--seed",
            "1",
            "--preset",
            "outdoor",
            "-o",
            str(out),
        ]
    )
    assert code == 0
    rec = Recording(out)
    assert rec.site.antenna_ids == ("A1", "A2")
    kinds: dict[str, int] = defaultdict(int)
    for _, _, msg in rec.messages():
        kinds[type(msg).__name__] += 1
    assert kinds["FgFrame"] == 30 and kinds["RssSample"] > 10
    frames = list(rec.truth_frames())
    assert len(frames) == 30 and all(len(f.person) >= 3 for f in frames)
    meta = json.loads((out / "meta.json").read_text())
    assert meta["schema"] == META_SCHEMA and meta["config"]["preset"] == "outdoor"
    assert SimConfig.model_validate(meta["config"]) == SimConfig(
        seconds=2, people=5, antennas=2, seed=1, preset="outdoor"
    )


def test_cli_rejects_bad_arguments(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "--people", "0", "-o", str(tmp_path / "x")]) == 2
    assert "--people" in capsys.readouterr().err


def _hires_site(path: Path, antennas: int = 3) -> Path:
    """The default site with its camera at 320 × 240 (same pose) and ``antennas`` antennas."""
    from rgbw_service.site.camera import pinhole_P

    base = default_site(antennas=antennas)
    P = pinhole_P(
        x=-1.0, y=-1.0, z=3.0, yaw_deg=45.0, tilt_deg=42.0, hfov_deg=90.0, width=320, height=240
    )
    d = base.model_dump(mode="json")
    d["cameras"][0].update(width=320, height=240, P=P.tolist())
    path.write_text(json.dumps(d))
    return path


def test_cli_simulates_a_given_site(tmp_path: Path) -> None:
    site = _hires_site(tmp_path / "site.json")
    out = tmp_path / "rec"
    assert main(["simulate", "--site", str(site), "--seconds", "1", "-o", str(out)]) == 0
    rec = Recording(out)
    assert rec.site.camera().width == 320 and rec.site.antenna_ids == ("A1", "A2", "A3")
    masks = [m for _, _, m in rec.messages() if isinstance(m, FgFrame)]
    assert len(masks) == 15 and masks[0].mask.shape == (240, 320)
    assert any(m.mask.any() for m in masks)  # people are drawn at the site's resolution
    assert json.loads((out / "meta.json").read_text())["config"]["antennas"] == 3


def test_cli_site_and_antennas_must_agree(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    site = _hires_site(tmp_path / "site.json")
    argv = ["simulate", "--site", str(site), "--antennas", "4", "-o", str(tmp_path / "x")]
    assert main(argv) == 2
    assert "--antennas: expected the 3 antennas of --site" in capsys.readouterr().err
    assert main(["simulate", "--site", str(tmp_path / "none.json"), "-o", str(tmp_path / "y")]) == 2
    assert "cannot read the site file" in capsys.readouterr().err
