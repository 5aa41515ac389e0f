"""Foreground atoms (§4.2): the person model's image rectangle for every visible ground point.

An atom is the binary image of the rectangle ``person_rects`` gives for the point. We never
store the n_pixels × m matrix: every product the solvers need has a closed form on rectangles,

- ``(A_Fᵀ F)_p`` is a box sum of F, read from its integral image in O(1) per point;
- ``(A_Fᵀ A_F)_pq`` is the area of the intersection of rectangles p and q, O(1) per pair;

so one Gram column costs O(m) and a correlation vector O(n_pixels + m).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from rgbw_service.errors import InputError
from rgbw_service.site.camera import person_rects
from rgbw_service.site.grid import GroundGrid
from rgbw_service.site.model import Camera, Person


def integral_image(image: np.ndarray) -> np.ndarray:
    """Summed-area table with a zero first row and column.

    Parameters
    ----------
    image : ndarray of shape (H, W)

    Returns
    -------
    ndarray of shape (H + 1, W + 1), float64: ``S[v, u] = image[:v, :u].sum()``.
    """
    img = np.asarray(image, dtype=np.float64)
    S = np.zeros((img.shape[0] + 1, img.shape[1] + 1))
    np.cumsum(np.cumsum(img, axis=0), axis=1, out=S[1:, 1:])
    return S


@dataclass(frozen=True)
class ForegroundAtoms:
    """The rectangles of the candidate ground points.

    Attributes
    ----------
    shape : (H, W) of the foreground mask
    index : ndarray of shape (m,), int: flat ground-grid index of each candidate point
    xy : ndarray of shape (m, 2): the candidate points, metres
    rects : ndarray of shape (m, 4), int: ``u0, v0, u1, v1`` half-open pixel bounds
    area : ndarray of shape (m,), float: ``‖a_p‖² = (u1 − u0)(v1 − v0)``
    """

    shape: tuple[int, int]
    index: np.ndarray
    xy: np.ndarray
    rects: np.ndarray
    area: np.ndarray

    @property
    def size(self) -> int:
        """Number of candidate points m."""
        return int(self.index.shape[0])

    def correlate(self, image: np.ndarray) -> np.ndarray:
        """``A_Fᵀ image``: the box sum of ``image`` (shape (H, W)) over every rectangle, (m,)."""
        S = integral_image(image)
        u0, v0, u1, v1 = self.rects.T
        return np.asarray(S[v1, u1] - S[v0, u1] - S[v1, u0] + S[v0, u0])

    def overlap(self, p: int, subset: np.ndarray | None = None) -> np.ndarray:
        """``(A_Fᵀ A_F)[subset, p]``: intersection areas of rectangle p with the others.

        ``subset`` is an int ndarray of candidate positions (None: all m); returns float64
        of the same length.
        """
        r = self.rects if subset is None else self.rects[subset]
        q = self.rects[p]
        du = np.minimum(r[:, 2], q[2]) - np.maximum(r[:, 0], q[0])
        dv = np.minimum(r[:, 3], q[3]) - np.maximum(r[:, 1], q[1])
        return np.asarray(np.maximum(du, 0) * np.maximum(dv, 0), dtype=np.float64)

    def paint(self, weights: np.ndarray, positions: np.ndarray) -> np.ndarray:
        """``A_F x`` for a sparse x: ndarray of shape (H, W), float64.

        ``positions`` (k,) are candidate positions and ``weights`` (k,) their coefficients.
        """
        H, W = self.shape
        w = np.asarray(weights, dtype=np.float64).ravel()
        pos = np.asarray(positions, dtype=np.int64).ravel()
        if w.shape != pos.shape:
            raise InputError(f"weights, positions: lengths {w.size} and {pos.size} differ")
        u0, v0, u1, v1 = self.rects[pos].T
        # 2-D difference array of the rectangles, integrated twice
        D = np.zeros((H + 1) * (W + 1))
        np.add.at(D, v0 * (W + 1) + u0, w)
        np.add.at(D, v0 * (W + 1) + u1, -w)
        np.add.at(D, v1 * (W + 1) + u0, -w)
        np.add.at(D, v1 * (W + 1) + u1, w)
        D2 = D.reshape(H + 1, W + 1)
        return np.asarray(np.cumsum(np.cumsum(D2, axis=0), axis=1)[:H, :W])

    def matrix(self) -> sp.csc_matrix:
        """The explicit dictionary block, sparse CSC of shape (H·W, m), for references/tests."""
        H, W = self.shape
        cols: list[np.ndarray] = []
        for u0, v0, u1, v1 in self.rects:
            vv, uu = np.meshgrid(np.arange(v0, v1), np.arange(u0, u1), indexing="ij")
            cols.append(np.sort((vv * W + uu).ravel()))
        indptr = np.concatenate([[0], np.cumsum([len(c) for c in cols])])
        indices = np.concatenate(cols) if cols else np.zeros(0, dtype=np.int64)
        data = np.ones(len(indices))
        return sp.csc_matrix((data, indices, indptr), shape=(H * W, self.size))


def build_foreground_atoms(camera: Camera, person: Person, grid: GroundGrid) -> ForegroundAtoms:
    """The foreground atoms of every grid point whose person rectangle is visible.

    Raises
    ------
    InputError
        If no grid point is visible from the camera.
    """
    rects, visible = person_rects(camera, person, grid.points)
    idx = np.flatnonzero(visible)
    if idx.size == 0:
        raise InputError(f"camera {camera.id}: no ground grid point is visible")
    r = rects[idx].astype(np.int64)
    area = ((r[:, 2] - r[:, 0]) * (r[:, 3] - r[:, 1])).astype(np.float64)
    for a in (idx, r, area):
        a.setflags(write=False)
    xy = grid.points[idx]
    return ForegroundAtoms(
        shape=(camera.height, camera.width), index=idx, xy=xy, rects=r, area=area
    )
