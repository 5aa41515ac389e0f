"""Radio model: RBF arrays equal scikit-learn, classifier beats chance, file round trip."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import msgpack
import numpy as np
import pytest
from sklearn.metrics import roc_auc_score

from rgbw_service.errors import ModelError
from rgbw_service.radio.model import ModelParams, RadioModel, fit_model, load_model
from rgbw_service.radio.rbf import fit_classifier, fit_regressor
from rgbw_service.radio.samples import device_sequences
from rgbw_service.radio.synthetic import synthetic_walk
from rgbw_service.site.default import default_site
from rgbw_service.site.model import Site

PARAMS = ModelParams(svc_grid=False, max_train=600, lags=3)


@lru_cache(maxsize=1)
def _fitted() -> tuple[Site, RadioModel]:
    site = default_site()
    train = synthetic_walk(site, seconds=150, seed=1)
    return site, fit_model(site, train, PARAMS)


def test_rbf_arrays_equal_sklearn() -> None:
    rng = np.random.default_rng(0)
    X = rng.normal(size=(200, 5)) * [1, 2, 3, 4, 5] + 7
    y = (X[:, 0] + 0.3 * X[:, 1] ** 2 > 9).astype(int)
    m, svc = fit_classifier(X, y, C=2.0)
    assert svc is not None
    Z = (X - m.mean) / m.scale
    assert np.allclose(m.decision(X), svc.decision_function(Z), atol=1e-9)
    assert np.array_equal(m.decision(X) > 0, svc.predict(Z) == 1)
    r, svr = fit_regressor(X[:, :1], np.sin(X[:, 0]), C=5.0)
    assert np.allclose(r.decision(X[:, :1]), svr.predict((X[:, :1] - r.mean) / r.scale), atol=1e-9)
    const, none = fit_classifier(X, np.ones(200, dtype=int))
    assert none is None and np.all(const.decision(X) > 0)


def test_classifier_beats_chance_on_held_out_walk() -> None:
    site, model = _fitted()
    test = synthetic_walk(site, seconds=80, seed=7)
    d = test.true_radius(site)
    rh = model.correct_all(model.closed_form(test.rss))
    for temporal in (True, False):
        scores = np.full_like(rh, np.nan)
        for _, idx in device_sequences(test):
            X = model.features(test.t[idx], rh[idx], temporal=temporal)
            scores[idx] = model.noise_scores(X, temporal=temporal)
        aucs = []
        for j in range(len(site.antennas)):
            ok = np.isfinite(rh[:, j])
            y = np.abs(rh[ok, j] - d[ok, j]) > 1.5
            assert 0 < y.sum() < y.size
            aucs.append(roc_auc_score(y, scores[ok, j]))
        # chance is 0.5 for every antenna; measured ≈ 0.6–0.9 per antenna
        assert min(aucs) > 0.55 and float(np.mean(aucs)) > 0.68, (temporal, aucs)


def test_correction_and_bounds_shapes() -> None:
    _site, model = _fitted()
    r = np.array([1.0, 3.0, 6.0])
    assert model.correct("A1", r).shape == (3,)
    lo, hi = model.bounds("A1", model.correct("A1", r))
    assert lo.shape == hi.shape == (3,)
    rh = model.correct("A1", r)
    assert np.all(lo <= rh) and np.all(rh <= hi) and np.all(lo >= 0)
    with pytest.raises(Exception, match="antenna"):
        model.correct("A9", r)


def test_model_file_round_trip(tmp_path: Path) -> None:
    site, model = _fitted()
    path = tmp_path / "radio.model"
    model.save(path)
    back = load_model(path, site)
    assert back.site_id == site.site and back.antenna_ids == site.antenna_ids
    assert back.params == model.params
    x = np.linspace(0.5, 10, 7)
    for a in site.antenna_ids:
        assert np.allclose(back.correct(a, x), model.correct(a, x))
        for mode in ("none", "current", "temporal"):
            assert np.allclose(back.bounds(a, x, mode)[1], model.bounds(a, x, mode)[1])
    test = synthetic_walk(site, seconds=10, seed=3)
    rh = model.correct_all(model.closed_form(test.rss))
    X = model.features(test.t, rh, temporal=True)
    assert np.allclose(back.noise_scores(X, temporal=True), model.noise_scores(X, temporal=True))
    assert np.array_equal(back.ref_rss_, model.ref_rss_, equal_nan=True)


def test_model_file_refused_for_another_site(tmp_path: Path) -> None:
    _site, model = _fitted()
    path = tmp_path / "radio.model"
    model.save(path)
    other = default_site(site="hall")
    with pytest.raises(ModelError, match="fitted for site 'lab'"):
        load_model(path, other)
    assert load_model(path, default_site()).site_id == "lab"  # same geometry: accepted
    shifted = default_site(size=9.0)
    with pytest.raises(ModelError, match="fingerprint"):
        load_model(path, shifted)


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda d: d.update(schema="rgbw.radio-model/0"), "schema"),
        (lambda d: d.pop("a"), "a: field required"),
        (lambda d: d["b"].update(data=b"\x00" * 3), "b.data: expected 32 bytes"),
        (lambda d: d["params"].update(lags="four"), "params.lags: expected int"),
        (lambda d: d["noise"]["temporal"].pop(), "list of 4 machines"),
    ],
)
def test_malformed_model_file_is_refused(tmp_path: Path, mutate, message: str) -> None:  # type: ignore[no-untyped-def]
    site, model = _fitted()
    path = tmp_path / "radio.model"
    model.save(path)
    data = msgpack.unpackb(path.read_bytes(), raw=False)
    mutate(data)
    path.write_bytes(msgpack.packb(data, use_bin_type=True))
    with pytest.raises(ModelError, match=message):
        load_model(path, site)


def test_garbage_model_file_is_refused(tmp_path: Path) -> None:
    site, _ = _fitted()
    path = tmp_path / "x.model"
    path.write_bytes(b"\x80\x04\x95not msgpack at all")  # a pickle header
    with pytest.raises(ModelError):
        load_model(path, site)
    with pytest.raises(ModelError, match="cannot read"):
        load_model(tmp_path / "missing.model", site)


def test_a_file_that_is_not_msgpack_says_why(tmp_path: Path) -> None:
    """msgpack's FormatError has no text: the reason was an empty ``()``."""
    from rgbw_service.errors import ModelError
    from rgbw_service.site.default import default_site

    path = tmp_path / "m.rgbw"
    path.write_bytes(b"\xc1")  # the one byte msgpack never uses
    with pytest.raises(ModelError, match=r"not a msgpack model file \(FormatError\)"):
        load_model(path, default_site())
