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
