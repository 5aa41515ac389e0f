"""Algorithm 1, step 1 by a primal active-set method: the end point of the path, directly.

The problem

    min_x ½xᵀHx − c0ᵀx   s.t.  1ᵀx = N,  x ≥ 0,      H = AᵀA + τI,  c0 = Aᵀb

is strictly convex (τ > 0), so its solution is unique and equals the end point of the
homotopy of :mod:`.homotopy` at ``1ᵀx = N``. With the sum constraint the final λ (the
multiplier of ``1ᵀx = N``) lies far below every ``(Aᵀb)_j``: the path visits hundreds of
breakpoints (~500 at 12 people) and screening removes nothing. The active-set method goes
there directly. Its optimality conditions (KKT), with ``c = c0 − Hx``, are

    c_j = λ  for j ∈ S (the free set),   c_j ≤ λ  and  x_j = 0  otherwise.      (KKT)

On S the equality-constrained QP has the closed form (``p = H_SS⁻¹ c0_S``, ``d = H_SS⁻¹ 1``)

    λ = (1ᵀp − N) / 1ᵀd,    x_S = p − λ·d.                                        (EQ)

Starting from all mass on the best atom, an atom with ``c_j > λ`` joins S; if (EQ) then has
negative entries, we move from x towards it until the first entry hits zero and that atom
leaves, and solve again. Each join strictly decreases the objective, so the method is finite.

Pricing (choosing who joins) needs ``c`` on every atom: one matrix-free product ``Aᵀ(Ax)``
(``gram_dot``, O(n_pix + n_cells + n_atoms)) per *round*. A round then tries the ``batch``
strongest violators one after the other, each re-checked exactly on its own Gram column over
S (O(|S|)) before it joins, so a stale candidate is skipped, never added wrongly. The round
ends when the candidates are used up; the method ends when a round's pricing finds no
violator above the tolerance, i.e. (KKT) holds on every atom: exact, like the homotopy's
certification. ``H_SS⁻¹`` is kept by bordering (join) and Schur complement (leave), and p, d
are updated in O(|S|) from the same vectors. The whole method is one compiled call on the
dictionary's closed forms (:mod:`.kernels`) or, for small problems, on a dense Gram matrix.
"""

from __future__ import annotations

import numpy as np

from rgbw_service.localize.solvers.kernels import (
    GramTables,
    gram_block_any,
    gram_dot_any,
    grown1,
    grown2,
    jit,
    kernel_data,
)
from rgbw_service.localize.solvers.problem import QuadProblem

REFRESH = 1000
"""Updates of ``H_SS⁻¹`` between two refreshes from H_SS inside a round (drift; measured
negligible over ~300 updates, and every round checks ``c_S = λ`` exactly, refreshing if not)."""


@jit
def _refresh(
    Hs: np.ndarray, Hinv: np.ndarray, c0s: np.ndarray, p: np.ndarray, d: np.ndarray, k: int
) -> None:
    """Hinv = H_SS⁻¹, p = Hinv c0_S, d = Hinv 1 from scratch (first k entries)."""
    inv = np.linalg.inv(Hs[:k, :k])
    Hinv[:k, :k] = inv
    for i in range(k):
        si = 0.0
        sd = 0.0
        for j in range(k):
            si += inv[i, j] * c0s[j]
            sd += inv[i, j]
        p[i] = si
        d[i] = sd


@jit
def _round(
    cand: np.ndarray,
    B: np.ndarray,
    c0c: np.ndarray,
    total: float,
    tau: float,
    tol: float,
    S: np.ndarray,
    srow: np.ndarray,
    x: np.ndarray,
    c0s: np.ndarray,
    Hs: np.ndarray,
    Hinv: np.ndarray,
    p: np.ndarray,
    d: np.ndarray,
    state: np.ndarray,
) -> None:
    """One round of joins (and the leaves they cause) over the candidates ``cand``.

    ``total`` NaN drops the sum constraint (λ = 0: the nonnegative least squares of
    :func:`nonneg_least_squares`). ``B`` (len(S₀) + len(cand), len(cand)) holds the
    candidates' Gram columns over the rows S₀ (the free set at the round's start, in order)
    then the candidates; ``srow[i]`` is the row of ``S[i]`` in B. ``state`` = [k, λ, events,
    updates since refresh], updated in place.
    """
    k = int(state[0])
    lam = state[1]
    events = int(state[2])
    since = int(state[3])
    k0 = B.shape[0] - cand.shape[0]
    u = np.empty(S.shape[0])
    h = np.empty(S.shape[0])
    used = np.zeros(cand.shape[0], dtype=np.bool_)
    cvec = np.empty(cand.shape[0])
    for _ in range(cand.shape[0]):
        # the pool's strongest violator at the current x: c_j = c0_j − H_jS x_S (exact)
        cvec[:] = c0c
        for i in range(k):
            xi = x[i]
            if xi != 0.0:
                row = srow[i]
                for tt in range(cand.shape[0]):
                    cvec[tt] -= B[row, tt] * xi
        t = -1
        best = lam + tol
        for tt in range(cand.shape[0]):
            if not used[tt] and cvec[tt] > best:
                best = cvec[tt]
                t = tt
        if t < 0:
            break
        used[t] = True
        hjj = B[k0 + t, t] + tau
        for i in range(k):
            h[i] = B[srow[i], t]
        # bordered inverse: u = Hinv h, σ = H_jj − hᵀu
        sigma = hjj
        for i in range(k):
            s = 0.0
            for j in range(k):
                s += Hinv[i, j] * h[j]
            u[i] = s
            sigma -= h[i] * s
        S[k] = cand[t]
        srow[k] = k0 + t
        x[k] = 0.0
        c0s[k] = c0c[t]
        for i in range(k):
            Hs[i, k] = h[i]
            Hs[k, i] = h[i]
        Hs[k, k] = hjj
        if sigma <= 1e-10 * hjj or since >= REFRESH:
            _refresh(Hs, Hinv, c0s, p, d, k + 1)
            since = 0
        else:
            uc = 0.0
            u1 = 0.0
            for i in range(k):
                uc += u[i] * c0s[i]
                u1 += u[i]
            for i in range(k):
                us = u[i] / sigma
                for j in range(k):
                    Hinv[i, j] += us * u[j]
                Hinv[i, k] = -us
                Hinv[k, i] = -us
            Hinv[k, k] = 1.0 / sigma
            gc = (c0c[t] - uc) / sigma
            g1 = (1.0 - u1) / sigma
            for i in range(k):
                p[i] -= u[i] * gc
                d[i] -= u[i] * g1
            p[k] = gc
            d[k] = g1
            since += 1
        k += 1
        events += 1
        while True:
            # (EQ): λ = (1ᵀp − N)/1ᵀd, x_S = p − λ d
            sp = 0.0
            sd = 0.0
            for i in range(k):
                sp += p[i]
                sd += d[i]
            lam_new = 0.0 if total != total else (sp - total) / sd  # NaN total: NNLS, λ = 0
            alpha = 2.0
            drop = -1
            for i in range(k):
                xi = p[i] - lam_new * d[i]
                if xi < 0.0:
                    a = x[i] / (x[i] - xi)
                    if a < alpha:
                        alpha = a
                        drop = i
            if drop < 0:
                for i in range(k):
                    x[i] = p[i] - lam_new * d[i]
                lam = lam_new
                break
            # move towards (EQ) until x_drop = 0, then atom `drop` leaves
            for i in range(k):
                x[i] += alpha * (p[i] - lam_new * d[i] - x[i])
            x[drop] = 0.0
            last = k - 1
            if drop != last:  # swap with the last slot (order does not matter)
                S[drop], S[last] = S[last], S[drop]
                srow[drop], srow[last] = srow[last], srow[drop]
                x[drop], x[last] = x[last], x[drop]
                c0s[drop], c0s[last] = c0s[last], c0s[drop]
                p[drop], p[last] = p[last], p[drop]
                d[drop], d[last] = d[last], d[drop]
                for i in range(k):
                    Hs[i, drop], Hs[i, last] = Hs[i, last], Hs[i, drop]
                    Hinv[i, drop], Hinv[i, last] = Hinv[i, last], Hinv[i, drop]
                for i in range(k):
                    Hs[drop, i], Hs[last, i] = Hs[last, i], Hs[drop, i]
                    Hinv[drop, i], Hinv[last, i] = Hinv[last, i], Hinv[drop, i]
            k = last
            events += 1
            if k == 0:
                break
            # Schur complement: Hinv' = E − f fᵀ/g with Hinv = [[E, f], [fᵀ, g]];
            # p = E c0' + f c0_l and d = E 1 + f  ⇒  p' = p_E − f c0_l − f (fᵀc0')/g
            g = Hinv[k, k]
            fc = c0s[k]
            f1 = 1.0
            fe_c = 0.0
            fe_1 = 0.0
            for i in range(k):
                h[i] = Hinv[i, k]
                fe_c += h[i] * c0s[i]
                fe_1 += h[i]
            for i in range(k):
                fi = h[i]
                p[i] = p[i] - fi * fc - fi * fe_c / g
                d[i] = d[i] - fi * f1 - fi * fe_1 / g
                fg = fi / g
                for j in range(k):
                    Hinv[i, j] -= fg * h[j]
            since += 1
            if since >= REFRESH:
                _refresh(Hs, Hinv, c0s, p, d, k)
                since = 0
    state[0] = k
    state[1] = lam
    state[2] = events
    state[3] = since


@jit
def _solve(
    c0: np.ndarray,
    total: float,
    tau: float,
    G: np.ndarray,
    t: GramTables,
    sub: np.ndarray,
    batch: int,
    max_events: int,
) -> tuple[np.ndarray, np.ndarray, float, int, np.ndarray, int]:
    """The whole method (module text) in one compiled call.

    Returns (free atoms, x on them, λ, events, H_SS, status) with status 0 converged,
    1 more than ``max_events``, 2 the free set's system stayed inaccurate after refreshes.
    """
    n = c0.shape[0]
    scale = 1.0
    for j in range(n):
        scale = max(scale, abs(c0[j]))
    cap = 64
    S = np.zeros(cap, dtype=np.int64)
    srow = np.zeros(cap, dtype=np.int64)
    x = np.zeros(cap)
    c0s = np.zeros(cap)
    p = np.zeros(cap)
    d = np.zeros(cap)
    Hs = np.zeros((cap, cap))
    Hinv = np.zeros((cap, cap))
    j0 = int(np.argmax(c0))
    one = np.array([j0], dtype=np.int64)
    gjj = gram_block_any(one, one, G, t, sub)[0, 0] + tau
    nnls = total != total  # NaN: no sum constraint, λ = 0 (the caller checked c0_j0 > 0)
    x0 = c0[j0] / gjj if nnls else total
    S[0], x[0], c0s[0], Hs[0, 0], Hinv[0, 0] = j0, x0, c0[j0], gjj, 1.0 / gjj
    p[0], d[0] = c0[j0] / gjj, 1.0 / gjj
    # state: k, λ, events, updates since refresh; on S = {j0}: λ = c0_j0 − H_jj·N (NNLS: 0)
    state = np.array([1.0, 0.0 if nnls else c0[j0] - gjj * total, 0.0, 0.0])
    free = np.zeros(n, dtype=np.bool_)
    top_i = np.zeros(batch, dtype=np.int64)
    top_v = np.zeros(batch)
    refreshed = 0
    status = 0
    while True:
        k = int(state[0])
        lam = state[1]
        c = c0 - gram_dot_any(S[:k], x[:k], G, t, sub, n)  # c = c0 − (AᵀA)x (ridge below)
        tol = 1e-9 * max(scale, abs(lam))
        drift = 0.0
        for i in range(k):
            drift = max(drift, abs(c[S[i]] - tau * x[i] - lam))
        if drift > tol:  # the updated inverse drifted: refresh it, re-solve (EQ)
            refreshed += 1
            if refreshed > 3:
                status = 2
                break
            _refresh(Hs, Hinv, c0s, p, d, k)
            lam = 0.0 if nnls else (p[:k].sum() - total) / d[:k].sum()
            for i in range(k):
                x[i] = max(p[i] - lam * d[i], 0.0)
            state[1] = lam
            state[3] = 0.0
            continue
        # pricing: the `batch` strongest violators c_j − λ > tol of (KKT), strongest first
        free[:] = False
        for i in range(k):
            free[S[i]] = True
        nc = 0
        for j in range(n):
            v = c[j] - lam
            if free[j] or v <= tol or (nc == batch and v <= top_v[nc - 1]):
                continue
            pos = nc if nc < batch else batch - 1
            while pos > 0 and top_v[pos - 1] < v:
                if pos < batch:
                    top_v[pos] = top_v[pos - 1]
                    top_i[pos] = top_i[pos - 1]
                pos -= 1
            top_v[pos] = v
            top_i[pos] = j
            if nc < batch:
                nc += 1
        if nc == 0:
            break
        if state[2] > max_events:
            status = 1
            break
        cand = top_i[:nc].copy()
        if k + nc > cap:
            cap = 2 * (k + nc)
            S, srow, x, c0s = (
                grown1(S, cap),
                grown1(srow, cap),
                grown1(x, cap),
                grown1(c0s, cap),
            )
            p, d, Hs, Hinv = grown1(p, cap), grown1(d, cap), grown2(Hs, cap), grown2(Hinv, cap)
        rows = np.concatenate((S[:k], cand))
        B = gram_block_any(rows, cand, G, t, sub)
        for i in range(k):
            srow[i] = i
        before = state[2]
        _round(cand, B, c0[cand], total, tau, tol, S, srow, x, c0s, Hs, Hinv, p, d, state)
        if state[2] == before:
            break  # every candidate was within the tolerance on its exact column
    k = int(state[0])
    return S[:k].copy(), x[:k].copy(), state[1], int(state[2]), Hs[:k, :k].copy(), status


def _active_set(
    problem: QuadProblem, total: float, batch: int, max_events: int, name: str
) -> tuple[np.ndarray, np.ndarray, float, float, int]:
    """:func:`_solve` on ``problem`` (``total`` NaN: no sum constraint); (free atoms, x on them,
    λ, ‖b − Ax‖², events), or RuntimeError naming ``name``."""
    c0 = np.ascontiguousarray(problem.c0, dtype=np.float64)
    data = kernel_data(problem)
    assert data is not None
    G, t, sub = data
    tau = float(problem.ridge)
    act, xa, lam, events, Hs, status = _solve(c0, total, tau, G, t, sub, batch, max_events)
    if status == 1:
        raise RuntimeError(f"{name}: no convergence after {max_events} joins/leaves")
    if status == 2:
        raise RuntimeError(f"{name}: the free set's system is too ill-conditioned")
    xa = np.maximum(xa, 0.0)
    Gs = Hs - tau * np.eye(act.size)
    R = float(problem.bb - 2.0 * c0[act] @ xa + xa @ Gs @ xa)
    return act, xa, float(lam), R, int(events)


def sum_constrained(
    problem: QuadProblem, total: float, *, batch: int = 32, max_events: int = 20_000
) -> tuple[np.ndarray, np.ndarray, float, float, int]:
    """Step 1 of Algorithm 1 by the active-set method (module text).

    Parameters
    ----------
    problem : the quadratic data: a problem with ``kernel_tables()`` (the dictionary's) or a
        :class:`SubsetProblem` of one runs on the closed forms; any other on its dense Gram
        matrix (small problems)
    total : N > 0
    batch : violators priced per round
    max_events : most joins + leaves (a safeguard; RuntimeError beyond)

    Returns
    -------
    (free atoms (k,), x on them (k,), λ, ‖b − Ax‖², joins + leaves)
    """
    return _active_set(problem, float(total), batch, max_events, "sum_constrained")


def nonneg_least_squares(
    problem: QuadProblem, *, batch: int = 32, max_events: int = 20_000
) -> tuple[np.ndarray, np.ndarray, float, int]:
    """``min ½‖b − Ax‖² + ½τ‖x‖²`` s.t. x ≥ 0 (no sum constraint) by the same method, λ = 0.

    It is the end point of the BPDN path of :mod:`.homotopy` at λ = 0, where the path ends
    when its target ε is out of reach (unique, as τ > 0). Same parameters as
    :func:`sum_constrained`; returns (free atoms (k,), x on them (k,), ‖b − Ax‖², events).
    """
    c0 = np.ascontiguousarray(problem.c0, dtype=np.float64)
    if c0.size == 0 or float(c0.max()) <= 0.0:  # x = 0 is optimal: c0 − Hx ≤ 0 everywhere
        return np.zeros(0, dtype=np.int64), np.zeros(0), float(problem.bb), 0
    act, xa, _, R, events = _active_set(problem, np.nan, batch, max_events, "nonneg_least_squares")
    return act, xa, R, events
