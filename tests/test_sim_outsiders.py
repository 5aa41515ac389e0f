"""Phones heard from outside the area (``SimConfig.outsiders``, sim/outsiders.py)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from rgbw_service.cli.main import main
from rgbw_service.recording.reader import TruthRow
from rgbw_service.sim import SimConfig, generate
from rgbw_service.sim.config import OutsiderParams
from rgbw_service.sim.outsiders import ID_BASE, Outsiders, _outside
from rgbw_service.sim.radio import RadioChannel
from rgbw_service.site.default import default_site
from rgbw_service.wire.codec import FgFrame, RssSample


def _scene(outsiders: int) -> tuple[list[FgFrame], list[TruthRow], dict[str, list[RssSample]]]:
    frames, truth, rss = [], [], {}
    for item in generate(SimConfig(people=6, seconds=8.0, fps=5.0, seed=4, outsiders=outsiders)):
        if isinstance(item, FgFrame):
            frames.append(item)
        elif isinstance(item, TruthRow):
            truth.append(item)
        else:
            rss.setdefault(item.device, []).append(item)
    return frames, truth, rss


def test_outsiders_are_heard_and_change_nothing_else() -> None:
    f0, t0, r0 = _scene(0)
    f1, t1, r1 = _scene(8)
    # the crowd, its masks, its truth and its phones' every sample: the same
    assert t0 == t1
    assert all(np.array_equal(a.mask, b.mask) and a.t == b.t for a, b in zip(f0, f1, strict=True))
    assert all(r1[d] == samples for d, samples in r0.items())
    # eight more devices, heard, none of them in the truth
    extra = set(r1) - set(r0)
    assert len(extra) == 8 and not extra & {row.device for row in t1}
    assert all(len(r1[d]) > 10 for d in extra)
    # through a wall and from farther away: weaker than the crowd's phones
    inside = np.mean([v for d in r0 for s in r0[d] for v in s.rss.values()])
    outside = np.mean([v for d in extra for s in r1[d] for v in s.rss.values()])
    assert outside < inside - 5.0
    # the merged stream stays in capture-time order (frames, truth and samples alike)
    cfg = SimConfig(people=6, seconds=8.0, fps=5.0, seed=4, outsiders=8)
    times = [item.t for item in generate(cfg)]
    assert times == sorted(times)


def test_outsiders_stay_in_their_band_and_walk() -> None:
    site = default_site()
    channel = RadioChannel(site, SimConfig().radio, np.random.default_rng(0))
    p = OutsiderParams(near_m=2.0, far_m=5.0, standing=0.0)
    out = Outsiders(site, channel, p, 20, seed=3, now_ms=0.0)
    start = out.xy.copy()
    for _ in range(600):  # 40 s
        out.step(1.0 / 15.0)
        d = _outside(site.ground, out.xy)
        assert np.all((d >= 2.0) & (d <= 5.0))
    assert np.median(np.hypot(*(out.xy - start).T)) > 1.0
    assert list(out.ids) == list(range(ID_BASE, ID_BASE + 20))
    assert out.radio.extra_loss_db == 6.0 and channel.extra_loss_db == 0.0
    assert np.array_equal(out.radio.rss0, channel.rss0)  # the same true channel


def test_bad_settings_are_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(ValidationError, match="must be 0 on a calibration walk"):
        SimConfig(calibration=True, outsiders=3)
    with pytest.raises(ValidationError, match=r"near_m \(6.0\) must not exceed far_m \(3.0\)"):
        OutsiderParams(near_m=6.0, far_m=3.0)
    assert main(["simulate", "--calibration", "--outsiders", "2", "-o", str(tmp_path / "a")]) == 2
    assert "--outsiders: not with --calibration" in capsys.readouterr().err
    assert main(["simulate", "--outsiders", "501", "-o", str(tmp_path / "b")]) == 2
    assert "--outsiders: input should be less than or equal to 500 (got 501)" in (
        capsys.readouterr().err
    )


def test_meta_json_says_how_many(tmp_path: Path) -> None:
    out = tmp_path / "rec"
    argv = ["simulate", "--people", "2", "--seconds", "0.4", "--outsiders", "3", "-o", str(out)]
    assert main(argv) == 0
    meta = json.loads((out / "meta.json").read_text(encoding="utf-8"))
    assert meta["config"]["outsiders"] == 3
