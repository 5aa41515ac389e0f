"""The ℓ1 baselines: ASP ([15]), O-Lasso (re-weighted ℓ1, [1]) and RGB-W ASP (no cascade)."""

from __future__ import annotations

import numpy as np

from rgbw_service.localize.checks import check_min_support, check_noise
from rgbw_service.localize.dictionary import FOREGROUND_ONLY, Dictionary
from rgbw_service.localize.observation import Observation
from rgbw_service.localize.solvers.homotopy import positive_homotopy
from rgbw_service.localize.solvers.problem import ScaledProblem


def _eps(obs: Observation, noise: float) -> float:
    return float(np.sqrt(check_noise(noise) * obs.F.sum()))


def _restricted(dictionary: Dictionary, obs: Observation, min_support: float) -> np.ndarray:
    """Candidate positions kept (the cascade's rule, so all methods share one dictionary)."""
    if check_min_support(min_support) == 0:
        return np.arange(dictionary.n_points)
    return dictionary.supported(obs.F.astype(float), min_support)


def _expand(dictionary: Dictionary, keep: np.ndarray, x: np.ndarray) -> np.ndarray:
    out = np.zeros(dictionary.n_points)
    out[keep] = x
    return out


def asp(
    dictionary: Dictionary, obs: Observation, *, noise: float = 0.35, min_support: float = 0.0
) -> np.ndarray:
    """BPDN on the foreground-only atoms: occupancy of shape (m,)."""
    keep = _restricted(dictionary, obs, min_support)
    p = dictionary.restrict(keep).problem(obs.F.astype(float), None, (FOREGROUND_ONLY,))
    return _expand(dictionary, keep, positive_homotopy(p, target_residual=_eps(obs, noise)).x)


def o_lasso(
    dictionary: Dictionary,
    obs: Observation,
    *,
    noise: float = 0.35,
    iterations: int = 4,
    delta: float = 0.1,
    min_support: float = 0.0,
) -> np.ndarray:
    """Re-weighted ℓ1 ([1], after Candès–Wakin–Boyd): occupancy of shape (m,).

    Each round solves the weighted BPDN ``min Σ w_j x_j s.t. ‖b − Ax‖ ≤ ε`` with
    ``w_j = 1 / (x_j + δ)`` from the previous round (all ones at first), which drives the
    solution towards the sparsest one consistent with the noise level.

    Whether ε is within reach (the NNLS residual below ε²) seldom changes between rounds (600
    frames at 12 people: never from out of reach to within, once the other way), so a round
    after one that missed ε computes the λ = 0 end point first, and a round after one that
    reached it follows the path without checking (``nnls_after`` 0 / None): the same result
    either way, in less time (docs/localization.md, "Speed").
    """
    keep = _restricted(dictionary, obs, min_support)
    p = dictionary.restrict(keep).problem(obs.F.astype(float), None, (FOREGROUND_ONLY,))
    eps = _eps(obs, noise)
    r = positive_homotopy(p, target_residual=eps)
    x = r.x
    for _ in range(iterations - 1):
        s = x + delta  # s = 1 / w
        r = positive_homotopy(
            ScaledProblem(p, s), target_residual=eps, nnls_after=None if r.reached else 0
        )
        x = s * r.x
    return _expand(dictionary, keep, x)


def rgbw_asp(
    dictionary: Dictionary, obs: Observation, *, noise: float = 0.35, min_support: float = 0.0
) -> np.ndarray:
    """One BPDN over the foreground-only and the frame's RGB-W atoms (no cascade): (m,).

    ε² is the same share ``noise`` of the whole ‖b‖² (foreground and weighted rings).
    """
    keep = _restricted(dictionary, obs, min_support)
    sub = dictionary.restrict(keep)
    kinds = (FOREGROUND_ONLY, *obs.distinct_kinds)
    W = obs.W if obs.distinct_kinds else None
    p = sub.problem(obs.F.astype(float), W, kinds)
    x = positive_homotopy(p, target_residual=float(np.sqrt(check_noise(noise) * p.bb))).x
    return _expand(dictionary, keep, x.reshape(len(kinds), sub.n_points).sum(axis=0))
