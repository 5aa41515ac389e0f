"""The multi-modal dictionary A of §4.2 (Fig. 5) and its per-frame quadratic data.

Columns. For every candidate ground point p (its person rectangle is visible) and every *kind*
κ, one atom::

    a_{κ,p} = [ a_F(p) ; γ · Σ_{j ∈ S_κ} ring_j(p) ]

where ``a_F(p)`` is the binary person rectangle in the mask (:mod:`.foreground`), ``ring_j(p)``
the expected ring of antenna j for a person at p (:mod:`.rings`) and ``S_κ`` an antenna subset
encoded as a bit mask (bit j = antenna j). Kind 0 (no antenna) is the foreground-only atom of
the people who send no W data; the other kinds are the incomplete atoms of the antenna subsets
the noise detector left. Kinds are chosen per frame (those that occur), so the ring part is
never built for the 2^n_antennas − 1 subsets that do not. Atom index = ``kind_position · m + p``.

Expected foreground. The person model's rectangle is the bounding box of a camera-facing
rectangle of the person's width; a real silhouette fills about half of it (κ ≈ 0.53 measured
on a calibration walk). An atom is the *expected* observation, so its rectangle pixels have
the value κ, not 1: then one person is one unit of x (the least-squares coefficient of a lone
person is 1), which Algorithm 1's ‖x‖₁ = N and the detection threshold both rely on. With
binary atoms a person would weigh about κ and N units of mass could only be spent on ghosts.

Scaling rings against pixels. Foreground rows count mask pixels (160 × 120 = 19 200 of them),
ring rows count ground cells (6 400 at a 0.1 m step); a person's rectangle covers a few hundred
pixels, one of its rings a few thousand cells, and both numbers change with the mask size and
the grid step. The W rows are therefore weighted by γ, with

    γ² = ring_weight · κ² · median_p ‖rect(p)‖² / median_{p,j} ‖ring_j(p)‖²,

so that with ``ring_weight`` = 1 one clean ring weighs as much in ‖b − Ax‖² as the rectangle of
a typical person, whatever the resolutions. Without it the ring rows (10× more mass) would decide
alone and the foreground, the precise modality, would barely matter; with a small γ the W data
would no longer separate people the camera cannot tell apart. The weight is a single scalar on
all ring rows, so x keeps its meaning (x_p ≈ 1 per person) and ‖x‖₁ = N stays right.

Per-device blocks (beyond the paper). The summed W cannot tell whose ring is whose. With
``device_images`` the observation is ``b = [F; γW₁; …; γW_K]`` and the atom of (kind entry i,
point p) is ``[κ·rect(p); γ·Σ_{j∈S_i} ring_j(p) in block i only]``: the ring part of the Gram
matrix is zero between atoms of different blocks, the foreground part is unchanged.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence

import numpy as np

from rgbw_service.errors import InputError
from rgbw_service.localize.foreground import ForegroundAtoms
from rgbw_service.localize.rings import RingTables
from rgbw_service.localize.solvers import kernels

FOREGROUND_ONLY = 0
"""The kind of the foreground-only atoms (no antenna)."""

DEFAULT_FILL = 0.53
"""κ: the median least-squares coefficient ⟨rect, F⟩ / ‖rect‖² of the person rectangle at the
true position on a lone person's mask, measured on a simulated calibration walk (300 s, seed
5, every 10th frame, 450 frames; quartiles 0.44–0.61) with the camera-facing person rectangles
(``docs/localization.md``). It was 0.43 with the older, √2-too-wide rectangles."""


class Dictionary:
    """The dictionary of one site and camera; frame problems are built from it.

    Parameters
    ----------
    foreground : the rectangle atoms of the candidate points
    rings : ring tables of the same points (None: foreground-only dictionary)
    ring_weight : the ``ring_weight`` of γ² (module text)
    fill : κ, the value of a rectangle's pixels in its atom (module text)
    ridge : τ as a share of the median atom norm ‖a_F‖² (strict convexity, ``problem.py``)
    """

    def __init__(
        self,
        foreground: ForegroundAtoms,
        rings: RingTables | None = None,
        *,
        ring_weight: float = 1.0,
        fill: float = DEFAULT_FILL,
        ridge: float = 1e-3,
    ) -> None:
        if rings is not None and rings.point_bin.shape[1] != foreground.size:
            raise InputError("rings: tables are for another set of candidate points")
        if ring_weight < 0 or ridge < 0:
            raise InputError("ring_weight and ridge must be ≥ 0")
        if not 0 < fill <= 1:
            raise InputError(f"fill: expected κ in (0, 1], got {fill}")
        self.foreground = foreground
        self.rings = rings
        self.fill = float(fill)
        med_area = fill * fill * float(np.median(foreground.area))
        if rings is not None:
            med_ring = float(np.median(rings.size[rings.size > 0])) if rings.size.any() else 1.0
            self.w_scale = ring_weight * med_area / med_ring
        else:
            self.w_scale = 0.0
        self.ridge = ridge * med_area

    @property
    def n_points(self) -> int:
        return self.foreground.size

    def restrict(self, positions: np.ndarray) -> Dictionary:
        """The dictionary of a subset of its candidate points (same γ, κ and τ).

        ``positions`` is an int ndarray of candidate positions; the result shares the tables.
        """
        pos = np.asarray(positions, dtype=np.int64)
        fg = self.foreground
        sub = copy.copy(self)
        sub.foreground = ForegroundAtoms(
            shape=fg.shape,
            index=fg.index[pos],
            xy=fg.xy[pos],
            rects=fg.rects[pos],
            area=fg.area[pos],
        )
        if self.rings is not None:
            rt = copy.copy(self.rings)
            rt.point_bin = self.rings.point_bin[:, pos]
            rt.size = self.rings.size[:, pos]
            sub.rings = rt
        return sub

    def supported(self, F: np.ndarray, min_support: float) -> np.ndarray:
        """Candidate positions whose rectangle is at least ``min_support`` foreground.

        The share is ``box_sum(F) / area``; returns an int ndarray of positions.
        """
        share = self.foreground.correlate(F) / self.foreground.area
        return np.flatnonzero(share >= min_support)

    @property
    def n_antennas(self) -> int:
        return 0 if self.rings is None else self.rings.n_antennas

    def kind_of(self, antennas: Sequence[str]) -> int:
        """The bit mask of an antenna subset given by ids (unknown ids raise InputError)."""
        if self.rings is None:
            raise InputError("this dictionary has no ring atoms (no radio model)")
        ids = self.rings.antenna_ids
        k = 0
        for a in antennas:
            if a not in ids:
                raise InputError(f"antenna {a!r} is not one of the site's antennas {ids}")
            k |= 1 << ids.index(a)
        return k

    def membership(self, kinds: Sequence[int]) -> np.ndarray:
        """Antenna membership of kinds: ndarray of shape (len(kinds), n_antennas), float."""
        n_a = self.n_antennas
        ks = np.asarray(kinds, dtype=np.int64).reshape(-1)
        bad = (ks < 0) | (ks >= (1 << n_a)) | ((ks != 0) & (self.rings is None))
        if bad.any():
            raise InputError(f"kind {int(ks[bad][0])}: not an antenna subset of this dictionary")
        return np.asarray((ks[:, None] >> np.arange(n_a)) & 1, dtype=np.float64)

    def problem(
        self,
        F: np.ndarray,
        W: np.ndarray | None,
        kinds: Sequence[int],
        *,
        device_images: Sequence[np.ndarray] | None = None,
    ) -> DictionaryProblem:
        """The quadratic data of ``min ½‖b − Ax‖²`` over the atoms of ``kinds``.

        Parameters
        ----------
        F : ndarray of shape (H, W): the foreground part of b (binary mask, or a residual)
        W : ndarray of shape grid.shape: the ring part of b before weighting (None: zero);
            ignored when ``device_images`` is given
        kinds : the kinds whose atoms form the columns, in this order
        device_images : per-device ring blocks (module text, "Per-device blocks"): one ring
            image of shape grid.shape per entry of ``kinds``; then b = [F; γW₁; …; γW_K] and
            the atoms of ``kinds[i]`` have their ring part in block i only
        """
        return DictionaryProblem(self, F, W, tuple(kinds), device_images=device_images)

    def matrix(self, kinds: Sequence[int], *, per_device: bool = False) -> np.ndarray:
        """The explicit dictionary for ``kinds``: dense ndarray of shape (n_pix + B·n_cells, K·m).

        B = 1 (summed W, Eq. 7) or, with ``per_device``, B = K ring blocks (one per kind entry,
        the kind-0 block stays empty). For tests and references on small sites only.
        """
        AF = self.fill * self.foreground.matrix().toarray()
        M = self.membership(kinds)
        m = self.n_points
        K = len(kinds)
        n_cells = 0 if self.rings is None else self.rings.cell_bin.shape[1]
        n_blocks = K if per_device else 1
        out = np.zeros((AF.shape[0] + n_blocks * n_cells, K * m))
        g = np.sqrt(self.w_scale)
        for i in range(K):
            out[: AF.shape[0], i * m : (i + 1) * m] = AF
        if self.rings is not None and n_cells:
            for p in range(m):
                R = self.rings.images(p).astype(float)  # (n_antennas, n_cells)
                for i in range(K):
                    r0 = AF.shape[0] + (i if per_device else 0) * n_cells
                    out[r0 : r0 + n_cells, i * m + p] = g * (M[i] @ R)
        return out

    def paint(self, weights: np.ndarray, positions: np.ndarray) -> np.ndarray:
        """``A_F x`` (the foreground rows) for a sparse x: ndarray of shape (H, W)."""
        painted: np.ndarray = self.fill * self.foreground.paint(weights, positions)
        return painted

    def observation_vector(
        self,
        F: np.ndarray,
        W: np.ndarray | None,
        device_images: Sequence[np.ndarray] | None = None,
    ) -> np.ndarray:
        """``b = [F; γW]`` (Eq. 7), or ``[F; γW₁; …; γW_K]`` with ``device_images``.

        Returns a vector of shape (n_pix + B·n_cells,).
        """
        n_cells = 0 if self.rings is None else self.rings.cell_bin.shape[1]
        g = np.sqrt(self.w_scale)
        if device_images is not None:
            parts = [np.asarray(Wi, float).ravel() * g for Wi in device_images]
            return np.concatenate([np.asarray(F, float).ravel(), *parts])
        w = np.zeros(n_cells) if W is None else np.asarray(W, float).ravel()
        return np.concatenate([np.asarray(F, float).ravel(), g * w])


class DictionaryProblem:
    """:class:`~rgbw_service.localize.solvers.problem.QuadProblem` of a dictionary and b.

    All products are closed forms (integral image, rectangle overlaps, ring tables), computed
    for whole blocks of atoms at once. With per-device blocks (``device_images``) the ring part
    of ``(AᵀA)[(q, k), (p, i)]`` is zero unless k = i (different blocks do not overlap).
    """

    def __init__(
        self,
        dictionary: Dictionary,
        F: np.ndarray,
        W: np.ndarray | None,
        kinds: tuple[int, ...],
        *,
        device_images: Sequence[np.ndarray] | None = None,
    ) -> None:
        fg = dictionary.foreground
        F = np.asarray(F, dtype=np.float64)
        if F.shape != fg.shape:
            raise InputError(f"F: expected a mask of shape {fg.shape}, got {F.shape}")
        self.dictionary = dictionary
        self.kinds = kinds
        self.M = dictionary.membership(kinds)
        self.per_device = device_images is not None
        m = fg.size
        self._m = m
        kappa = dictionary.fill
        self._k2 = kappa * kappa
        cF = kappa * fg.correlate(F)
        c = np.tile(cF, len(kinds))
        bb = float(np.sum(F * F))
        g2 = dictionary.w_scale
        rings = dictionary.rings
        if device_images is not None:
            if len(device_images) != len(kinds):
                raise InputError("device_images: expected one ring image per kind entry")
            if rings is not None:
                for i, Wi in enumerate(device_images):
                    Wf = np.asarray(Wi, dtype=np.float64)
                    bb += g2 * float(np.sum(Wf * Wf))
                    if self.M[i].any():
                        U = rings.correlate(Wf)  # (n_antennas, m)
                        c[i * m : (i + 1) * m] += g2 * (self.M[i] @ U)
        elif W is not None and rings is not None and self.M.any():
            Wf = np.asarray(W, dtype=np.float64)
            U = rings.correlate(Wf)  # (n_antennas, m)
            c = c + g2 * (self.M @ U).ravel()
            bb += g2 * float(np.sum(Wf * Wf))
        self._c0 = c
        self._bb = bb
        self._kt: kernels.GramTables | None = None

    @property
    def n_atoms(self) -> int:
        return len(self.kinds) * self._m

    @property
    def c0(self) -> np.ndarray:
        return self._c0

    @property
    def bb(self) -> float:
        return self._bb

    @property
    def ridge(self) -> float:
        return self.dictionary.ridge

    def split(self, atoms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(kind position, point position) of atom indices."""
        a = np.asarray(atoms, dtype=np.int64)
        return a // self._m, a % self._m

    def kernel_tables(self) -> kernels.GramTables:
        """The arrays of the compiled kernels (:mod:`..solvers.kernels`), built once."""
        if self._kt is None:
            d = self.dictionary
            rings = d.rings
            i64 = np.int64
            if rings is None:
                zb = np.zeros((0, 1), dtype=i64)
                tabs = (np.zeros((0, self._m), i64), np.zeros((0, 0, 1, 1)), zb, zb, zb)
            else:
                tabs = (rings.point_bin, rings.cross, rings.cell_bin, rings.lo_bin, rings.hi_bin)
            pb, cross, cb, lo, hi = tabs
            H, W = d.foreground.shape
            self._kt = kernels.GramTables(
                m=self._m,
                n_kinds=len(self.kinds),
                per_device=self.per_device,
                rects=np.ascontiguousarray(d.foreground.rects, dtype=i64),
                height=int(H),
                width=int(W),
                k2=self._k2,
                point_bin=np.ascontiguousarray(pb, dtype=i64),
                cross=np.ascontiguousarray(cross, dtype=np.float64),
                cell_bin=np.ascontiguousarray(cb, dtype=i64),
                lo_bin=np.ascontiguousarray(lo, dtype=i64),
                hi_bin=np.ascontiguousarray(hi, dtype=i64),
                memb=np.ascontiguousarray(self.M, dtype=np.float64),
                g2=float(d.w_scale) if rings is not None and self.M.any() else 0.0,
                scale=np.zeros(0),
            )
        return self._kt

    def columns(self, atoms: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        t = self.kernel_tables()
        rows_ = np.arange(self.n_atoms) if rows is None else rows
        return np.asarray(
            kernels.gram_block(
                np.ascontiguousarray(rows_, dtype=np.int64),
                np.ascontiguousarray(atoms, dtype=np.int64),
                t,
            )
        )

    def gram_dot(self, atoms: np.ndarray, x: np.ndarray) -> np.ndarray:
        """``(AᵀA)[:, atoms] @ x`` for every atom, matrix-free: ndarray of shape (n_atoms,).

        ``Aᵀ(A x)``: the foreground part paints x into the mask and box-sums it back, the ring
        part builds each block's expected ring image from radial difference arrays and
        correlates it (:func:`..solvers.kernels.gram_dot`; O(n_pix + n_cells + n_atoms),
        independent of the number of non-zeros of x).
        """
        return np.asarray(
            kernels.gram_dot(
                np.ascontiguousarray(atoms, dtype=np.int64),
                np.ascontiguousarray(x, dtype=np.float64),
                self.kernel_tables(),
            )
        )
