"""Ring atoms (§4.2, Fig. 5): the expected ring image of a person standing at a ground point.

A person at ground point p is at ground distance d_j(p) from antenna j; a clean reading of that
antenna would give a ring of radial bounds ``[B_l(d_j(p)), B_h(d_j(p))]`` (Eq. 5, from the
fitted radio model). The expected ring image of p for a subset S of clean antennas is the sum
of those rings, a function of the distances alone.

Radial bins. We quantise distances to antennas in bins of width δ (half the grid step by
default). A ring *atom* covers the cells whose distance bin lies in the bin range of its bounds,
and the bounds of a point are evaluated at its own bin's centre. With that definition every
product the solvers need is a table look-up, exactly:

- ``⟨ring_j(p), W⟩ = v_j[bin_j(p)]`` with ``v_j`` a prefix-sum difference of W's radial
  histogram around antenna j (O(n_cells) per antenna per frame);
- ``⟨ring_j(p), ring_k(q)⟩ = T_jk[bin_j(p), bin_k(q)]``, where ``T_jk`` is a box sum of the
  joint histogram of (bin_j, bin_k) over the grid cells (built once per site).

The edges of an atom's ring differ from the radio pipeline's rasterised rings by at most one
bin (δ), which is small against ring widths of a metre or more.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from rgbw_service.errors import InputError
from rgbw_service.site.grid import GroundGrid


class RingBounds(Protocol):
    """The ring a clean antenna gives for a person at a known ground distance."""

    def expected_bounds(self, antenna: str, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Radial bounds ``(lo, hi)``, each of shape d.shape, metres, for distances ``d``."""
        ...


@dataclass(frozen=True)
class FixedWidthBounds:
    """Rings of a fixed width centred on the true distance (tests, synthetic W)."""

    width: float = 1.0

    def expected_bounds(self, antenna: str, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        d = np.asarray(d, dtype=float)
        return np.maximum(d - self.width / 2, 0.0), d + self.width / 2


class RingTables:
    """Per-site tables of the ring atoms of the candidate points.

    Parameters
    ----------
    grid : the ground grid (ring images have shape ``grid.shape``)
    antennas : ndarray of shape (n_antennas, 2): antenna ground positions, metres
    antenna_ids : ids in the same order
    points : ndarray of shape (m, 2): candidate ground points
    bounds : the expected ring of a clean antenna (Eq. 5)
    bin_width : δ, metres (default: half the grid step)

    Attributes
    ----------
    cell_bin : ndarray of shape (n_antennas, n_cells), int: distance bin of every grid cell
    point_bin : ndarray of shape (n_antennas, m), int: distance bin of every candidate point
    lo_bin, hi_bin : ndarray of shape (n_antennas, n_bins), int: inclusive bin range of the ring
        of a point in each bin
    cross : ndarray of shape (n_antennas, n_antennas, n_bins, n_bins): ``T_jk`` above
    size : ndarray of shape (n_antennas, m): cells of each point's ring (``T_jj`` diagonal)
    """

    def __init__(
        self,
        grid: GroundGrid,
        antennas: np.ndarray,
        antenna_ids: Sequence[str],
        points: np.ndarray,
        bounds: RingBounds,
        *,
        bin_width: float | None = None,
    ) -> None:
        pos = np.asarray(antennas, dtype=float).reshape(-1, 2)
        if len(antenna_ids) != len(pos):
            raise InputError("antenna_ids: expected one id per antenna position")
        self.grid = grid
        self.antenna_ids = tuple(antenna_ids)
        self.delta = float(bin_width if bin_width is not None else grid.step / 2)
        if not self.delta > 0:
            raise InputError(f"bin_width: expected a positive width, got {self.delta}")
        cells = grid.points
        dc = np.hypot(cells[None, :, 0] - pos[:, None, 0], cells[None, :, 1] - pos[:, None, 1])
        dp = np.hypot(points[None, :, 0] - pos[:, None, 0], points[None, :, 1] - pos[:, None, 1])
        self.n_bins = int(np.floor(max(dc.max(), dp.max()) / self.delta)) + 1
        nb = self.n_bins
        self.cell_bin = np.minimum((dc / self.delta).astype(np.int64), nb - 1)
        self.point_bin = np.minimum((dp / self.delta).astype(np.int64), nb - 1)
        centres = (np.arange(nb) + 0.5) * self.delta
        n_a = len(pos)
        self.lo_bin = np.zeros((n_a, nb), dtype=np.int64)
        self.hi_bin = np.zeros((n_a, nb), dtype=np.int64)
        for j, a in enumerate(self.antenna_ids):
            lo, hi = bounds.expected_bounds(a, centres)
            lo = np.maximum(np.asarray(lo, float), 0.0)
            hi = np.maximum(np.asarray(hi, float), lo)
            self.lo_bin[j] = np.clip((lo / self.delta).astype(np.int64), 0, nb - 1)
            self.hi_bin[j] = np.clip((hi / self.delta).astype(np.int64), 0, nb - 1)
        self.cross = np.zeros((n_a, n_a, nb, nb))
        for j in range(n_a):
            for k in range(n_a):
                self.cross[j, k] = self._box_table(j, k)
        diag = np.einsum("jjab->jab", self.cross)
        ar = np.arange(n_a)[:, None]
        self.size = diag[ar, self.point_bin, self.point_bin]

    def _box_table(self, j: int, k: int) -> np.ndarray:
        nb = self.n_bins
        joint = np.bincount(self.cell_bin[j] * nb + self.cell_bin[k], minlength=nb * nb)
        S = np.zeros((nb + 1, nb + 1))
        S[1:, 1:] = np.cumsum(np.cumsum(joint.reshape(nb, nb), axis=0), axis=1)
        r0, r1 = self.lo_bin[j][:, None], self.hi_bin[j][:, None] + 1
        c0, c1 = self.lo_bin[k][None, :], self.hi_bin[k][None, :] + 1
        return np.asarray(S[r1, c1] - S[r0, c1] - S[r1, c0] + S[r0, c0])

    @property
    def n_antennas(self) -> int:
        return len(self.antenna_ids)

    def correlate(self, W: np.ndarray) -> np.ndarray:
        """``⟨ring_j(p), W⟩`` for every antenna j and point p: ndarray of shape (n_antennas, m).

        ``W`` is a ring image of shape ``grid.shape`` (Eq. 7).
        """
        w = np.asarray(W, dtype=np.float64).ravel()
        if w.shape[0] != self.cell_bin.shape[1]:
            raise InputError(f"W: expected shape {self.grid.shape}, got {np.shape(W)}")
        nb = self.n_bins
        out = np.empty(self.point_bin.shape)
        for j in range(self.n_antennas):
            S = np.concatenate([[0.0], np.cumsum(np.bincount(self.cell_bin[j], w, nb))])
            v = S[self.hi_bin[j] + 1] - S[self.lo_bin[j]]
            out[j] = v[self.point_bin[j]]
        return out

    def overlap(self, p: int, j: int, subset: np.ndarray | None = None) -> np.ndarray:
        """``⟨ring_j(p), ring_k(q)⟩`` for every antenna k and point q: shape (n_antennas, len)."""
        pb = self.point_bin if subset is None else self.point_bin[:, subset]
        row = self.cross[j, :, self.point_bin[j, p], :]  # (n_antennas, n_bins)
        return np.take_along_axis(row, pb, axis=1)

    def images(self, p: int) -> np.ndarray:
        """The rings of point p for every antenna: bool ndarray of shape (n_antennas, n_cells)."""
        b = self.point_bin[:, p]
        ar = np.arange(self.n_antennas)
        lo, hi = self.lo_bin[ar, b], self.hi_bin[ar, b]
        return np.asarray((self.cell_bin >= lo[:, None]) & (self.cell_bin <= hi[:, None]))
