"""Live self-calibration: what is collected, when a refit starts, and the swap."""

from __future__ import annotations

import threading
from typing import Any

import numpy as np

from rgbw_service.radio.samples import LabelledSamples
from rgbw_service.serve.selfcal import SelfCalibration
from rgbw_service.site.default import default_site
from rgbw_service.site.model import Site
from rgbw_service.stream.frames import FrameBundle
from rgbw_service.wire.codec import PersonOut, RssSample

MASK = np.zeros((120, 160), dtype=bool)


def _frame(t: int, devices: list[str], ages: tuple[int, ...] = (50,)) -> FrameBundle:
    rss = tuple(
        RssSample(t - a, d, {"A1": -60.0, "A2": -70.0, "A9": -50.0}) for d in devices for a in ages
    )
    return FrameBundle(t=t, camera="cam0", mask=MASK, rss=tuple(sorted(rss, key=lambda s: s.t)))


def test_only_single_person_single_device_moments_are_labelled() -> None:
    sc = SelfCalibration(default_site(), lambda m: None)
    one = [PersonOut(2.0, 3.0)]
    two = [PersonOut(2.0, 3.0), PersonOut(5.0, 5.0)]
    assert sc.observe(_frame(1000, ["d1"]), two) == 0
    assert sc.observe(_frame(1000, ["d1", "d2"]), one) == 0
    assert sc.observe(_frame(1000, ["d1"], ages=(50, 900)), one) == 1  # 900 ms: too old
    assert sc.observe(_frame(1066, ["d1"], ages=(116,)), one) == 0  # the same sample again
    assert sc.collector.counters["reading: unknown antenna"] == 1  # A9 checked at the boundary
    got = sc.collector.samples()
    assert len(got) == 1 and np.allclose(got.xy, [[2.0, 3.0]])


def test_refit_when_ready_and_the_model_is_handed_over() -> None:
    models: list[Any] = []
    fitted = threading.Event()
    calls: list[int] = []

    def fake_fit(site: Site, samples: LabelledSamples) -> str:
        calls.append(len(samples))
        fitted.set()
        return f"model-{len(samples)}"

    now = [0.0]
    sc = SelfCalibration(
        default_site(),
        models.append,
        min_samples=20,
        min_cells=4,
        refit_every_s=60,
        fit=fake_fit,
        clock=lambda: now[0],
    )
    t = 10_000
    for _ in range(10):  # 10 samples in one cell: not ready
        t += 200
        sc.observe(_frame(t, ["d1"]), [PersonOut(1.5, 1.5)])
    assert not sc.ready and not sc.maybe_refit()
    for i in range(20):  # spread over 4+ cells
        t += 200
        sc.observe(_frame(t, ["d1"]), [PersonOut(1.5 + (i % 5), 1.5 + (i % 3))])
    assert sc.ready and sc.maybe_refit()
    sc.join(5)
    assert models == ["model-30"] and calls == [30]
    assert not sc.maybe_refit()  # too soon
    now[0] = 61.0
    assert sc.maybe_refit()
    sc.join(5)
    assert sc.snapshot()["selfcal:refits"] == 2


def test_a_failed_refit_keeps_the_model() -> None:
    def broken(site: Site, samples: LabelledSamples) -> None:
        raise ValueError("singular")

    models: list[Any] = []
    sc = SelfCalibration(default_site(), models.append, min_samples=1, min_cells=1, fit=broken)
    sc.observe(_frame(1000, ["d1"]), [PersonOut(1.0, 1.0)])
    assert sc.maybe_refit()
    sc.join(5)
    assert models == [] and sc.counters["refit_errors"] == 1


def test_collector_stays_bounded_between_refits() -> None:
    """One person who never covers enough cells for a refit: the labelled samples are kept in
    the window of ``max_samples`` and the collector does not grow past twice that."""
    sc = SelfCalibration(default_site(), lambda m: None, max_samples=10)
    one = [PersonOut(2.0, 3.0)]
    for k in range(100):
        assert sc.observe(_frame(1000 + 200 * k, ["d1"]), one) == 1
    assert len(sc._kept) == 10 and len(sc.collector) <= 20
    assert sc.collector.counters["reading: unknown antenna"] == 100  # counts carried over
    assert not sc.maybe_refit()  # one cell: not ready


def test_the_refit_log_says_the_new_model_s_w_only_radius(caplog: Any) -> None:
    from types import SimpleNamespace

    from rgbw_service.radio.position_radius import PositionRadius

    pr = PositionRadius(m=2.75, quantile=0.95, samples=400, folds=5, median_m=1.1)
    for model, said in ((SimpleNamespace(position_radius_=pr), "2.75 m"), ("m", "not measured")):
        sc = SelfCalibration(
            default_site(),
            lambda m: None,
            min_samples=1,
            min_cells=1,
            fit=lambda s, x, model=model: model,
        )
        sc.observe(_frame(1000, ["d1"]), [PersonOut(1.0, 1.0)])
        caplog.clear()
        assert sc.maybe_refit()
        sc.join(5)
        assert "refitted the radio model on 1 samples (1 cells)" in caplog.text
        assert f"W-only position radius {said}" in caplog.text
