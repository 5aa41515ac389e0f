"""The fast homotopy against the OSQP reference on small nonnegative problems."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rgbw_service.localize.solvers.homotopy import positive_homotopy
from rgbw_service.localize.solvers.problem import DenseProblem, SubsetProblem, objective
from rgbw_service.localize.solvers.reference import (
    reference_bpdn,
    reference_lasso_sum,
    reference_penalized,
)


def _problem(seed: int, n_rows: int = 60, n_atoms: int = 40, k: int = 3) -> DenseProblem:
    """Binary nonnegative dictionary (like rectangles) and a noisy k-sparse observation."""
    rng = np.random.default_rng(seed)
    A = (rng.random((n_rows, n_atoms)) < 0.25).astype(float)
    x = np.zeros(n_atoms)
    x[rng.choice(n_atoms, k, replace=False)] = 1.0
    b = np.clip(A @ x + (rng.random(n_rows) < 0.1), 0, 1)
    return DenseProblem.from_matrix(A, b, ridge=1e-3)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("total", [1.0, 3.0, 6.0])
def test_sum_constrained_lasso_matches_osqp(seed: int, total: float) -> None:
    p = _problem(seed)
    fast = positive_homotopy(p, target_sum=total)
    ref = reference_lasso_sum(p, total)
    assert fast.reached
    assert fast.x.sum() == pytest.approx(total, rel=1e-9)
    assert np.all(fast.x >= 0)
    assert objective(p, fast.x) == pytest.approx(objective(p, ref.x), rel=1e-6, abs=1e-6)
    np.testing.assert_allclose(fast.x, ref.x, atol=2e-4)
    assert fast.lam == pytest.approx(ref.lam, rel=1e-4, abs=1e-4)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("rel_eps", [0.2, 0.4, 0.7])
def test_bpdn_matches_osqp(seed: int, rel_eps: float) -> None:
    p = _problem(seed)
    eps = rel_eps * np.sqrt(p.bb)
    fast = positive_homotopy(p, target_residual=eps)
    ref = reference_bpdn(p, eps)
    assert fast.residual_sq == pytest.approx(ref.residual_sq, rel=1e-5)
    assert fast.x.sum() == pytest.approx(ref.x.sum(), rel=1e-4, abs=1e-6)
    np.testing.assert_allclose(fast.x, ref.x, atol=5e-4)
    if fast.reached:
        assert np.sqrt(fast.residual_sq) == pytest.approx(eps, rel=1e-8)


def test_penalized_solution_satisfies_kkt_at_homotopy_lambda() -> None:
    p = _problem(11)
    fast = positive_homotopy(p, target_residual=0.5 * np.sqrt(p.bb))
    ref = reference_penalized(p, fast.lam)
    np.testing.assert_allclose(fast.x, ref.x, atol=2e-4)


def test_unreachable_residual_stops_at_nnls() -> None:
    p = _problem(3)
    fast = positive_homotopy(p, target_residual=0.0)
    assert not fast.reached
    assert fast.lam == pytest.approx(0.0, abs=1e-12)
    ref = reference_penalized(p, 0.0)
    np.testing.assert_allclose(fast.x, ref.x, atol=2e-4)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), screen=st.floats(0.05, 0.95), total=st.floats(0.5, 8.0))
def test_screening_never_changes_the_solution(seed: int, screen: float, total: float) -> None:
    p = _problem(seed, n_rows=40, n_atoms=30)
    full = positive_homotopy(p, target_sum=total, screen=0.0)
    scr = positive_homotopy(p, target_sum=total, screen=screen)
    np.testing.assert_allclose(scr.x, full.x, atol=1e-7)
    # the safe rule: every atom non-zero at the optimum has (Aᵀb)_j ≥ λ
    assert np.all(p.c0[full.x > 1e-9] >= full.lam - 1e-7)


def test_zero_observation_gives_zero() -> None:
    p = DenseProblem.from_matrix(np.ones((5, 3)), np.zeros(5), ridge=1e-3)
    r = positive_homotopy(p, target_residual=0.1)
    assert r.reached and not r.x.any()


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("size", [3, 10])
def test_working_set_gives_the_same_solution(seed: int, size: int) -> None:
    p = _problem(seed, n_rows=80, n_atoms=60, k=4)
    full = positive_homotopy(p, target_sum=4.0, screen=0.0)
    ws = np.argsort(-p.c0)[:size]
    part = positive_homotopy(p, target_sum=4.0, working=ws)
    np.testing.assert_allclose(part.x, full.x, atol=1e-8)
    assert part.lam == pytest.approx(full.lam, abs=1e-8)


def test_subset_problem_is_the_restriction() -> None:
    p = _problem(0)
    keep = np.array([3, 7, 8, 20, 31])
    sub = SubsetProblem(p, keep)
    np.testing.assert_allclose(sub.c0, p.c0[keep])
    np.testing.assert_allclose(sub.columns(np.array([1, 4])), p.gram[np.ix_(keep, keep[[1, 4]])])
    rows = np.array([0, 2])
    np.testing.assert_allclose(sub.columns(np.array([3]), rows), p.gram[keep[rows]][:, [keep[3]]])
