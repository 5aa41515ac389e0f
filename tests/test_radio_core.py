"""Radio core: Eq. 3, the power-regression correction, trilateration, fingerprinting."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rgbw_service.errors import InputError
from rgbw_service.radio.correction import apply_power_law, fit_power_law
from rgbw_service.radio.features import temporal_features
from rgbw_service.radio.fingerprint import knn_locate, reference_points
from rgbw_service.radio.pathloss import closed_form_radius, path_loss_rss
from rgbw_service.radio.trilateration import trilaterate


@pytest.mark.parametrize(
    ("rss", "rss0", "beta", "expected"),
    [
        (-55.0, -55.0, 3.5, 1.0),  # at the reference point r = r0
        (-90.0, -55.0, 3.5, 10.0),  # 35 dB below with β = 3.5: one decade
        (-75.0, -55.0, 2.0, 10.0),  # 20 dB with β = 2
        (-62.0, -55.0, 3.5, 10 ** (7 / 35)),  # 10^(0.2) ≈ 1.585
        (-45.0, -55.0, 2.5, 10 ** (-10 / 25)),  # stronger than rss0: inside 1 m
    ],
)
def test_eq3_hand_computed(rss: float, rss0: float, beta: float, expected: float) -> None:
    assert float(closed_form_radius(rss, rss0, beta)) == pytest.approx(expected, rel=1e-12)


def test_eq2_inverts_eq3() -> None:
    r = np.array([0.5, 1.0, 3.3, 12.0])
    assert np.allclose(closed_form_radius(path_loss_rss(r, -60.0, 3.0), -60.0, 3.0), r)


@pytest.mark.parametrize("method", ["inverse", "forward"])
@pytest.mark.parametrize(("a", "b"), [(1.3, 0.8), (0.7, 1.4), (2.0, 1.0)])
def test_correction_recovers_known_coefficients(method: str, a: float, b: float) -> None:
    rng = np.random.default_rng(0)
    d = rng.uniform(0.5, 10.0, 400)
    r = a * d**b * np.exp(rng.normal(0.0, 0.01, d.size))  # r = a d^b, 1 % noise
    a_hat, b_hat = fit_power_law(r, d, method=method)  # type: ignore[arg-type]
    assert a_hat == pytest.approx(a, rel=0.03)
    assert b_hat == pytest.approx(b, rel=0.03)
    assert np.allclose(apply_power_law(r, a_hat, b_hat), d, rtol=0.05)


def test_correction_resists_outliers() -> None:
    rng = np.random.default_rng(1)
    d = rng.uniform(0.5, 10.0, 400)
    r = 1.5 * d**0.9
    r[:60] *= 4.0  # 15 % gross outliers
    a_hat, b_hat = fit_power_law(r, d, method="forward")
    assert a_hat == pytest.approx(1.5, rel=0.1)
    assert b_hat == pytest.approx(0.9, rel=0.1)


def test_correction_needs_pairs() -> None:
    with pytest.raises(InputError, match="at least"):
        fit_power_law(np.ones(3), np.ones(3))


def test_features_mark_missing_explicitly() -> None:
    t = np.array([0, 500, 1000, 5000])
    R = np.array([[1.0, 2.0], [np.nan, 2.5], [1.5, 3.0], [2.0, np.nan]])
    X = temporal_features(t, R, lags=2, window_ms=2000, fill=np.array([9.0, 8.0]), r_max=50.0)
    assert X.shape == (4, 8)
    # row 1, lag 0: antenna 0 missing → fill 9 and indicator 1
    assert X[1, :4].tolist() == [9.0, 2.5, 1.0, 0.0]
    # row 1, lag 1 = row 0
    assert X[1, 4:].tolist() == [1.0, 2.0, 0.0, 0.0]
    # row 0, lag 1 is before the first sample; row 3, lag 1 is 4 s old (> window): missing
    assert X[0, 4:].tolist() == [9.0, 8.0, 1.0, 1.0]
    assert X[3, 4:].tolist() == [9.0, 8.0, 1.0, 1.0]
    assert np.all(np.isfinite(X))


def test_trilateration_exact_and_degenerate() -> None:
    A = np.array([[0.0, 0.0], [8.0, 0.0], [8.0, 8.0], [0.0, 8.0]])
    p = np.array([2.5, 5.0])
    r = np.linalg.norm(A - p, axis=1)
    got = trilaterate(A, r)
    assert got is not None and np.allclose(got, p, atol=1e-6)
    assert trilaterate(A[:2], r[:2]) is None
    assert trilaterate(A, np.array([r[0], np.nan, np.nan, r[3]])) is None
    clipped = trilaterate(A[:3], np.array([30.0, 30.0, 30.0]), box=(0.0, 8.0, 0.0, 8.0))
    assert clipped is not None and 0.0 <= clipped[0] <= 8.0 and 0.0 <= clipped[1] <= 8.0


def test_fingerprinting_finds_the_reference_cell() -> None:
    rng = np.random.default_rng(2)
    xy = rng.uniform(0, 8, (2000, 2))
    A = np.array([[0.0, 0.0], [8.0, 0.0], [8.0, 8.0], [0.0, 8.0]])
    rss = path_loss_rss(np.linalg.norm(xy[:, None] - A[None], axis=2), -50.0, 2.5)
    rss[rng.random(rss.shape) < 0.1] = np.nan
    ref_xy, ref_rss = reference_points(xy, rss, cell_m=0.5)
    assert ref_xy.shape[0] > 200 and ref_rss.shape == (ref_xy.shape[0], 4)
    q_xy = np.array([[2.0, 3.0], [6.5, 1.2]])
    q = path_loss_rss(np.linalg.norm(q_xy[:, None] - A[None], axis=2), -50.0, 2.5)
    est = knn_locate(q, ref_xy, ref_rss, k=3)
    assert np.all(np.linalg.norm(est - q_xy, axis=1) < 0.6)
    none = knn_locate(np.full((1, 4), np.nan), ref_xy, ref_rss)
    assert math.isnan(none[0, 0])
