r"""The per-(device, antenna) θ Kalman filter and ring likelihood of the ``temporal`` identity.

Ring response (per device, chain and antenna a)
    With r̂ the ring's mid-radius (B_l + B_h)/2 and d the track's ground distance to the
    antenna,

    .. math:: \log \hat r_t = \theta_0 + \theta_1 (\log d_t - L) + e_t, \qquad
              e_t \sim \mathcal N(0, \sigma_0^2 + (h_t / \hat r_t)^2)

    where h = (B_h − B_l)/2 is the ring's half-width (its error bound, Eq. 5) and L the log of
    the site's half diagonal. θ = (θ₀, θ₁) is unknown per (device, antenna): a Gaussian prior
    N(μ_θ, Σ_θ), a random walk of θ₀ with variance q per second (slow shadowing), updated by a
    Kalman filter along the chain. The score is the filter's predictive log-likelihood, i.e.
    the marginal likelihood of the radii given the trajectory with θ integrated out:

    .. math:: \log p(\hat r_t \mid \text{past}, d_t) = \sum_a \log\left[(1-\varepsilon)
              \mathcal N(\log\hat r_{t,a}; h_{t,a}^\top m_a, h_{t,a}^\top P_a h_{t,a} + s^2)
              + \varepsilon / W\right]

    with an outlier floor ε / W (W = width of the log-radius range) for readings the noise
    classifier let pass; the filter update is weighted by the inlier posterior.

The functions work on n observations × J tracks × A antennas at once; the chain states they
read and return are kept by :class:`~rgbw_service.track.identity.temporal.TemporalIdentity`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from rgbw_service.radio.rings import Ring
from rgbw_service.track.identity.params import TemporalParams

_LOG2PI = float(np.log(2.0 * np.pi))


def ring_readings(
    observations: Sequence[Sequence[Ring]], antennas: Mapping[str, int], noise_sd: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """log r̂, its variance s² = σ₀² + (h / r̂)² and whether there is a ring, per observation
    (the rings of one device) and antenna (``antennas``: id → column): ndarrays of shape
    (n, A), s² 1 and the mask False where there is no ring."""
    n, A = len(observations), len(antennas)
    y = np.zeros((n, A))
    s2 = np.ones((n, A))
    mask = np.zeros((n, A), dtype=bool)
    for i, rings in enumerate(observations):
        for ring in rings:
            a = antennas[ring.antenna]
            mid = max(0.5 * (ring.lo + ring.hi), 0.1)
            y[i, a] = np.log(mid)
            s2[i, a] = noise_sd**2 + (0.5 * (ring.hi - ring.lo) / mid) ** 2
            mask[i, a] = True
    return y, s2, mask


def regressor(xy: np.ndarray, axy: np.ndarray, L: float, n: int) -> np.ndarray:
    """The slope term log d − L of h = (1, log d − L) for tracks at ``xy`` (J, 2) and antennas
    at ``axy`` (A, 2), repeated for n observations: ndarray of shape (n, J, A) (a view)."""
    J, A = len(xy), len(axy)
    d = np.maximum(np.linalg.norm(xy[:, None, :] - axy[None, :, :], axis=2), 0.3)
    return np.broadcast_to(np.log(d) - L, (n, J, A))  # h = (1, log d − L)


def filter_step(
    p: TemporalParams,
    m: np.ndarray,
    P: np.ndarray,
    dt: np.ndarray,
    h1: np.ndarray,
    y: np.ndarray,
    s2: np.ndarray,
    mask: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One predict-update step of every (observation, track, antenna) filter.

    Parameters
    ----------
    p : the model parameters (q, ε)
    m, P : the filters' means (n, J, A, 2) and covariances (n, J, A, 2, 2)
    dt : seconds since each filter's last update, (n, J, 1)
    h1 : log d − L, (n, J, A) (:func:`regressor`)
    y, s2, mask : the readings, (n, A) each (:func:`ring_readings`)

    Returns
    -------
    The updated means and covariances (same shapes as ``m``, ``P``; unchanged where ``mask``
    is False, but for the predicted growth of P) and log p(o | j), ndarray of shape (n, J).
    """
    p00 = P[..., 0, 0] + p.offset_walk * dt
    p01, p11 = P[..., 0, 1], P[..., 1, 1]
    mu = m[..., 0] + h1 * m[..., 1]  # hᵀm
    Ph0, Ph1 = p00 + p01 * h1, p01 + p11 * h1  # P h
    S = Ph0 + h1 * Ph1 + s2[:, None, :]  # hᵀPh + s²
    r = y[:, None, :] - mu
    # log N(y; hᵀm, hᵀPh + s²)
    log_n = -0.5 * (r**2 / S + np.log(S) + _LOG2PI)
    log_out = np.log(p.outlier / 4.0)  # uniform over a log-radius range of width 4
    log_in = np.log1p(-p.outlier) + log_n
    ll_a = np.logaddexp(log_in, log_out)  # (n, J, A)
    # inlier posterior, 0 on the antennas without a ring (no update there)
    w = np.where(mask[:, None, :], np.exp(log_in - ll_a), 0.0)
    # Kalman update weighted by the inlier posterior: m += w K r, P −= w K (P h)ᵀ
    K0, K1 = Ph0 / S, Ph1 / S
    m = m + np.stack([w * r * K0, w * r * K1], axis=-1)
    P = np.stack(
        [
            np.stack([p00 - w * K0 * Ph0, p01 - w * K0 * Ph1], axis=-1),
            np.stack([p01 - w * K1 * Ph0, p11 - w * K1 * Ph1], axis=-1),
        ],
        axis=-2,
    )
    ll = np.where(mask[:, None, :], ll_a, 0.0).sum(axis=2)  # (n, J)
    return m, P, ll
