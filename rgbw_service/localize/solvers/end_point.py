"""The λ = 0 end of a BPDN path, computed directly: where a path ends when its ε is out of reach.

For BPDN (``min 1ᵀx s.t. ‖b − Ax‖ ≤ ε``, x ≥ 0, followed as the Lasso path of
:mod:`.homotopy`) the residual ‖b − Ax(λ)‖² falls as λ falls, down to its value at λ = 0, the
nonnegative least-squares (NNLS) solution of the ridge system. If that is still above ε², the
path never reaches ε and its result *is* the NNLS point, which
:func:`.active_set.nonneg_least_squares` computes in one solve (unique as τ > 0).
"""

from __future__ import annotations

import warnings

import numpy as np

from rgbw_service.localize.solvers.active_set import nonneg_least_squares
from rgbw_service.localize.solvers.problem import QuadProblem
from rgbw_service.localize.solvers.result import HomotopyResult, ToleranceWarning


def missed_end_point(problem: QuadProblem, eps_sq: float, n_iter: int) -> HomotopyResult | None:
    """The path's result if ε is out of reach (the NNLS point: ``reached`` False, λ = 0, its
    ``n_iter`` the segments already followed plus the solve's joins and leaves), else None
    (also when the solve fails: the path then finds the end itself)."""
    try:
        act, xa, end_sq, events = nonneg_least_squares(problem)
    except RuntimeError:
        return None
    if end_sq < eps_sq:
        return None
    x = np.zeros(problem.n_atoms)
    x[act] = xa
    return HomotopyResult(x, 0.0, end_sq, False, n_iter + events, problem.n_atoms)


def drifted(problem: QuadProblem, r: HomotopyResult, eps_sq: float) -> HomotopyResult:
    """For a path that reports ‖b − Ax‖² = ε² where its x has another residual (it drifted):
    the λ = 0 end point if ε is out of reach there (then it is the exact answer), else ``r``
    with a :class:`ToleranceWarning` (at the line that called ``positive_homotopy``)."""
    end = missed_end_point(problem, eps_sq, r.n_iter) if problem.ridge > 0 else None
    if end is not None:
        return end
    warnings.warn(
        f"positive_homotopy: the path stopped at ‖b − Ax‖² = {r.residual_sq:.6g}, not at its "
        f"target {eps_sq:.6g} (numerical drift)",
        ToleranceWarning,
        stacklevel=3,
    )
    return r
