"""The compiled kernels: closed forms against the explicit matrix, active set against OSQP."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rgbw_service.localize.dictionary import Dictionary
from rgbw_service.localize.foreground import build_foreground_atoms
from rgbw_service.localize.rings import FixedWidthBounds, RingTables
from rgbw_service.localize.solvers import homotopy
from rgbw_service.localize.solvers.active_set import sum_constrained
from rgbw_service.localize.solvers.homotopy import positive_homotopy
from rgbw_service.localize.solvers.kernels import gram_block_any, gram_dot_any, kernel_data
from rgbw_service.localize.solvers.problem import (
    DenseProblem,
    ScaledProblem,
    SubsetProblem,
    objective,
)
from rgbw_service.localize.solvers.reference import reference_lasso_sum
from rgbw_service.site.default import default_site
from rgbw_service.site.grid import GroundGrid


def _dense(seed: int, n_rows: int = 60, n_atoms: int = 40, k: int = 3) -> DenseProblem:
    """Binary nonnegative dictionary and a noisy k-sparse observation."""
    rng = np.random.default_rng(seed)
    A = (rng.random((n_rows, n_atoms)) < 0.25).astype(float)
    x = np.zeros(n_atoms)
    x[rng.choice(n_atoms, k, replace=False)] = 1.0
    b = np.clip(A @ x + (rng.random(n_rows) < 0.1), 0, 1)
    return DenseProblem.from_matrix(A, b, ridge=1e-3)


@pytest.fixture(scope="module")
def site_dict() -> Dictionary:
    site = default_site(step=0.8)  # 10 × 10 points
    grid = GroundGrid(site.ground)
    fg = build_foreground_atoms(site.cameras[0], site.person, grid)
    ants = np.array([[a.x, a.y] for a in site.antennas])
    rt = RingTables(grid, ants, [a.id for a in site.antennas], fg.xy, FixedWidthBounds(1.2))
    return Dictionary(fg, rt, ring_weight=0.5, fill=0.6)


def _frame(d: Dictionary, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    pos = rng.choice(d.n_points, 3, replace=False)
    F = d.foreground.paint(np.ones(3), pos) > 0
    assert d.rings is not None
    W = sum(d.rings.images(int(p)).sum(axis=0) for p in pos[:2])
    return F, np.asarray(W, dtype=float).reshape(d.rings.grid.shape)


@pytest.mark.parametrize("per_device", [False, True])
def test_kernel_products_match_the_explicit_matrix(site_dict: Dictionary, per_device: bool) -> None:
    F, W = _frame(site_dict, 0)
    kinds = [0b1111, 0b0110, 0]
    imgs = [W, 0.5 * W, np.zeros_like(W)] if per_device else None
    prob = site_dict.problem(F, W, kinds, device_images=imgs)
    A = site_dict.matrix(kinds, per_device=per_device)
    G = A.T @ A
    rng = np.random.default_rng(3)
    rows = rng.choice(prob.n_atoms, 40, replace=False)
    atoms = rng.choice(prob.n_atoms, 7, replace=False)
    np.testing.assert_allclose(prob.columns(atoms, rows), G[np.ix_(rows, atoms)], rtol=1e-12)
    x = rng.random(7)
    np.testing.assert_allclose(prob.gram_dot(atoms, x), G[:, atoms] @ x, rtol=1e-10, atol=1e-9)


def test_foreground_only_dictionary_kernels(site_dict: Dictionary) -> None:
    d = Dictionary(site_dict.foreground, None, fill=0.6)
    F, _ = _frame(site_dict, 1)
    prob = d.problem(F, None, (0,))
    A = d.matrix((0,))
    G = A.T @ A
    atoms = np.array([0, 5, 9])
    np.testing.assert_allclose(prob.columns(atoms), G[:, atoms])
    np.testing.assert_allclose(
        prob.gram_dot(atoms, np.array([1.0, 0.5, 2.0])), G[:, atoms] @ [1, 0.5, 2]
    )


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("total", [0.5, 2.0, 5.0])
def test_active_set_matches_osqp(seed: int, total: float) -> None:
    p = _dense(seed)
    act, xa, lam, res_sq, _ = sum_constrained(p, total)
    x = np.zeros(p.n_atoms)
    x[act] = xa
    ref = reference_lasso_sum(p, total)
    assert x.sum() == pytest.approx(total, rel=1e-12)
    np.testing.assert_allclose(x, ref.x, atol=2e-4)
    assert objective(p, x) == pytest.approx(objective(p, ref.x), rel=1e-7, abs=1e-7)
    assert lam == pytest.approx(ref.lam, rel=1e-4, abs=1e-4)
    assert res_sq == pytest.approx(ref.residual_sq, rel=1e-5)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), total=st.floats(0.2, 10.0), n_atoms=st.integers(2, 50))
def test_active_set_is_the_end_of_the_path(seed: int, total: float, n_atoms: int) -> None:
    p = _dense(seed, n_rows=45, n_atoms=n_atoms, k=min(3, n_atoms))
    fast = positive_homotopy(p, target_sum=total)
    path = positive_homotopy(p, target_sum=total, algorithm="path", screen=0.0)
    np.testing.assert_allclose(fast.x, path.x, atol=1e-8)
    assert fast.lam == pytest.approx(path.lam, rel=1e-8, abs=1e-8)
    assert fast.residual_sq == pytest.approx(path.residual_sq, rel=1e-9, abs=1e-9)
    assert fast.reached and np.all(fast.x >= 0)


@pytest.mark.parametrize("per_device", [False, True])
@pytest.mark.parametrize("seed", range(3))
def test_active_set_on_the_dictionary_matches_the_path(
    site_dict: Dictionary, per_device: bool, seed: int
) -> None:
    F, W = _frame(site_dict, seed)
    kinds = [0b1111, 0b1011] if per_device else [0b1111, 0b0111]
    imgs = [W, 0.7 * W] if per_device else None
    prob = site_dict.problem(F, W, kinds, device_images=imgs)
    fast = positive_homotopy(prob, target_sum=2.0)
    path = positive_homotopy(prob, target_sum=2.0, algorithm="path", max_iter=5000)
    np.testing.assert_allclose(fast.x, path.x, atol=1e-7)
    assert fast.lam == pytest.approx(path.lam, rel=1e-7, abs=1e-7)
    # a subset of the atoms runs on the same tables through its index map
    keep = np.arange(0, prob.n_atoms, 2)
    sub = SubsetProblem(prob, keep)
    a = positive_homotopy(sub, target_sum=2.0)
    b = positive_homotopy(sub, target_sum=2.0, algorithm="path", max_iter=5000)
    np.testing.assert_allclose(a.x, b.x, atol=1e-7)


def test_bad_algorithm_is_refused() -> None:
    with pytest.raises(ValueError, match="algorithm"):
        positive_homotopy(_dense(0), target_sum=1.0, algorithm="newton")  # type: ignore[arg-type]


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    rel_eps=st.floats(0.0, 0.9),
    total=st.one_of(st.none(), st.floats(0.2, 8.0)),
)
def test_compiled_path_equals_the_numpy_loop(
    seed: int, rel_eps: float, total: float | None
) -> None:
    p = _dense(seed, n_rows=50, n_atoms=35)
    rows = np.arange(p.n_atoms)
    kw = {"target_sum": total, "lam_min": -np.inf if total else 0.0, "max_iter": 1000}
    eps_sq = None if total else (rel_eps * np.sqrt(p.bb)) ** 2
    a = homotopy._run(p, rows, eps_sq=eps_sq, **kw)  # type: ignore[arg-type]
    b = homotopy._run_numpy(p, rows, eps_sq=eps_sq, **kw)  # type: ignore[arg-type]
    np.testing.assert_array_equal(a[0], b[0])  # same active set, same order
    np.testing.assert_allclose(a[1], b[1], atol=1e-9)
    assert a[2:5] == pytest.approx(b[2:5], rel=1e-9, abs=1e-9)
    assert a[5] == b[5]  # same number of segments


@pytest.mark.parametrize("rel_eps", [0.3, 0.6])
def test_compiled_path_on_the_dictionary(site_dict: Dictionary, rel_eps: float) -> None:
    F, _ = _frame(site_dict, 4)
    prob = site_dict.problem(F, None, (0,))
    rows = np.arange(prob.n_atoms)
    eps_sq = rel_eps**2 * prob.bb
    kw = {"target_sum": None, "eps_sq": eps_sq, "lam_min": 0.0, "max_iter": 1000}
    a = homotopy._run(prob, rows, **kw)  # type: ignore[arg-type]
    b = homotopy._run_numpy(prob, rows, **kw)  # type: ignore[arg-type]
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_allclose(a[1], b[1], atol=1e-9)
    assert a[2:5] == pytest.approx(b[2:5], rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("rel_eps", [0.3, 0.6])
def test_compiled_path_on_a_scaled_dictionary(site_dict: Dictionary, rel_eps: float) -> None:
    """o-lasso's re-weighted rounds: A·diag(s) through the tables equals the numpy loop."""
    F, _ = _frame(site_dict, 4)
    base = site_dict.problem(F, None, (0,))
    rng = np.random.default_rng(3)
    prob = ScaledProblem(base, rng.uniform(0.1, 2.0, base.n_atoms))
    G, t, sub = kernel_data(prob)  # type: ignore[misc]
    assert G.size == 0 and t.scale.shape == (base.n_atoms,)
    atoms = np.array([0, 7, 40, base.n_atoms - 1])
    np.testing.assert_allclose(
        gram_block_any(atoms, atoms, G, t, sub), prob.columns(atoms, atoms), rtol=1e-12
    )
    x = rng.uniform(0, 1, atoms.size)
    want = prob.columns(atoms) @ x
    got = gram_dot_any(atoms, x, G, t, sub, prob.n_atoms)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)
    rows = np.arange(prob.n_atoms)
    kw = {"target_sum": None, "eps_sq": rel_eps**2 * prob.bb, "lam_min": 0.0, "max_iter": 1000}
    a = homotopy._run(prob, rows, **kw)  # type: ignore[arg-type]
    b = homotopy._run_numpy(prob, rows, **kw)  # type: ignore[arg-type]
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_allclose(a[1], b[1], atol=1e-9)
