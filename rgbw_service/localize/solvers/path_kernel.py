"""The homotopy's segment loop (:mod:`.homotopy`) as one compiled call.

The same algorithm, the same events and the same stopping rules as the numpy loop
``homotopy._run_numpy`` (kept as the readable reference and tested equal): on the active set S
the direction solves ``(AᵀA + τI)_SS d = 1`` (``d = Ginv·1`` with Ginv updated by bordering and
Schur complements, re-factored every 50 segments), the correlations move as ``c ← c − t·a``
with ``a = (AᵀA + τI)_{:,S} d``, and the step t is the smallest of the join, leave, floor and
stopping-rule events. Gram columns of joining atoms come from the dictionary's closed forms
(:mod:`.kernels`) or a dense Gram matrix, through :func:`.kernels.gram_block_any`.
"""

from __future__ import annotations

import numpy as np

from rgbw_service.localize.solvers.kernels import GramTables, gram_block_any, grown2, jit

_TINY = 1e-12


@jit
def _stop_residual(R0: float, a1: float, a2: float, eps_sq: float) -> float:
    """Smallest t > 0 with R0 + 2·a1·t + a2·t² = eps_sq, or inf."""
    gap = R0 - eps_sq
    if gap <= 0:
        return 0.0
    if a2 <= _TINY:
        return gap / (-2.0 * a1) if a1 < 0 else np.inf
    disc = a1 * a1 - a2 * gap
    if disc < 0:
        return np.inf
    return float((-a1 - np.sqrt(disc)) / a2)


@jit
def _inverse_of(cols: np.ndarray, act: np.ndarray, k: int, tau: float) -> np.ndarray:
    """``(G + τI)_SS⁻¹`` from the stored columns (pseudo-inverse if singular)."""
    M = np.empty((k, k))
    for i in range(k):
        for j in range(k):
            M[i, j] = cols[j, act[i]]
        M[i, i] += tau
    try:
        return np.linalg.inv(M)
    except Exception:  # singular (no ridge): the pseudo-inverse, as the numpy loop
        return np.linalg.pinv(M)


@jit
def run_path(
    c0: np.ndarray,
    rows: np.ndarray,
    bb: float,
    tau: float,
    target_sum: float,
    eps_sq: float,
    lam_min: float,
    max_iter: int,
    G: np.ndarray,
    t: GramTables,
    sub: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, float, float, bool, int]:
    """The homotopy on the atoms ``rows`` (``c0`` = (Aᵀb)[rows]); ``target_sum`` NaN and
    ``eps_sq`` < 0 mean "not given". Returns (active positions in rows, x, λ, R, reached, it).
    """
    n = rows.shape[0]
    j0 = int(np.argmax(c0))
    lam = c0[j0]
    cap = 16
    cols = np.empty((cap, n))  # Gram columns of the active atoms, one per row
    act = np.zeros(cap, dtype=np.int64)
    x = np.zeros(cap)
    one = np.array([rows[j0]], dtype=np.int64)
    cols[0] = gram_block_any(rows, one, G, t, sub)[:, 0]
    act[0] = j0
    k = 1
    c = c0.copy()
    Ginv = np.zeros((cap, cap))
    Ginv[0, 0] = 1.0 / (cols[0, j0] + tau)
    is_act = np.zeros(n, dtype=np.bool_)
    is_act[j0] = True
    banned = -1
    it = 0
    reached = False
    d = np.zeros(cap)
    a = np.zeros(n)
    while True:
        it += 1
        if it % 50 == 0:  # resynchronise against drift
            for j in range(n):
                s = c0[j]
                for i in range(k):
                    s -= cols[i, j] * x[i]
                c[j] = s
            for i in range(k):
                c[act[i]] -= tau * x[i]
            Ginv[:k, :k] = _inverse_of(cols, act, k, tau)
        # (G + τI)_SS d = 1
        for i in range(k):
            d[i] = Ginv[i, :k].sum()
        a[:] = 0.0
        for i in range(k):
            di = d[i]
            for j in range(n):
                a[j] += cols[i, j] * di
        for i in range(k):
            a[act[i]] += tau * d[i]
        t_join = np.inf
        j_join = -1
        for j in range(n):
            if is_act[j] or j == banned or a[j] >= 1.0 - 1e-12:
                continue
            tj = max((lam - c[j]) / (1.0 - a[j]), 0.0)
            if tj < t_join:
                t_join = tj
                j_join = j
        t_drop = np.inf
        k_drop = -1
        for i in range(k):
            if d[i] < -_TINY:
                td = max(-x[i] / d[i], 0.0)
                if td < t_drop:
                    t_drop = td
                    k_drop = i
        t_floor = lam - lam_min
        t_stop = np.inf
        if not np.isnan(target_sum):
            sd = d[:k].sum()
            t_stop = (target_sum - x[:k].sum()) / sd if sd > _TINY else np.inf
        elif eps_sq >= 0.0:
            R0 = bb
            a1 = 0.0
            a2 = 0.0
            for i in range(k):
                R0 -= 2.0 * c0[act[i]] * x[i]
                a1 -= c0[act[i]] * d[i]
                for jj in range(k):
                    g = cols[jj, act[i]]
                    R0 += x[i] * g * x[jj]
                    a1 += x[i] * g * d[jj]
                    a2 += d[i] * g * d[jj]
            t_stop = _stop_residual(R0, a1, a2, eps_sq)
        step = min(t_join, t_drop, t_floor, t_stop)
        for i in range(k):
            x[i] = max(x[i] + step * d[i], 0.0)
        for j in range(n):
            c[j] -= step * a[j]
        lam -= step
        if step == t_stop:
            reached = True
            break
        if step == t_floor or it >= max_iter:
            break
        banned = -1
        if step == t_drop:
            banned = act[k_drop]
            is_act[banned] = False
            # inverse of the principal submatrix without k_drop: E − f fᵀ / g
            g = Ginv[k_drop, k_drop]
            f = Ginv[:k, k_drop].copy()
            for i in range(k):
                for j in range(k):
                    Ginv[i, j] -= f[i] * f[j] / g
            # remove row/column k_drop (shift, keeping the order of the numpy loop)
            for i in range(k_drop, k - 1):
                act[i] = act[i + 1]
                x[i] = x[i + 1]
                cols[i] = cols[i + 1]
                Ginv[i, :k] = Ginv[i + 1, :k]
            for i in range(k - 1):
                for j in range(k_drop, k - 1):
                    Ginv[i, j] = Ginv[i, j + 1]
            k -= 1
            if k == 0:
                break
        else:
            if k == cap:
                cap *= 2
                nc = np.empty((cap, n))
                nc[:k] = cols[:k]
                cols = nc
                act2 = np.zeros(cap, dtype=np.int64)
                act2[:k] = act[:k]
                act = act2
                x2 = np.zeros(cap)
                x2[:k] = x[:k]
                x = x2
                d = np.zeros(cap)
                Ginv = grown2(Ginv, cap)
            one[0] = rows[j_join]
            cols[k] = gram_block_any(rows, one, G, t, sub)[:, 0]
            act[k] = j_join
            x[k] = 0.0
            is_act[j_join] = True
            # bordered inverse: u = Ginv g, σ = γ + τ − gᵀu
            gv = np.empty(k)
            for i in range(k):
                gv[i] = cols[k, act[i]]
            u = np.zeros(k)
            for i in range(k):
                for j in range(k):
                    u[i] += Ginv[i, j] * gv[j]
            gjj = cols[k, j_join]
            sigma = gjj + tau
            for i in range(k):
                sigma -= gv[i] * u[i]
            if sigma <= 1e-12 * max(1.0, gjj):
                Ginv[: k + 1, : k + 1] = _inverse_of(cols, act, k + 1, tau)
            else:
                for i in range(k):
                    for j in range(k):
                        Ginv[i, j] += u[i] * u[j] / sigma
                    Ginv[i, k] = -u[i] / sigma
                    Ginv[k, i] = -u[i] / sigma
                Ginv[k, k] = 1.0 / sigma
            k += 1
    R = bb
    for i in range(k):
        R -= 2.0 * c0[act[i]] * x[i]
        for jj in range(k):
            R += x[i] * cols[jj, act[i]] * x[jj]
    return act[:k].copy(), x[:k].copy(), lam, R, reached, it
