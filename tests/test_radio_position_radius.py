"""The W-only position radius: measured by K-fold at fitting time, kept in the model file
(``rgbw.radio-model/2``; version 1 files still read), published as the radio payload's
``error_m`` (docs/radio.md, "The W-only position")."""

from __future__ import annotations

import dataclasses
import logging
from functools import lru_cache
from pathlib import Path
from typing import Any

import msgpack
import numpy as np
import pytest

from rgbw_service.errors import InputError, ModelError
from rgbw_service.radio.model import ModelParams, RadioModel, fit_model, load_model
from rgbw_service.radio.position_radius import (
    DEFAULT_RADIUS_M,
    PositionRadius,
    measure_position_radius,
    radius_m,
    w_only_errors,
)
from rgbw_service.radio.synthetic import synthetic_walk
from rgbw_service.recording.reader import Recording
from rgbw_service.serve.engine import TrackingEngine, build_engine
from rgbw_service.site.default import default_site
from rgbw_service.site.model import Site
from rgbw_service.stream.frames import FrameBundle
from rgbw_service.wire.codec import RssSample

PARAMS = ModelParams(svc_grid=False, max_train=600, lags=3, radius_folds=4)
GOLDEN = Path(__file__).parent / "data" / "golden_scene"


@lru_cache(maxsize=1)
def _walk() -> tuple[Site, Any]:
    site = default_site()
    return site, synthetic_walk(site, seconds=120, seed=5)


@lru_cache(maxsize=1)
def _fitted() -> RadioModel:
    site, walk = _walk()
    return fit_model(site, walk, PARAMS)


def test_the_radius_is_the_95th_percentile_of_the_folds_held_out_errors() -> None:
    site, walk = _walk()
    pr = _fitted().position_radius_
    assert pr is not None and (pr.quantile, pr.folds) == (0.95, 4)
    # by hand: time blocks, a model fitted without each, its positions on that block only
    blocks = np.array_split(np.argsort(walk.t, kind="stable"), 4)
    errors = []
    for k, block in enumerate(blocks):
        train = np.sort(np.concatenate([b for j, b in enumerate(blocks) if j != k]))
        index = np.arange(len(walk))
        m = fit_model(
            site, walk.subset(np.isin(index, train)), dataclasses.replace(PARAMS, radius_folds=0)
        )
        errors.append(w_only_errors(site, m, walk.subset(np.isin(index, block))))
    e = np.concatenate(errors)
    assert pr.samples == e.size > 0.8 * len(walk)  # nearly every sample gets a position
    assert pr.m == pytest.approx(float(np.quantile(e, 0.95)))
    assert pr.median_m == pytest.approx(float(np.median(e)))
    assert 0.5 < pr.median_m < pr.m < 6.0  # metres, inside the 8 m site


def test_only_the_newest_samples_take_part(monkeypatch: pytest.MonkeyPatch) -> None:
    site, walk = _walk()
    monkeypatch.setattr("rgbw_service.radio.position_radius.MAX_SAMPLES", 200)
    pr = measure_position_radius(site, walk, PARAMS, folds=2)
    newest = walk.subset(np.isin(np.arange(len(walk)), np.argsort(walk.t, kind="stable")[-200:]))
    assert pr is not None and pr == measure_position_radius(site, newest, PARAMS, folds=2)
    assert pr.samples <= 200


def test_held_out_errors_are_larger_than_those_on_the_fitted_samples() -> None:
    # why K-fold: the model's own walk flatters it (here by 0.1–0.4 m at the 95th percentile)
    site, walk = _walk()
    pr = _fitted().position_radius_
    assert pr is not None
    in_sample = float(np.quantile(w_only_errors(site, _fitted(), walk), 0.95))
    assert pr.m > in_sample


def test_not_measured_with_no_folds_or_too_few_samples(caplog: pytest.LogCaptureFixture) -> None:
    site, walk = _walk()
    assert (
        fit_model(site, walk, dataclasses.replace(PARAMS, radius_folds=0)).position_radius_ is None
    )
    short = walk.subset(np.arange(len(walk)) < 60)  # enough to fit, not for 4 folds
    with caplog.at_level(logging.INFO):
        m = fit_model(site, short, PARAMS)
    assert m.position_radius_ is None
    assert "W-only position radius not measured" in caplog.text
    assert radius_m(m) == radius_m(None) == DEFAULT_RADIUS_M
    with pytest.raises(InputError, match="folds: expected an integer ≥ 2"):
        measure_position_radius(site, walk, PARAMS, folds=1)


def test_a_fold_that_cannot_be_fitted_leaves_no_radius_and_the_fit_whole(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    site, walk = _walk()
    real = RadioModel.fit
    calls = []

    def fit(self: RadioModel, site: Site, samples: Any) -> RadioModel:
        calls.append(len(samples))
        if len(calls) == 3:  # the second fold's model
            raise InputError("antenna A1: correction: expected readings, got none")
        return real(self, site, samples)

    monkeypatch.setattr(RadioModel, "fit", fit)
    with caplog.at_level(logging.INFO):
        m = fit_model(site, walk, PARAMS)  # call 1: the model itself; 2, 3, ...: the folds
    assert m.antenna_ids == site.antenna_ids and m.position_radius_ is None
    assert "fold 2 of 4: antenna A1" in caplog.text


@pytest.mark.parametrize("folds", [1, -1, 2.5, True])
def test_params_refuse_a_bad_number_of_folds(folds: Any) -> None:
    with pytest.raises(InputError, match=r"ModelParams\.radius_folds: expected 0 \(not measured\)"):
        ModelParams(radius_folds=folds)


def test_the_model_file_keeps_the_radius(tmp_path: Path) -> None:
    site, _ = _walk()
    path = tmp_path / "m.rgbw"
    _fitted().save(path)
    data = msgpack.unpackb(path.read_bytes(), raw=False)
    assert data["schema"] == "rgbw.radio-model/2" and data["params"]["radius_folds"] == 4
    back = load_model(path, site)
    assert back.position_radius_ == _fitted().position_radius_
    assert back.params == _fitted().params and radius_m(back) == _fitted().position_radius_.m  # type: ignore[union-attr]
    unmeasured = fit_model(site, _walk()[1], dataclasses.replace(PARAMS, radius_folds=0))
    unmeasured.save(path)
    assert msgpack.unpackb(path.read_bytes(), raw=False)["position_radius"] is None
    assert load_model(path, site).position_radius_ is None


def test_a_version_1_file_is_read_without_a_radius() -> None:
    site = Recording(GOLDEN / "recording").site
    data = msgpack.unpackb((GOLDEN / "model.json").read_bytes(), raw=False)
    assert data["schema"] == "rgbw.radio-model/1" and "position_radius" not in data
    m = load_model(GOLDEN / "model.json", site)
    assert m.position_radius_ is None and m.params.radius_folds == 0
    assert radius_m(m) == DEFAULT_RADIUS_M


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda d: d.pop("position_radius"), r"position_radius: field required \(a map or nil\)"),
        (lambda d: d.update(position_radius=3.2), "position_radius: expected a map or nil"),
        (lambda d: d["position_radius"].update(m=-1.0), r"position_radius\.m: expected a positive"),
        (lambda d: d["position_radius"].pop("folds"), r"position_radius\.folds: field required"),
        (lambda d: d["position_radius"].update(quantile=1.5), r"quantile: expected a share"),
        (lambda d: d["position_radius"].update(folds=1), "folds ≥ 2, got 100"),
        (lambda d: d["position_radius"].update(m="3"), r"position_radius\.m: expected float"),
        (lambda d: d["params"].pop("radius_folds"), r"params\.radius_folds: field required"),
        (lambda d: d.update(schema="rgbw.radio-model/3"), "expected 'rgbw.radio-model/2' or"),
    ],
)
def test_a_bad_radius_in_the_file_is_refused_by_name(
    tmp_path: Path, mutate: Any, message: str
) -> None:
    site, _ = _walk()
    path = tmp_path / "m.rgbw"
    _fitted().save(path)
    data = msgpack.unpackb(path.read_bytes(), raw=False)
    data["position_radius"]["samples"] = 100
    mutate(data)
    path.write_bytes(msgpack.packb(data, use_bin_type=True))
    with pytest.raises(ModelError, match=message):
        load_model(path, site)


def test_the_radio_payload_says_the_model_s_radius() -> None:
    site = Recording(GOLDEN / "recording").site
    engine = build_engine(site, method="ring-only", model=GOLDEN / "model.json")
    assert isinstance(engine, TrackingEngine)
    cam = site.camera(None)
    mask = np.zeros((cam.height, cam.width), dtype=bool)
    t = 1_750_000_000_000

    def radio_at(k: int) -> float:
        s = RssSample(t + 1000 * k - 5, "p", dict.fromkeys(site.antenna_ids, -60.0 - k))
        engine.process(FrameBundle(t + 1000 * k, cam.id, mask, (s,)))
        [r] = engine.radio_positions()
        return r.error_m

    assert radio_at(0) == DEFAULT_RADIUS_M  # the golden model is a version-1 file
    model = engine.w.w.model
    model.position_radius_ = PositionRadius(
        m=2.75, quantile=0.95, samples=400, folds=5, median_m=1.1
    )
    assert radio_at(1) == 2.75  # read at every frame: a self-calibrated model's own radius


def test_calibrate_prints_the_radius_and_refuses_one_fold(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from rgbw_service.cli.main import main
    from rgbw_service.sim import SimConfig, simulate

    walk = simulate(SimConfig(calibration=True, seconds=60.0, fps=5.0, seed=3), tmp_path / "w")
    out = tmp_path / "m.rgbw"
    argv = ["calibrate", str(walk), "-o", str(out), "--no-grid", "--lags", "1"]
    assert main(argv) == 0
    line = capsys.readouterr().out.splitlines()[-1]
    pr = load_model(out, Recording(walk).site).position_radius_
    assert pr is not None and pr.folds == 5
    assert line == (
        f"  W-only position radius: {pr.m:.2f} m holds 95% of {pr.samples} positions not fitted "
        f"on (5 folds; median error {pr.median_m:.2f} m)"
    )
    assert main([*argv, "--force", "--radius-folds", "0"]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == (
        "  W-only position radius: not measured (--radius-folds 0); the model says 3.5 m"
    )
    assert load_model(out, Recording(walk).site).position_radius_ is None
    assert main([*argv, "--force", "--radius-folds", "1"]) == 2
    assert capsys.readouterr().err == (
        "rgbw calibrate: error: --radius-folds: expected 0 (not measured) or an integer ≥ 2, "
        "got 1\n"
    )


def test_area_coverage_counts_the_1_m_cells_the_walk_visited() -> None:
    from rgbw_service.radio.samples import LabelledSamples, area_coverage

    site = default_site()  # 8 × 8 m: 64 cells of 1 m
    xy = np.array([[0.1, 0.1], [0.9, 0.2], [7.99, 7.99], [3.5, 4.5], [8.5, 1.0], [-0.1, 2.0]])
    n = len(xy)
    s = LabelledSamples(
        site.antenna_ids, np.arange(n, dtype=np.int64), ("d",) * n, np.zeros((n, 4)), xy
    )
    assert area_coverage(s, site.ground) == (3, 64)  # two points in one cell; two outside
    assert area_coverage(s, site.ground, cell_m=4.0) == (3, 4)


def test_calibrate_warns_about_a_walk_that_covers_little_of_the_area(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from rgbw_service.cli.main import main
    from rgbw_service.sim import SimConfig, simulate

    walk = simulate(SimConfig(calibration=True, seconds=12.0, fps=5.0, seed=4), tmp_path / "w")
    assert main(["calibrate", str(walk), "-o", str(tmp_path / "m"), "--no-grid"]) == 0
    out, err = capsys.readouterr()
    line = next(x for x in out.splitlines() if "walk coverage" in x)
    covered = int(line.split()[2])
    assert line == f"  walk coverage: {covered} of the area's 64 1 m cells ({covered / 64:.0%})"
    assert covered < 32 and "rgbw calibrate: warning: the walk covers only" in err
