"""The quadratic data every ℓ1 solver here works on, without forming the dictionary.

For a dictionary A (n_rows × n_atoms, nonnegative) and observation b, the problems

    min_x ½‖b − Ax‖² + ½τ‖x‖² + λ·1ᵀx,  x ≥ 0          (Eq. 8, x ≥ 0, ridge τ)

only need ``c0 = Aᵀb``, ``‖b‖²`` and columns of the Gram matrix ``AᵀA``. A :class:`QuadProblem`
supplies those; the dictionary computes them in closed form, :class:`DenseProblem` from an
explicit matrix (tests and references).

The ridge τ (tiny against atom norms) makes the problem strictly convex, so its solution is
unique: far-away ground points can share a pixel rectangle, and without it two solvers could
return different optima of equal cost, which no equivalence test could compare.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from rgbw_service.errors import InputError


class QuadProblem(Protocol):
    """Quadratic data of a nonnegative dictionary and an observation."""

    @property
    def n_atoms(self) -> int: ...

    @property
    def c0(self) -> np.ndarray:
        """``Aᵀb``, ndarray of shape (n_atoms,)."""
        ...

    @property
    def bb(self) -> float:
        """``‖b‖²``."""
        ...

    @property
    def ridge(self) -> float:
        """τ ≥ 0."""
        ...

    def columns(self, atoms: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """``(AᵀA)[rows, atoms]`` without the ridge: ndarray of shape (len(rows), len(atoms)).

        ``rows`` None means every atom.
        """
        ...


class DenseProblem:
    """A :class:`QuadProblem` from an explicit Gram matrix.

    Parameters
    ----------
    gram : ndarray of shape (n_atoms, n_atoms), ``AᵀA`` (symmetric, elementwise ≥ 0)
    c0 : ndarray of shape (n_atoms,), ``Aᵀb``
    bb : ``‖b‖²``
    ridge : τ ≥ 0
    """

    def __init__(self, gram: np.ndarray, c0: np.ndarray, bb: float, ridge: float = 0.0) -> None:
        G = np.asarray(gram, dtype=float)
        c = np.asarray(c0, dtype=float).ravel()
        if G.ndim != 2 or G.shape != (c.size, c.size):
            raise InputError(f"gram: expected shape ({c.size}, {c.size}), got {G.shape}")
        if ridge < 0:
            raise InputError(f"ridge: expected τ ≥ 0, got {ridge}")
        self._G, self._c0, self._bb, self._ridge = G, c, float(bb), float(ridge)

    @classmethod
    def from_matrix(cls, A: np.ndarray, b: np.ndarray, ridge: float = 0.0) -> DenseProblem:
        """From a dictionary A of shape (n_rows, n_atoms) and b of shape (n_rows,)."""
        A = np.asarray(A, dtype=float)
        b = np.asarray(b, dtype=float).ravel()
        if A.ndim != 2 or A.shape[0] != b.size:
            raise InputError(f"A, b: shapes {A.shape} and {b.shape} do not match")
        return cls(A.T @ A, A.T @ b, float(b @ b), ridge)

    @property
    def n_atoms(self) -> int:
        return int(self._c0.size)

    @property
    def c0(self) -> np.ndarray:
        return self._c0

    @property
    def bb(self) -> float:
        return self._bb

    @property
    def ridge(self) -> float:
        return self._ridge

    @property
    def gram(self) -> np.ndarray:
        return self._G

    def columns(self, atoms: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        cols = self._G[:, np.asarray(atoms, dtype=np.int64)]
        return cols if rows is None else cols[np.asarray(rows, dtype=np.int64)]


class ScaledProblem:
    """The problem of the dictionary ``A·diag(s)``: weighted ℓ1 as a plain ℓ1 problem.

    ``min ½‖b − Ax‖² + λ Σ w_j x_j`` equals, with ``x = s ⊙ z`` and ``s = 1 / w``, the problem
    ``min ½‖b − A diag(s) z‖² + λ 1ᵀz``. (The ridge applies to z.)
    """

    def __init__(self, base: QuadProblem, scale: np.ndarray) -> None:
        self.base, self.scale = base, np.asarray(scale, dtype=float)
        self._c0: np.ndarray = np.asarray(self.scale * base.c0)

    @property
    def n_atoms(self) -> int:
        return self.base.n_atoms

    @property
    def c0(self) -> np.ndarray:
        return self._c0

    @property
    def bb(self) -> float:
        return self.base.bb

    @property
    def ridge(self) -> float:
        return self.base.ridge

    def columns(self, atoms: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        cols = self.base.columns(atoms, rows)
        rs = self.scale if rows is None else self.scale[np.asarray(rows, dtype=np.int64)]
        return np.asarray(rs[:, None] * cols * self.scale[np.asarray(atoms, dtype=np.int64)])


def dense_gram(problem: QuadProblem) -> np.ndarray:
    """The whole Gram matrix ``AᵀA``, ndarray of shape (n_atoms, n_atoms) (small problems)."""
    return np.asarray(problem.columns(np.arange(problem.n_atoms)))


def objective(problem: QuadProblem, x: np.ndarray, lam: float = 0.0) -> float:
    """``½‖b − Ax‖² + ½τ‖x‖² + λ·1ᵀx`` for x of shape (n_atoms,)."""
    return 0.5 * residual_sq(problem, x) + 0.5 * problem.ridge * float(x @ x) + lam * float(x.sum())


def residual_sq(problem: QuadProblem, x: np.ndarray) -> float:
    """``‖b − Ax‖²`` from the quadratic data (x of shape (n_atoms,))."""
    x = np.asarray(x, dtype=float)
    nz = np.flatnonzero(x)
    if nz.size == 0:
        return problem.bb
    xs = x[nz]
    Gss = problem.columns(nz, nz)
    return float(problem.bb - 2.0 * problem.c0[nz] @ xs + xs @ Gss @ xs)


class SubsetProblem:
    """The problem restricted to a subset of the atoms of another :class:`QuadProblem`.

    Parameters
    ----------
    base : the full problem
    atoms : int ndarray of shape (k,), the atoms of ``base`` kept, in this order
    """

    def __init__(self, base: QuadProblem, atoms: np.ndarray) -> None:
        self.base = base
        self.atoms = np.asarray(atoms, dtype=np.int64)
        self._c0: np.ndarray = np.asarray(base.c0[self.atoms])
        self._key: tuple[object, np.ndarray] | None = None

    @property
    def n_atoms(self) -> int:
        return int(self.atoms.size)

    @property
    def c0(self) -> np.ndarray:
        return self._c0

    @property
    def bb(self) -> float:
        return self.base.bb

    @property
    def ridge(self) -> float:
        return self.base.ridge

    def columns(self, atoms: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        # keep the identity of the mapped row array stable (the base may cache on it)
        if self._key is None or self._key[0] is not rows:
            mapped = self.atoms if rows is None else self.atoms[np.asarray(rows, dtype=np.int64)]
            self._key = (rows, mapped)
        return self.base.columns(self.atoms[np.asarray(atoms, dtype=np.int64)], self._key[1])
