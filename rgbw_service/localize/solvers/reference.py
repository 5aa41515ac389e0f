"""The reference path: each problem solved as an exact quadratic programme with OSQP.

These build the dense Gram matrix, so they are for small problems (tests, the benchmark's
ratio); the fast path (:mod:`.homotopy`) must agree with them.

- Lasso with the sum constraint (Algorithm 1, step 1), a QP as it stands::

      min ½xᵀ(AᵀA + τI)x − (Aᵀb)ᵀx   s.t.  1ᵀx = N,  x ≥ 0

- Penalised form (Eq. 8 with x ≥ 0) at a given λ: the same objective plus λ·1ᵀx, x ≥ 0.
- BPDN (step 3), ``min 1ᵀx s.t. ‖b − Ax‖ ≤ ε, x ≥ 0``, is a second-order cone programme, not a
  QP. Its solution is that of the penalised form at the λ where ``‖b − Ax(λ)‖ = ε`` (λ is the
  constraint's multiplier), and that residual is nondecreasing in λ, so we bisect on λ with
  warm-started OSQP solves. If even λ = 0 leaves a residual above ε, the answer is the λ = 0
  (nonnegative least-squares) solution, as for the homotopy.

OSQP runs with tight tolerances and solution polishing (an active-set refinement), so its
solutions are exact to about 1e-8 relative.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp

from rgbw_service.localize.solvers.homotopy import ToleranceWarning
from rgbw_service.localize.solvers.problem import QuadProblem, dense_gram, residual_sq

_SETTINGS = {
    "verbose": False,
    "eps_abs": 1e-10,
    "eps_rel": 1e-10,
    "polishing": True,
    "max_iter": 200_000,
}


@dataclass(frozen=True)
class ReferenceResult:
    """Result of a reference solve: x of shape (n_atoms,), λ, ‖b − Ax‖², OSQP solves used."""

    x: np.ndarray
    lam: float
    residual_sq: float
    n_solves: int


class _Qp:
    """One OSQP workspace for ``½xᵀPx + qᵀx`` under x ≥ 0 and optionally ``1ᵀx = N``."""

    def __init__(self, problem: QuadProblem, lam: float, total: float | None) -> None:
        n = problem.n_atoms
        P = dense_gram(problem) + problem.ridge * np.eye(n)
        rows = [sp.identity(n, format="csc")]
        lo, hi = [np.zeros(n)], [np.full(n, np.inf)]
        if total is not None:
            rows.append(sp.csc_matrix(np.ones((1, n))))
            lo.append(np.array([total]))
            hi.append(np.array([total]))
        self.c0 = problem.c0
        self.solver = osqp.OSQP()
        self.solver.setup(
            sp.triu(sp.csc_matrix(P), format="csc"),
            -self.c0 + lam,
            sp.vstack(rows, format="csc"),
            np.concatenate(lo),
            np.concatenate(hi),
            **_SETTINGS,
        )

    def solve(self, lam: float | None = None) -> np.ndarray:
        if lam is not None:
            self.solver.update(q=-self.c0 + lam)
        res = self.solver.solve(raise_error=False)
        if res.info.status not in ("solved", "solved inaccurate"):
            raise RuntimeError(f"OSQP failed on a reference problem: {res.info.status}")
        if res.info.status != "solved":
            warnings.warn(f"OSQP: {res.info.status}", ToleranceWarning, stacklevel=3)
        return np.asarray(np.maximum(np.asarray(res.x, dtype=float), 0.0))


def reference_lasso_sum(problem: QuadProblem, total: float) -> ReferenceResult:
    """Algorithm 1, step 1: ``min ½‖b − Ax‖² + ½τ‖x‖²`` s.t. ``1ᵀx = total``, x ≥ 0."""
    x = _Qp(problem, 0.0, total).solve()
    # λ is the multiplier of the sum: c_j = λ on the support (c = Aᵀb − (AᵀA + τI)x)
    c = problem.c0 - dense_gram(problem) @ x - problem.ridge * x
    on = x > 1e-8 * max(1.0, float(x.max(initial=0.0)))
    lam = float(np.median(c[on])) if on.any() else float(c.max(initial=0.0))
    return ReferenceResult(x, lam, residual_sq(problem, x), 1)


def reference_penalized(problem: QuadProblem, lam: float) -> ReferenceResult:
    """Eq. 8 with x ≥ 0: ``min ½‖b − Ax‖² + ½τ‖x‖² + λ·1ᵀx``."""
    x = _Qp(problem, lam, None).solve()
    return ReferenceResult(x, lam, residual_sq(problem, x), 1)


def reference_bpdn(
    problem: QuadProblem, eps: float, *, rtol: float = 1e-9, max_solves: int = 100
) -> ReferenceResult:
    """BPDN ``min 1ᵀx s.t. ‖b − Ax‖ ≤ eps, x ≥ 0`` by bisection on λ (see the module text)."""
    eps_sq = float(eps) ** 2
    hi = float(problem.c0.max(initial=0.0))
    zero = np.zeros(problem.n_atoms)
    if problem.bb <= eps_sq or hi <= 0:
        return ReferenceResult(zero, max(hi, 0.0), problem.bb, 0)
    qp = _Qp(problem, 0.0, None)
    x = qp.solve()
    solves = 1
    if residual_sq(problem, x) >= eps_sq:
        return ReferenceResult(x, 0.0, residual_sq(problem, x), solves)
    lo = 0.0
    best = x
    while hi - lo > rtol * max(hi, 1.0) and solves < max_solves:
        mid = 0.5 * (lo + hi)
        x = qp.solve(mid)
        solves += 1
        if residual_sq(problem, x) > eps_sq:
            hi = mid
        else:
            lo, best = mid, x
    return ReferenceResult(best, lo, residual_sq(problem, best), solves)
