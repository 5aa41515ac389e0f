"""BPDN paths that cannot reach ε end at λ = 0, the nonnegative least-squares solution, which
:func:`positive_homotopy` computes directly once a path runs past ``nnls_after`` segments
(``active_set.nonneg_least_squares``): the same result as following the path, much sooner."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import nnls

from rgbw_service.localize.dictionary import Dictionary
from rgbw_service.localize.foreground import build_foreground_atoms
from rgbw_service.localize.solvers.active_set import nonneg_least_squares
from rgbw_service.localize.solvers.homotopy import NNLS_AFTER, positive_homotopy
from rgbw_service.localize.solvers.problem import DenseProblem, ScaledProblem
from rgbw_service.site.default import default_site
from rgbw_service.site.grid import GroundGrid


def _data(seed: int, n_rows: int, n_atoms: int) -> tuple[np.ndarray, np.ndarray]:
    """A sparse nonnegative A (n_rows, n_atoms) and b (n_rows,)."""
    rng = np.random.default_rng(seed)
    A = (rng.random((n_rows, n_atoms)) < 0.3) * rng.random((n_rows, n_atoms))
    b = (rng.random(n_rows) < 0.6) * rng.random(n_rows)
    return A, b


def _dense(seed: int, n_rows: int, n_atoms: int, tau: float) -> DenseProblem:
    return DenseProblem.from_matrix(*_data(seed, n_rows, n_atoms), ridge=tau)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    n_rows=st.integers(4, 50),
    n_atoms=st.integers(2, 70),
    tau=st.sampled_from([1e-3, 1e-2, 0.5]),
)
def test_nonneg_least_squares_is_scipys_nnls_of_the_ridge_system(
    seed: int, n_rows: int, n_atoms: int, tau: float
) -> None:
    A, b = _data(seed, n_rows, n_atoms)
    act, xa, res_sq, _ = nonneg_least_squares(DenseProblem.from_matrix(A, b, ridge=tau))
    x = np.zeros(n_atoms)
    x[act] = xa
    # optimal: the KKT conditions hold (c = Aᵀb − (AᵀA + τI)x is 0 on the support, ≤ 0 off it)
    c = A.T @ b - (A.T @ A + tau * np.eye(n_atoms)) @ x
    assert np.all(x >= 0)
    assert np.abs(c[x > 0]).max(initial=0.0) <= 1e-9 and c[x == 0].max(initial=0.0) <= 1e-9
    assert res_sq == pytest.approx(float(np.sum((b - A @ x) ** 2)), rel=1e-9, abs=1e-12)
    # and at least as good as scipy's NNLS of the stacked system [A; √τ I] x ≈ [b; 0]
    want, _ = nnls(np.vstack([A, np.sqrt(tau) * np.eye(n_atoms)]), np.r_[b, np.zeros(n_atoms)])

    def f(z: np.ndarray) -> float:
        return float(0.5 * np.sum((b - A @ z) ** 2) + 0.5 * tau * z @ z)

    assert f(x) <= f(want) + 1e-12


def test_nothing_to_fit_gives_zero() -> None:
    p = DenseProblem(np.eye(3), np.array([-1.0, 0.0, -2.0]), bb=4.0, ridge=0.1)
    act, xa, res_sq, events = nonneg_least_squares(p)
    assert act.size == xa.size == events == 0 and res_sq == 4.0


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), rel_eps=st.floats(0.0, 0.9), after=st.integers(0, 6))
def test_the_shortcut_gives_the_paths_result(seed: int, rel_eps: float, after: int) -> None:
    """Reachable or not, with the end point checked after ``after`` segments or never."""
    p = _dense(seed, 40, 60, 1e-3)
    eps = rel_eps * np.sqrt(p.bb)
    path = positive_homotopy(p, target_residual=eps, nnls_after=None)
    fast = positive_homotopy(p, target_residual=eps, nnls_after=after)
    assert fast.reached == path.reached
    np.testing.assert_allclose(fast.x, path.x, atol=1e-8)
    assert fast.residual_sq == pytest.approx(path.residual_sq, rel=1e-8, abs=1e-12)
    if not fast.reached:
        assert fast.lam == 0.0 and path.lam == pytest.approx(0.0, abs=1e-12)


@pytest.fixture(scope="module")
def foreground_dictionary() -> Dictionary:
    site = default_site(step=0.4)
    fg = build_foreground_atoms(site.cameras[0], site.person, GroundGrid(site.ground))
    return Dictionary(fg, None, fill=0.6)


@pytest.mark.parametrize("scaled", [False, True])
def test_on_the_dictionary_an_unreachable_eps_ends_at_the_nnls_point(
    foreground_dictionary: Dictionary, scaled: bool
) -> None:
    """A mask no set of rectangles explains within ε (o-lasso's rounds: ``scaled``)."""
    d = foreground_dictionary
    rng = np.random.default_rng(5)
    F = rng.random(d.foreground.shape) < 0.35  # speckle: out of reach for rectangles
    prob = d.problem(F.astype(float), None, (0,))
    if scaled:
        prob = ScaledProblem(prob, rng.uniform(0.2, 2.0, prob.n_atoms))  # type: ignore[assignment]
    eps = 0.05 * np.sqrt(prob.bb)
    path = positive_homotopy(prob, target_residual=eps, nnls_after=None)
    fast = positive_homotopy(prob, target_residual=eps)
    assert path.n_iter > NNLS_AFTER  # the case the shortcut is for
    assert not path.reached and not fast.reached and fast.lam == 0.0
    np.testing.assert_allclose(fast.x, path.x, atol=1e-7)
    assert fast.residual_sq == pytest.approx(path.residual_sq, rel=1e-9)


def test_without_ridge_the_path_is_followed() -> None:
    """τ = 0: the NNLS point may not be unique, so the shortcut is not taken."""
    p = DenseProblem.from_matrix(*_data(7, 30, 40), ridge=0.0)
    path = positive_homotopy(p, target_residual=0.0, nnls_after=None)
    fast = positive_homotopy(p, target_residual=0.0, nnls_after=0)
    assert fast.n_iter == path.n_iter
    np.testing.assert_array_equal(fast.x, path.x)


def test_a_path_stopped_at_max_iter_warns_once_at_the_callers_line() -> None:
    from rgbw_service.localize.solvers.homotopy import ToleranceWarning

    p = _dense(3, 40, 60, 1e-3)
    with pytest.warns(ToleranceWarning, match="max_iter=3") as caught:
        r = positive_homotopy(p, target_residual=0.0, max_iter=3, nnls_after=None)
    assert not r.reached and len(caught) == 1 and caught[0].filename == __file__


def _unreachable(d: Dictionary, seed: int) -> tuple[object, float]:
    rng = np.random.default_rng(seed)
    F = rng.random(d.foreground.shape) < 0.35  # speckle: out of reach for rectangles
    prob = d.problem(F.astype(float), None, (0,))
    return prob, 0.05 * np.sqrt(prob.bb)


def test_a_path_that_drifted_onto_a_false_eps_gets_the_end_point(
    foreground_dictionary: Dictionary, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A path that reports ‖b − Ax‖² = ε² where its x has another residual drifted (seen on
    an ill-scaled o-lasso round whose ε was out of reach): the λ = 0 end point is returned."""
    from rgbw_service.localize.solvers import homotopy

    prob, eps = _unreachable(foreground_dictionary, 6)
    want = positive_homotopy(prob, target_residual=eps)  # type: ignore[arg-type]
    assert not want.reached
    real = homotopy._follow

    def drifting(*args: object, **kwargs: object) -> tuple[object, bool]:
        r, _ = real(*args, **kwargs)  # type: ignore[arg-type]
        fake = homotopy.HomotopyResult(r.x, 0.03, r.residual_sq + 0.09, True, r.n_iter, 0)
        return fake, False

    monkeypatch.setattr(homotopy, "_follow", drifting)
    got = positive_homotopy(prob, target_residual=eps, nnls_after=None)  # type: ignore[arg-type]
    assert not got.reached and got.lam == 0.0
    np.testing.assert_allclose(got.x, want.x, atol=1e-9)
    assert got.residual_sq == pytest.approx(want.residual_sq, rel=1e-12)


def test_a_drifted_path_within_reach_is_kept_with_a_warning_at_the_callers_line(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from rgbw_service.localize.solvers import homotopy

    p = _dense(11, 40, 60, 1e-3)
    eps = 0.5 * np.sqrt(p.bb)
    good = positive_homotopy(p, target_residual=eps)
    assert good.reached
    real = homotopy._follow

    def drifting(*args: object, **kwargs: object) -> tuple[object, bool]:
        r, _ = real(*args, **kwargs)  # type: ignore[arg-type]
        return homotopy.HomotopyResult(r.x, r.lam, 1.01 * eps**2, True, r.n_iter, 60), False

    monkeypatch.setattr(homotopy, "_follow", drifting)
    with pytest.warns(homotopy.ToleranceWarning, match="numerical drift") as caught:
        r = positive_homotopy(p, target_residual=eps, nnls_after=None)
    assert r.reached and r.residual_sq == 1.01 * eps**2  # kept: ε is within reach
    assert len(caught) == 1 and caught[0].filename == __file__


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_o_lassos_rounds_skip_the_check_with_the_same_result(
    foreground_dictionary: Dictionary, seed: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """o-lasso tells each round after the first whether ε was within reach (``nnls_after``
    None / 0); the occupancy is that of rounds all checked the default way."""
    from rgbw_service.localize.baselines import l1
    from rgbw_service.localize.observation import Observation

    d = foreground_dictionary
    rng = np.random.default_rng(seed)
    # a few people's rectangles plus speckle: some frames within reach of ε, some not
    people = rng.choice(d.n_points, 4, replace=False)
    F = (d.foreground.paint(np.ones(4), people) > 0.5) | (
        rng.random(d.foreground.shape) < 0.02 * seed
    )
    obs = Observation(F=F, W=np.zeros(1), kinds=(), n_heard=0)
    hinted = l1.o_lasso(d, obs, noise=0.1)
    calls: list[object] = []
    real = l1.positive_homotopy

    def default_check(p: object, **kw: object) -> object:
        calls.append(kw.pop("nnls_after", "default"))
        return real(p, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(l1, "positive_homotopy", default_check)
    plain = l1.o_lasso(d, obs, noise=0.1)
    # the people alone are within reach; with speckle ε is out of reach in every round
    assert calls == ["default", *([None] * 3 if seed == 0 else [0] * 3)]
    np.testing.assert_allclose(hinted, plain, atol=1e-9)


def test_a_target_met_at_once_is_no_drift() -> None:
    """ε² ≥ ‖b‖²: x = 0 meets it, with a residual below ε², and nothing is said."""
    import warnings

    p = _dense(12, 30, 40, 1e-3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = positive_homotopy(p, target_residual=2.0 * np.sqrt(p.bb), nnls_after=None)
    assert r.reached and not r.x.any() and r.residual_sq == p.bb
