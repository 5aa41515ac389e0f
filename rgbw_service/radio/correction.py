"""Per-antenna power-regression correction of the closed-form radius (paper §3.1).

The closed-form radius r (Eq. 3) is skewed against the true ground distance d. The paper models
the skew per antenna j as a power law r = a_j · d^{b_j} and inverts it:

    r̂_j = (r_j / a_j)^{1 / b_j}

The fit is a robust straight line in log–log space with a soft-L1 loss (outlying readings are
the rule indoors, §3.1), so that multipath bursts do not drag it; see :func:`fit_power_law` for
the two fitting directions.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from scipy.optimize import least_squares

from rgbw_service.errors import InputError

MIN_DISTANCE_M = 0.3
"""True distances below this are clipped before taking logs (the law is undefined at 0)."""
B_RANGE = (0.2, 5.0)
"""Admissible exponents b: outside it the fitted law would be degenerate."""
MIN_PAIRS = 10


def fit_power_law(
    r: np.ndarray,
    d: np.ndarray,
    *,
    method: Literal["inverse", "forward"] = "inverse",
    f_scale: float = 0.3,
) -> tuple[float, float]:
    """Fit the power law between closed-form radii r (n,) and true distances d (n,), metres.

    Both methods fit a robust straight line in log–log space and return the (a, b) of
    r̂ = (r / a)^(1/b):

    - ``"inverse"`` (default): log d = c0 + c1 · log r, i.e. minimise the error of log r̂ itself
      (b = 1 / c1, a = exp(−c0 / c1)). This is the calibration direction: the corrected radius
      is the best predictor of the distance given the RSS, and RSS noise is not amplified.
    - ``"forward"``: log r = log a + b · log d, the generative law inverted afterwards. With
      b < 1 the inversion raises r to the power 1/b > 1, amplifying every dB of noise (see
      ``docs/radio.md`` for the measured difference).

    Parameters
    ----------
    r : ndarray of shape (n,), closed-form radii (Eq. 3), > 0
    d : ndarray of shape (n,), true ground distances, ≥ 0
    method : fitting direction, see above
    f_scale : soft-L1 scale in log units (0.3 ≈ a factor 1.35)

    Returns
    -------
    (a, b) with a > 0 and b in ``B_RANGE``.
    """
    r = np.asarray(r, dtype=float).ravel()
    d = np.asarray(d, dtype=float).ravel()
    if r.shape != d.shape:
        raise InputError(f"r, d: shapes differ ({r.shape} vs {d.shape})")
    if method not in ("inverse", "forward"):
        raise InputError(f"method: expected 'inverse' or 'forward', got {method!r}")
    ok = np.isfinite(r) & np.isfinite(d) & (r > 0)
    if ok.sum() < MIN_PAIRS:
        raise InputError(f"r, d: expected at least {MIN_PAIRS} valid pairs, got {int(ok.sum())}")
    lr = np.log(r[ok])
    ld = np.log(np.maximum(d[ok], MIN_DISTANCE_M))
    x, y = (lr, ld) if method == "inverse" else (ld, lr)
    # slope bounds: b for "forward", 1/b for "inverse"
    s_lo, s_hi = (1.0 / B_RANGE[1], 1.0 / B_RANGE[0]) if method == "inverse" else B_RANGE
    # Ordinary least squares start: y = c0 + c1 x
    A = np.column_stack([np.ones_like(x), x])
    x0 = np.linalg.lstsq(A, y, rcond=None)[0]
    x0[1] = float(np.clip(x0[1], s_lo + 1e-6, s_hi - 1e-6))
    res = least_squares(
        lambda p: p[0] + p[1] * x - y,
        x0,
        loss="soft_l1",
        f_scale=f_scale,
        bounds=([-np.inf, s_lo], [np.inf, s_hi]),
    )
    c0, c1 = float(res.x[0]), float(res.x[1])
    if method == "inverse":
        # log r̂ = c0 + c1 log r  ⇔  r̂ = (r / a)^(1/b) with b = 1/c1, a = exp(−c0 / c1)
        return float(np.exp(-c0 / c1)), 1.0 / c1
    return float(np.exp(c0)), c1


def apply_power_law(r: np.ndarray, a: float, b: float) -> np.ndarray:
    """r̂ = (r / a)^(1 / b) for closed-form radii of any shape (NaN stays NaN)."""
    r = np.asarray(r, dtype=float)
    # §3.1: r̂_j = (r_j / a_j)^(1 / b_j)
    with np.errstate(invalid="ignore"):
        return np.asarray(np.power(np.maximum(r, 0.0) / a, 1.0 / b))
