"""The numerical core as a library: estimator contract, atomic fits, clear errors on bad input."""

from __future__ import annotations

import pickle
from typing import Any

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.exceptions import NotFittedError
from sklearn.utils.validation import check_is_fitted

from rgbw_service.errors import InputError, ModelError
from rgbw_service.localize.baselines import asp, o_lasso, rgbw_asp
from rgbw_service.localize.build import build_dictionary
from rgbw_service.localize.cascade import CascadeLocalizer, cascade
from rgbw_service.localize.completion import rgbw_complete
from rgbw_service.localize.detect import extract_detections
from rgbw_service.localize.dictionary import Dictionary
from rgbw_service.localize.localizer import Params
from rgbw_service.localize.observation import Observation, make_observation
from rgbw_service.localize.rings import FixedWidthBounds
from rgbw_service.radio.features import temporal_features
from rgbw_service.radio.model import ModelParams, RadioModel, fit_model
from rgbw_service.radio.samples import LabelledSamples
from rgbw_service.radio.synthetic import synthetic_walk
from rgbw_service.site.default import default_site
from rgbw_service.site.model import Site

PARAMS = ModelParams(svc_grid=False, max_train=200, lags=2)


@pytest.fixture(scope="module")
def fitted() -> tuple[Site, LabelledSamples, RadioModel]:
    site = default_site()
    train = synthetic_walk(site, seconds=40, seed=1)
    return site, train, fit_model(site, train, PARAMS)


@pytest.fixture(scope="module")
def small() -> Dictionary:
    return build_dictionary(
        default_site(step=0.5), FixedWidthBounds(1.0), ring_weight=0.2, fill=1.0
    )


def _obs(d: Dictionary) -> Observation:
    F = np.zeros(d.foreground.shape, bool)
    F[40:80, 60:70] = True
    return make_observation(d, F)


def _replace(s: LabelledSamples, **kw: Any) -> LabelledSamples:
    parts: dict[str, Any] = {"antennas": s.antennas, "t": s.t, "device": s.device, "rss": s.rss}
    parts["xy"] = s.xy
    parts.update(kw)
    return LabelledSamples(**parts)


# -- the estimator contract -------------------------------------------------------------------
def test_radio_model_clones_like_an_estimator(fitted: tuple[Any, Any, RadioModel]) -> None:
    _, _, model = fitted
    assert model.get_params() == {"params": PARAMS}
    twin = clone(model)
    assert twin.params == PARAMS and twin.site_id_ is None  # parameters only, unfitted
    with pytest.raises(ModelError, match="not fitted"):
        twin.antenna_ids  # noqa: B018
    other = ModelParams(lags=1)
    assert RadioModel().set_params(params=other).params is other
    with pytest.raises(ValueError, match=r"Invalid parameter 'lags' for estimator"):
        RadioModel().set_params(lags=3)
    with pytest.raises(TypeError):
        RadioModel(a_=np.ones(4))  # type: ignore[call-arg]
    back = pickle.loads(pickle.dumps(model))
    X = np.zeros((1, 2 * 4 * PARAMS.lags))
    np.testing.assert_array_equal(
        back.noise_scores(X, temporal=True), model.noise_scores(X, temporal=True)
    )


def test_check_is_fitted_tells_a_fitted_radio_model(fitted: tuple[Any, Any, RadioModel]) -> None:
    """The dataclass declares the fitted attributes as empty placeholders, which made
    sklearn's ``check_is_fitted`` take an unfitted model for a fitted one."""
    with pytest.raises(NotFittedError):
        check_is_fitted(RadioModel())
    with pytest.raises(NotFittedError):
        check_is_fitted(clone(fitted[2]))
    check_is_fitted(fitted[2])


def test_cascade_localizer_clones_like_an_estimator() -> None:
    est = CascadeLocalizer(noise=0.1, min_support=0.2, solver="reference")
    assert est.get_params() == {"noise": 0.1, "min_support": 0.2, "solver": "reference"}
    twin = clone(est)
    assert twin.get_params() == est.get_params() and not hasattr(twin, "coef_")
    assert est.set_params(noise=0.3).noise == 0.3
    with pytest.raises(ValueError, match=r"Invalid parameter 'rings' for estimator"):
        est.set_params(rings="device")


# -- a failed fit changes nothing -------------------------------------------------------------
def test_failed_fit_leaves_the_model_as_it_was(
    fitted: tuple[Site, LabelledSamples, RadioModel],
) -> None:
    site, train, model = fitted
    deaf = _replace(train, rss=np.full_like(train.rss, np.nan))
    fresh = RadioModel(params=PARAMS)
    with pytest.raises(InputError, match="correction"):
        fresh.fit(site, deaf)
    with pytest.raises(ModelError, match="not fitted"):  # not a KeyError, not half fitted
        fresh.noise_scores(np.zeros((1, 16)), temporal=True)
    refit = pickle.loads(pickle.dumps(model))
    with pytest.raises(InputError, match="correction"):
        refit.fit(site, deaf)
    np.testing.assert_array_equal(refit.a_, model.a_)
    np.testing.assert_array_equal(refit.fill_, model.fill_)


# -- bad input, named ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"quantiles": (0.8, 0.2)}, r"ModelParams\.quantiles: expected \(lo, hi\)"),
        ({"correction_fit": "sideways"}, "ModelParams.correction_fit: expected 'inverse'"),
        ({"bound_k": 0}, "ModelParams.bound_k: expected an integer ≥ 1, got 0"),
        ({"max_train": 0}, "ModelParams.max_train: expected an integer ≥ 1"),
        ({"lags": 2.5}, "ModelParams.lags: expected an integer ≥ 1, got 2.5"),
        ({"noise_m": float("nan")}, "ModelParams.noise_m: expected a positive number, got nan"),
        ({"fingerprint_cell_m": 0.0}, "ModelParams.fingerprint_cell_m: expected a positive"),
        ({"svc_c": -1.0}, "ModelParams.svc_c: expected a positive number"),
        ({"min_half_width_m": -0.1}, "ModelParams.min_half_width_m: expected a number ≥ 0"),
        ({"seed": -1}, "ModelParams.seed: expected an integer ≥ 0"),
        ({"folds": 1}, "ModelParams.folds: expected an integer ≥ 2"),
    ],
)
def test_model_params_refuse_bad_values(kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(InputError, match=match):
        ModelParams(**kwargs)


def test_model_maps_refuse_wrong_shapes_and_non_finite_values(
    fitted: tuple[Any, Any, RadioModel],
) -> None:
    _, _, model = fitted
    with pytest.raises(InputError, match=r"rss: expected shape \(n, 4\).*got \(3, 7\)"):
        model.closed_form(np.zeros((3, 7)))
    with pytest.raises(InputError, match=r"r: expected shape \(n, 4\)"):
        model.correct_all(np.ones((3, 2)))
    with pytest.raises(InputError, match="r_hat: expected finite"):
        model.bounds("A1", np.array([2.0, np.nan]))
    with pytest.raises(InputError, match="X: expected finite features"):
        model.noise_scores(np.full((1, 16), np.nan), temporal=True)
    with pytest.raises(InputError, match=r"t: expected shape \(n,\)"):
        temporal_features(
            np.zeros((3, 1)), np.ones((3, 4)), lags=2, window_ms=3000, fill=np.ones(4), r_max=9.0
        )


def test_labelled_samples_refuse_bad_truth_rss_and_times(
    fitted: tuple[Site, LabelledSamples, RadioModel],
) -> None:
    _, train, _ = fitted
    xy = train.xy.copy()
    xy[3] = np.nan
    with pytest.raises(InputError, match="xy: expected finite"):
        _replace(train, xy=xy)
    rss = train.rss.copy()
    rss[3, 0] = np.inf
    with pytest.raises(InputError, match="rss: expected dBm"):
        _replace(train, rss=rss)
    with pytest.raises(InputError, match="t: expected integer capture times"):
        _replace(train, t=train.t / 1000.0)
    assert isinstance(_replace(train, rss=train.rss.tolist()).rss, np.ndarray)


@pytest.mark.parametrize(
    "call",
    [
        lambda d, o: cascade(d, o, min_support=2.0),
        lambda d, o: cascade(d, o, min_support=float("nan")),
        lambda d, o: asp(d, o, min_support=-0.5),
        lambda d, o: asp(d, o, noise=2.0),
        lambda d, o: o_lasso(d, o, noise=1.0),
        lambda d, o: rgbw_asp(d, o, noise=-0.1),
        lambda d, o: rgbw_complete(d, o, unit_at="nowhere"),  # type: ignore[arg-type]
        lambda d, o: rgbw_complete(d, o, min_support=1.5),
    ],
)
def test_sparse_methods_refuse_impossible_shares(small: Dictionary, call: Any) -> None:
    with pytest.raises(InputError, match=r"^(noise|min_support|unit_at): expected"):
        call(small, _obs(small))


def test_params_and_detections_refuse_bad_values(small: Dictionary) -> None:
    with pytest.raises(InputError, match="noise: expected a share"):
        Params(noise=5.0)
    with pytest.raises(InputError, match="min_support"):
        Params(min_support=-1.0)
    xy = small.foreground.xy
    with pytest.raises(InputError, match="occupancy: expected finite"):
        extract_detections(xy, np.full(len(xy), np.nan))
    with pytest.raises(InputError, match="threshold"):
        extract_detections(xy, np.ones(len(xy)), threshold=float("nan"))
    F = np.zeros(small.foreground.shape, bool)
    with pytest.raises(InputError, match=r"device_positions: expected \(x, y\)"):
        make_observation(small, F, None, [("A1",)], device_positions=[(1.0,)])  # type: ignore[list-item]
    with pytest.raises(InputError, match="n_heard"):
        make_observation(small, F, n_heard=-1)
