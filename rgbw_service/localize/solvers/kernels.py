"""Compiled (numba) kernels of the dictionary's closed forms (Gram blocks, ``Aᵀ(Ax)``).

The formulas are those of :mod:`rgbw_service.localize.dictionary`; the kernels only evaluate
them without Python-level temporaries. Atom index ``a = kind_position · m + p``.

Gram entry of row atom (kind r, point q) and column atom (kind c, point p)::

    (AᵀA)_{qp} = κ² · area(rect_q ∩ rect_p)
               + γ² · Σ_{j ∈ S_c} Σ_{k ∈ S_r} T_jk[bin_j(p), bin_k(q)]      (ring tables)

where the ring term is dropped between different blocks with per-device blocks. For a column
with many rows the inner double sum is factored through ``U_k[b] = Σ_{j ∈ S_c} T_jk[bin_j(p), b]``
(one contiguous table row per antenna pair), so an entry costs ``|S_r|`` look-ups.

``Aᵀ(Ax)`` for a sparse x is computed without any Gram column: the foreground part paints x
into the mask (a 2-D difference array) and box-sums it back through an integral image; the ring
part builds the expected ring image ``R = Σ_k f_k[bin_k(cell)]`` from one 1-D difference array
per antenna over distance bins, takes its radial histogram per antenna and reads every atom's
ring sum as a prefix-sum difference. Cost O(n_pix + n_antennas · n_cells + n_atoms), whatever the
number of non-zeros of x.

The solvers' kernels (:mod:`.active_set`, :mod:`.path_kernel`) reach the Gram matrix through
:func:`gram_block_any` and :func:`gram_dot_any`: the closed forms through an atom map (a
:class:`~.problem.SubsetProblem` of a dictionary problem), or a dense Gram matrix for any other
(small) :class:`~.problem.QuadProblem` (:func:`kernel_data`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple, TypeVar, cast

import numba
import numpy as np

from rgbw_service.localize.solvers.problem import (
    QuadProblem,
    ScaledProblem,
    SubsetProblem,
    dense_gram,
)

_F = TypeVar("_F", bound=Callable[..., Any])


def jit(f: _F) -> _F:
    """``numba.njit(cache=True)`` with the function's own type for mypy."""
    return cast(_F, numba.njit(cache=True, nogil=True)(f))


class GramTables(NamedTuple):
    """Everything the kernels need of one dictionary problem (contiguous arrays).

    Shapes as in :func:`gram_block` and :func:`gram_dot`; ``n_kinds`` kind entries of ``m``
    points each, masks of ``height × width`` pixels.
    """

    m: int
    n_kinds: int
    per_device: bool
    rects: np.ndarray
    height: int
    width: int
    k2: float
    point_bin: np.ndarray
    cross: np.ndarray
    cell_bin: np.ndarray
    lo_bin: np.ndarray
    hi_bin: np.ndarray
    memb: np.ndarray
    g2: float
    scale: np.ndarray


@jit
def gram_block(rows: np.ndarray, atoms: np.ndarray, t: GramTables) -> np.ndarray:
    """``(AᵀA)[rows, atoms]`` of a dictionary problem (no ridge; module text).

    Parameters
    ----------
    rows, atoms : int64 ndarrays of atom indices
    t : the problem's tables

    Returns
    -------
    ndarray of shape (len(rows), len(atoms))
    """
    m, per_device, rects, k2, g2 = t.m, t.per_device, t.rects, t.k2, t.g2
    point_bin, cross, memb = t.point_bin, t.cross, t.memb
    n_r = rows.shape[0]
    n_c = atoms.shape[0]
    n_a = point_bin.shape[0]
    nb = cross.shape[2]
    out = np.empty((n_r, n_c))
    U = np.zeros((n_a, nb))
    ring_on = g2 > 0.0 and n_a > 0
    for c in range(n_c):
        a = atoms[c]
        ka = a // m
        pa = a % m
        u0, v0, u1, v1 = rects[pa, 0], rects[pa, 1], rects[pa, 2], rects[pa, 3]
        n_in = 0
        if ring_on:
            for j in range(n_a):
                if memb[ka, j] > 0:
                    n_in += 1
        has_ring = n_in > 0
        # factor through U when the rows outnumber a table row's length
        use_u = has_ring and n_r * n_in > 2 * nb
        if use_u:
            U[:, :] = 0.0
            for j in range(n_a):
                if memb[ka, j] > 0:
                    bj = point_bin[j, pa]
                    for k in range(n_a):
                        for b in range(nb):
                            U[k, b] += cross[j, k, bj, b]
        for r in range(n_r):
            q = rows[r]
            kr = q // m
            pq = q % m
            du = min(u1, rects[pq, 2]) - max(u0, rects[pq, 0])
            dv = min(v1, rects[pq, 3]) - max(v0, rects[pq, 1])
            # κ² · area(rect_q ∩ rect_p)
            v = k2 * float(du * dv) if du > 0 and dv > 0 else 0.0
            if has_ring and (not per_device or kr == ka):
                s = 0.0
                if use_u:
                    for k in range(n_a):
                        if memb[kr, k] > 0:
                            s += U[k, point_bin[k, pq]]
                else:
                    for j in range(n_a):
                        if memb[ka, j] > 0:
                            bj = point_bin[j, pa]
                            for k in range(n_a):
                                if memb[kr, k] > 0:
                                    # ⟨ring_j(p), ring_k(q)⟩ = T_jk[bin_j(p), bin_k(q)]
                                    s += cross[j, k, bj, point_bin[k, pq]]
                v += g2 * s
            out[r, c] = v
    return out


@jit
def gram_dot(atoms: np.ndarray, x: np.ndarray, t: GramTables) -> np.ndarray:
    """``(AᵀA)[:, atoms] @ x`` for every atom (module text): ndarray of shape (n_kinds · m,).

    ``atoms`` int64 (k,), ``x`` float64 (k,).
    """
    m, n_kinds, per_device, rects, k2, g2 = t.m, t.n_kinds, t.per_device, t.rects, t.k2, t.g2
    height, width, memb = t.height, t.width, t.memb
    point_bin, cell_bin, lo_bin, hi_bin = t.point_bin, t.cell_bin, t.lo_bin, t.hi_bin
    out = np.zeros(n_kinds * m)
    # foreground: paint Σ x into a difference array, integrate twice, box-sum
    D = np.zeros((height + 1, width + 1))
    for i in range(atoms.shape[0]):
        w = x[i]
        if w == 0.0:
            continue
        p = atoms[i] % m
        u0, v0, u1, v1 = rects[p, 0], rects[p, 1], rects[p, 2], rects[p, 3]
        D[v0, u0] += w
        D[v0, u1] -= w
        D[v1, u0] -= w
        D[v1, u1] += w
    for v in range(1, height + 1):  # image = 2-D prefix sum of D
        for u in range(width + 1):
            D[v, u] += D[v - 1, u]
    for v in range(height + 1):
        for u in range(1, width + 1):
            D[v, u] += D[v, u - 1]
    S = np.zeros((height + 1, width + 1))  # integral image of the painted image
    for v in range(height):
        acc = 0.0
        for u in range(width):
            acc += D[v, u]
            S[v + 1, u + 1] = S[v, u + 1] + acc
    for q in range(m):
        u0, v0, u1, v1 = rects[q, 0], rects[q, 1], rects[q, 2], rects[q, 3]
        f = k2 * (S[v1, u1] - S[v0, u1] - S[v1, u0] + S[v0, u0])
        for i in range(n_kinds):
            out[i * m + q] = f
    n_a = point_bin.shape[0]
    if g2 <= 0.0 or n_a == 0:
        return out
    nb = lo_bin.shape[1]
    n_cells = cell_bin.shape[1]
    n_blocks = n_kinds if per_device else 1
    f_k = np.zeros((n_a, nb + 1))
    P = np.zeros((n_a, nb + 1))
    vj = np.zeros((n_a, nb))
    for blk in range(n_blocks):
        f_k[:, :] = 0.0
        hit = False
        for i in range(atoms.shape[0]):
            a = atoms[i]
            ka = a // m
            if (per_device and ka != blk) or x[i] == 0.0:
                continue
            p = a % m
            for k in range(n_a):
                if memb[ka, k] > 0:
                    b = point_bin[k, p]
                    f_k[k, lo_bin[k, b]] += x[i]
                    f_k[k, hi_bin[k, b] + 1] -= x[i]
                    hit = True
        if not hit:
            continue
        for k in range(n_a):
            for b in range(1, nb + 1):
                f_k[k, b] += f_k[k, b - 1]
        # R[cell] = Σ_k f_k[bin_k(cell)], radial histograms of R per antenna
        P[:, :] = 0.0
        for c in range(n_cells):
            r = 0.0
            for k in range(n_a):
                r += f_k[k, cell_bin[k, c]]
            for j in range(n_a):
                P[j, cell_bin[j, c] + 1] += r
        for j in range(n_a):
            for b in range(1, nb + 1):
                P[j, b] += P[j, b - 1]
            for b in range(nb):
                # ⟨ring_j(bin b), R⟩ = prefix-sum difference over the ring's bin range
                vj[j, b] = P[j, hi_bin[j, b] + 1] - P[j, lo_bin[j, b]]
        lo_k = blk if per_device else 0
        hi_k = blk + 1 if per_device else n_kinds
        for i in range(lo_k, hi_k):
            for q in range(m):
                s = 0.0
                for j in range(n_a):
                    if memb[i, j] > 0:
                        s += vj[j, point_bin[j, q]]
                out[i * m + q] += g2 * s
    return out


@jit
def grown1(a: np.ndarray, cap: int) -> np.ndarray:
    """1-D ``a`` copied into zeros of length ``cap``."""
    b = np.zeros(cap, dtype=a.dtype)
    b[: a.shape[0]] = a
    return b


@jit
def grown2(a: np.ndarray, cap: int) -> np.ndarray:
    """2-D ``a`` copied into zeros of shape (cap, cap)."""
    b = np.zeros((cap, cap))
    b[: a.shape[0], : a.shape[1]] = a
    return b


@jit
def gram_dot_any(
    S: np.ndarray, x: np.ndarray, G: np.ndarray, t: GramTables, sub: np.ndarray, n: int
) -> np.ndarray:
    """``(AᵀA)[:, S] @ x`` over the n atoms: dense G, or the tables through ``sub``.

    With ``t.scale`` s (a column-scaled dictionary A·diag(s), indexed like the tables' atoms):
    ``s ⊙ ((AᵀA)[:, S] (s_S ⊙ x))``.
    """
    if G.shape[0] > 0:
        out = np.zeros(n)
        for i in range(S.shape[0]):
            xi = x[i]
            for j in range(n):
                out[j] += G[j, S[i]] * xi
        return out
    aS = sub[S]
    if t.scale.shape[0] > 0:
        full = gram_dot(aS, x * t.scale[aS], t)
        return np.asarray(full[sub] * t.scale[sub])
    full = gram_dot(aS, x, t)
    return np.asarray(full[sub])


@jit
def gram_block_any(
    rows: np.ndarray, cols: np.ndarray, G: np.ndarray, t: GramTables, sub: np.ndarray
) -> np.ndarray:
    """``(AᵀA)[rows, cols]``: dense G, or the tables through ``sub`` (times ``s_r s_c`` with
    ``t.scale``)."""
    if G.shape[0] > 0:
        B = np.empty((rows.shape[0], cols.shape[0]))
        for r in range(rows.shape[0]):
            for c in range(cols.shape[0]):
                B[r, c] = G[rows[r], cols[c]]
        return B
    ar, ac = sub[rows], sub[cols]
    B = gram_block(ar, ac, t)
    if t.scale.shape[0] > 0:
        for r in range(ar.shape[0]):
            sr = t.scale[ar[r]]
            for c in range(ac.shape[0]):
                B[r, c] *= sr * t.scale[ac[c]]
    return B


NO_TABLES = GramTables(
    m=1,
    n_kinds=1,
    per_device=False,
    rects=np.zeros((1, 4), dtype=np.int64),
    height=1,
    width=1,
    k2=0.0,
    point_bin=np.zeros((0, 1), dtype=np.int64),
    cross=np.zeros((0, 0, 1, 1)),
    cell_bin=np.zeros((0, 0), dtype=np.int64),
    lo_bin=np.zeros((0, 1), dtype=np.int64),
    hi_bin=np.zeros((0, 1), dtype=np.int64),
    memb=np.zeros((1, 0)),
    g2=0.0,
    scale=np.zeros(0),
)


def kernel_data(
    problem: QuadProblem, dense_limit: int | None = None
) -> tuple[np.ndarray, GramTables, np.ndarray] | None:
    """(dense G, tables, atom map) of the compiled kernels for ``problem``.

    A problem with ``kernel_tables()`` (the dictionary's), a :class:`SubsetProblem` of one, or
    a :class:`ScaledProblem` of either (o-lasso's re-weighted rounds) uses the closed forms
    through the atom map (G empty; the scale in ``GramTables.scale``); any other its dense Gram
    matrix, or None if it has more than ``dense_limit`` atoms.
    """
    inner = problem.base if isinstance(problem, ScaledProblem) else problem
    base: object = inner.base if isinstance(inner, SubsetProblem) else inner
    tables = getattr(base, "kernel_tables", None)
    if tables is not None:
        n = problem.n_atoms
        sub = inner.atoms if isinstance(inner, SubsetProblem) else np.arange(n)
        sub = np.ascontiguousarray(sub, dtype=np.int64)
        t: GramTables = tables()
        if isinstance(problem, ScaledProblem):
            full = np.ones(int(getattr(base, "n_atoms", n)))
            full[sub] = problem.scale
            t = t._replace(scale=full)
        return np.zeros((0, 0)), t, sub
    if dense_limit is not None and problem.n_atoms > dense_limit:
        return None
    G = np.ascontiguousarray(dense_gram(problem), dtype=np.float64)
    return G, NO_TABLES, np.zeros(0, dtype=np.int64)
