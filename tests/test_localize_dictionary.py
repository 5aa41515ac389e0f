"""The closed-form products of the dictionary against its explicit matrix."""

from __future__ import annotations

import numpy as np
import pytest

from rgbw_service.errors import InputError
from rgbw_service.localize.dictionary import Dictionary
from rgbw_service.localize.foreground import build_foreground_atoms, integral_image
from rgbw_service.localize.rings import FixedWidthBounds, RingTables
from rgbw_service.localize.solvers.problem import DenseProblem, dense_gram
from rgbw_service.site.default import default_site
from rgbw_service.site.grid import GroundGrid


@pytest.fixture(scope="module")
def small() -> Dictionary:
    site = default_site(step=0.8)  # 10 × 10 points
    grid = GroundGrid(site.ground)
    fg = build_foreground_atoms(site.cameras[0], site.person, grid)
    ants = np.array([[a.x, a.y] for a in site.antennas])
    rt = RingTables(grid, ants, [a.id for a in site.antennas], fg.xy, FixedWidthBounds(1.2))
    return Dictionary(fg, rt, ring_weight=1.0)


def test_integral_image_box_sums() -> None:
    rng = np.random.default_rng(0)
    img = rng.random((7, 9))
    S = integral_image(img)
    assert S[3, 5] - S[1, 5] - S[3, 2] + S[1, 2] == pytest.approx(img[1:3, 2:5].sum())


def test_closed_forms_match_explicit_matrix(small: Dictionary) -> None:
    rng = np.random.default_rng(1)
    kinds = [0, 0b0011, 0b1111, 0b0100]
    F = rng.random(small.foreground.shape) < 0.2
    W = rng.integers(0, 3, size=small.rings.grid.shape).astype(np.float32)  # type: ignore[union-attr]
    A = small.matrix(kinds)
    b = small.observation_vector(F, W)
    ref = DenseProblem.from_matrix(A, b)
    prob = small.problem(F, W, kinds)
    np.testing.assert_allclose(prob.c0, ref.c0, rtol=1e-10, atol=1e-8)
    assert prob.bb == pytest.approx(ref.bb)
    np.testing.assert_allclose(dense_gram(prob), ref.gram, rtol=1e-10, atol=1e-8)
    rows = rng.choice(prob.n_atoms, 17, replace=False)
    atoms = rng.choice(prob.n_atoms, 5, replace=False)
    np.testing.assert_allclose(prob.columns(atoms, rows), ref.gram[np.ix_(rows, atoms)])


def test_paint_is_a_f_x(small: Dictionary) -> None:
    fg = small.foreground
    pos = np.array([0, 5, 17])
    w = np.array([0.5, 1.0, 2.0])
    x = np.zeros(fg.size)
    x[pos] = w
    img = fg.paint(w, pos)
    np.testing.assert_allclose(img.ravel(), fg.matrix() @ x)


def test_ring_scale_balances_one_ring_and_one_rectangle(small: Dictionary) -> None:
    rt = small.rings
    assert rt is not None
    ring = small.w_scale * np.median(rt.size[rt.size > 0])
    assert ring == pytest.approx(small.fill**2 * np.median(small.foreground.area))


def test_bad_inputs_are_clear(small: Dictionary) -> None:
    with pytest.raises(InputError, match="expected a mask of shape"):
        small.problem(np.zeros((3, 3)), None, [0])
    with pytest.raises(InputError, match="not an antenna subset"):
        small.problem(np.zeros(small.foreground.shape), None, [1 << 7])
    with pytest.raises(InputError, match="not one of the site's antennas"):
        small.kind_of(["nope"])


@pytest.fixture(scope="module")
def lopsided() -> Dictionary:
    """Antennas at irregular places, so ⟨ring_j(p), ring_k(q)⟩ ≠ ⟨ring_k(p), ring_j(q)⟩."""
    site = default_site(step=0.8)
    grid = GroundGrid(site.ground)
    fg = build_foreground_atoms(site.cameras[0], site.person, grid)
    ants = np.array([[0.3, 1.1], [7.2, 0.4], [5.5, 7.9], [1.7, 6.1]])
    rt = RingTables(grid, ants, ["a", "b", "c", "d"], fg.xy, FixedWidthBounds(1.2))
    return Dictionary(fg, rt, ring_weight=0.5, fill=0.43)


@pytest.mark.parametrize("per_device", [False, True])
def test_gram_and_gram_dot_match_explicit_matrix(lopsided: Dictionary, per_device: bool) -> None:
    rng = np.random.default_rng(2)
    kinds = [0b0011, 0b1111, 0b1111, 0b0100, 0]
    F = rng.random(lopsided.foreground.shape) < 0.2
    shape = lopsided.rings.grid.shape  # type: ignore[union-attr]
    imgs = [rng.integers(0, 3, size=shape).astype(float) for _ in kinds]
    kw = {"device_images": imgs} if per_device else {}
    W = None if per_device else imgs[0]
    A = lopsided.matrix(kinds, per_device=per_device)
    ref = DenseProblem.from_matrix(A, lopsided.observation_vector(F, W, kw.get("device_images")))
    prob = lopsided.problem(F, W, kinds, **kw)
    np.testing.assert_allclose(prob.c0, ref.c0, rtol=1e-10, atol=1e-8)
    assert prob.bb == pytest.approx(ref.bb)
    np.testing.assert_allclose(dense_gram(prob), ref.gram, rtol=1e-10, atol=1e-8)
    atoms = rng.choice(prob.n_atoms, 7, replace=False)
    x = rng.random(7)
    np.testing.assert_allclose(prob.gram_dot(atoms, x), ref.gram[:, atoms] @ x, atol=1e-8)


def test_per_device_blocks_do_not_overlap(lopsided: Dictionary) -> None:
    F = np.zeros(lopsided.foreground.shape)
    shape = lopsided.rings.grid.shape  # type: ignore[union-attr]
    prob = lopsided.problem(F, None, [0b1111, 0b1111], device_images=[np.zeros(shape)] * 2)
    m = lopsided.n_points
    G = dense_gram(prob)
    # same point, two devices: only the foreground overlaps (κ² · area)
    p = int(np.argmax(lopsided.foreground.area))
    assert G[p, m + p] == pytest.approx(lopsided.fill**2 * lopsided.foreground.area[p])
    assert G[p, p] > G[p, m + p]
