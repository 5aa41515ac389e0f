"""What the homotopy returns, and its warning (shared by :mod:`.homotopy` and :mod:`.end_point`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


class ToleranceWarning(UserWarning):
    """A solver stopped before reaching its tolerance or iteration budget."""


@dataclass(frozen=True)
class HomotopyResult:
    """Result of :func:`positive_homotopy`.

    Attributes
    ----------
    x : ndarray of shape (n_atoms,), the solution (≥ 0)
    lam : the final λ (the multiplier of the sum constraint for ``target_sum``)
    residual_sq : ``‖b − Ax‖²``
    reached : whether the stopping target was met (False: stopped at ``lam_min``)
    n_iter : homotopy segments followed (summed over screening rounds)
    n_screened : atoms the last round worked on
    """

    x: np.ndarray
    lam: float
    residual_sq: float
    reached: bool
    n_iter: int
    n_screened: int
