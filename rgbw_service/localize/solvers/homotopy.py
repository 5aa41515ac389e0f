"""The fast path: a nonnegative homotopy (positive LARS-Lasso) with exact stopping rules.

For ``min ½‖b − Ax‖² + ½τ‖x‖² + λ·1ᵀx, x ≥ 0`` the solution x(λ) is piecewise linear in λ.
Starting from λ = max_j (Aᵀb)_j with x = 0, we follow it downwards. On the active set S the
optimality conditions ``c_S = λ·1`` with ``c = Aᵀb − (AᵀA + τI)x`` give the direction

    (AᵀA + τI)_SS d = 1,    x_S(λ − t) = x_S + t·d,

until an atom joins (its correlation reaches λ), an active coefficient hits zero (it leaves),
or a stopping rule fires inside the segment. Both rules of the cascade are exact there:

- ``target_sum`` N (Algorithm 1 step 1, ‖x‖₁ = N with x ≥ 0): ``1ᵀx`` is linear in t and strictly
  increasing; λ may go below zero (λ is the multiplier of the equality constraint).
- ``target_residual`` ε (BPDN, step 3): ``‖b − Ax(t)‖²`` is a quadratic in t, decreasing; we stop
  at its root ε², or at λ = 0 (the nonnegative least-squares end) if ε is out of reach. A path
  still short of ε after ``NNLS_AFTER`` segments gets that end point directly (by
  :func:`.active_set.nonneg_least_squares`); if it misses ε too, it is the result, else the
  path is followed on (an unreachable ε cost hundreds of segments more for the same point).

Only Gram columns of atoms that become active are computed. The segment loop runs as one
compiled call (:mod:`.path_kernel`, tested equal to the numpy loop ``_run_numpy`` kept here).
With ``target_sum`` the path itself is not needed, only its end point, the unique solution of a
strictly convex QP: :func:`positive_homotopy` computes it with the active-set method of
:mod:`.active_set` (~250 joins and leaves instead of ~500 segments on ~3 300 atoms at 12 people,
and no full Gram column over all atoms per segment).

Screening. With A ≥ 0 and x ≥ 0 every correlation obeys ``c_j ≤ (Aᵀb)_j``, so an atom whose
``(Aᵀb)_j`` is at most the final λ is zero at the optimum. We therefore run the homotopy on the
atoms with ``(Aᵀb)_j ≥ θ`` first, then certify the result: atoms outside with ``(Aᵀb)_j`` above the
final λ get their exact correlation checked, and any violation re-runs on a larger set. It
pays only when the final λ is above θ; off by default (``screen=0``), because on our problems it
is not: o-lasso's BPDN paths end at λ ≈ 0.01–0.2·max(Aᵀb) (12 people, held-out seed 1000), so a
0.3 screen made every path run twice, once on the screened atoms and again on all of them
(rgbw-complete: 10 % of its time, 20 % of its 90th percentile; the same detections).
"""

from __future__ import annotations

import functools
import warnings
from typing import Literal

import numpy as np

from rgbw_service.localize.solvers.active_set import sum_constrained
from rgbw_service.localize.solvers.end_point import drifted, missed_end_point
from rgbw_service.localize.solvers.kernels import kernel_data
from rgbw_service.localize.solvers.path_kernel import _stop_residual, run_path
from rgbw_service.localize.solvers.problem import QuadProblem
from rgbw_service.localize.solvers.result import HomotopyResult, ToleranceWarning

__all__ = ["NNLS_AFTER", "HomotopyResult", "ToleranceWarning", "positive_homotopy"]

_TINY = 1e-12

NNLS_AFTER = 50
"""Segments of a BPDN path before its λ = 0 end point is checked directly (``nnls_after``).
Measured on o-lasso's paths in rgbw-complete (12 people, 60 frames, 240 paths): 43 % never
reach ε and ran 200–1000 segments to λ = 0 (120–240 ms each, 93 % of the time); the direct
end point takes ~9 ms. 50 segments gave the least time of 0, 20, 50, 100 and 200 (docs)."""


def _trivial(
    c0: np.ndarray, bb: float, target_sum: float | None, eps_sq: float | None
) -> tuple[np.ndarray, np.ndarray, float, float, bool, int] | None:
    """The result of a run that has nothing to do (target met at x = 0, or no atom), or None."""
    empty = np.zeros(0, dtype=np.int64)
    if eps_sq is not None and bb <= eps_sq:
        return empty, np.zeros(0), float(c0.max(initial=0.0)), bb, True, 0
    if target_sum is not None and target_sum <= 0:
        return empty, np.zeros(0), float(c0.max(initial=0.0)), bb, True, 0
    if c0.size == 0:
        return empty, np.zeros(0), 0.0, bb, False, 0
    return None


def _inverse(G: np.ndarray) -> np.ndarray:
    """Inverse of a symmetric positive (semi)definite matrix, pseudo-inverse if singular."""
    try:
        return np.asarray(np.linalg.inv(G))
    except np.linalg.LinAlgError:
        return np.asarray(np.linalg.pinv(G))


def _run_numpy(
    problem: QuadProblem,
    rows: np.ndarray,
    *,
    target_sum: float | None,
    eps_sq: float | None,
    lam_min: float,
    max_iter: int,
) -> tuple[np.ndarray, np.ndarray, float, float, bool, int]:
    """The homotopy on the atoms ``rows``; returns (active atoms, x_active, λ, R, reached, it)."""
    tau = problem.ridge
    c0 = problem.c0[rows]
    bb = problem.bb
    empty = np.zeros(0, dtype=np.int64)
    done = _trivial(c0, bb, target_sum, eps_sq)
    if done is not None:
        return done
    j0 = int(np.argmax(c0))
    lam = float(c0[j0])
    if lam <= lam_min:
        return empty, np.zeros(0), lam, bb, False, 0
    act: list[int] = [j0]  # positions in rows
    cap = 16
    buf = np.empty((rows.size, cap), order="F")  # Gram columns of the active atoms
    buf[:, 0] = problem.columns(rows[[j0]], rows)[:, 0]
    x = np.zeros(1)
    c = c0.copy()  # c = c0 − (G + τI) x, kept in step with x
    # Ginv = (G + τI)_SS⁻¹, updated by bordering (join) and Schur complement (leave): O(k²)
    Ginv = np.array([[1.0 / (buf[j0, 0] + tau)]])
    banned = -1
    it = 0
    reached = False
    while True:
        it += 1
        k = len(act)
        cols = buf[:, :k]
        A = np.asarray(act)
        if it % 50 == 0:  # resynchronise against drift
            c = c0 - cols @ x
            c[A] -= tau * x
            Ginv = _inverse(cols[A] + tau * np.eye(k))
        # (G + τI)_SS d = 1
        d = Ginv.sum(axis=1)
        a = cols @ d
        a[A] += tau * d
        with np.errstate(divide="ignore", invalid="ignore"):
            tj = (lam - c) / (1.0 - a)
        tj[a >= 1.0 - 1e-12] = np.inf
        tj[A] = np.inf
        if banned >= 0:
            tj[banned] = np.inf
        np.maximum(tj, 0.0, out=tj)
        j_join = int(np.argmin(tj))
        t_join = float(tj[j_join])
        with np.errstate(divide="ignore", invalid="ignore"):
            td = np.where(d < -_TINY, -x / d, np.inf)
        k_drop = int(np.argmin(td))
        t_drop = float(td[k_drop])
        t_floor = lam - lam_min
        t_stop = np.inf
        if target_sum is not None:
            s = float(d.sum())
            t_stop = (target_sum - float(x.sum())) / s if s > _TINY else np.inf
        elif eps_sq is not None:
            Gd_SS = cols[A]
            R0 = float(bb - 2.0 * c0[A] @ x + x @ Gd_SS @ x)
            a1 = float(-c0[A] @ d + x @ Gd_SS @ d)
            a2 = float(d @ Gd_SS @ d)
            t_stop = _stop_residual(R0, a1, a2, eps_sq)
        t = min(t_join, t_drop, t_floor, t_stop)
        x = np.maximum(x + t * d, 0.0)
        c -= t * a
        lam -= t
        if t == t_stop:
            reached = True
            break
        if t == t_floor or it >= max_iter:
            break
        banned = -1
        if t == t_drop:
            banned = act.pop(k_drop)
            x = np.delete(x, k_drop)
            buf[:, k_drop : k - 1] = buf[:, k_drop + 1 : k]
            if not act:
                break
            # inverse of the principal submatrix without k_drop: E − f fᵀ / g
            keep = np.delete(np.arange(k), k_drop)
            f = Ginv[keep, k_drop]
            Ginv = Ginv[np.ix_(keep, keep)] - np.outer(f, f) / Ginv[k_drop, k_drop]
        else:
            if k == cap:
                cap *= 2
                nb = np.empty((rows.size, cap), order="F")
                nb[:, :k] = buf[:, :k]
                buf = nb
            act.append(j_join)
            x = np.append(x, 0.0)
            col = problem.columns(rows[[j_join]], rows)[:, 0]
            buf[:, k] = col
            # bordered inverse: u = Ginv g, σ = γ + τ − gᵀu
            g = col[A]
            u = Ginv @ g
            sigma = float(col[j_join] + tau - g @ u)
            if sigma <= 1e-12 * max(1.0, float(col[j_join])):
                Ginv = _inverse(buf[np.asarray(act), : k + 1] + tau * np.eye(k + 1))
            else:
                Gn = np.empty((k + 1, k + 1))
                Gn[:k, :k] = Ginv + np.outer(u, u) / sigma
                Gn[:k, k] = Gn[k, :k] = -u / sigma
                Gn[k, k] = 1.0 / sigma
                Ginv = Gn
    cols = buf[:, : len(act)]
    A = np.asarray(act, dtype=np.int64)
    R = float(bb - 2.0 * c0[A] @ x + x @ cols[A] @ x) if A.size else bb
    return rows[A], x, lam, R, reached, it


def _run(
    problem: QuadProblem,
    rows: np.ndarray,
    *,
    target_sum: float | None,
    eps_sq: float | None,
    lam_min: float,
    max_iter: int,
) -> tuple[np.ndarray, np.ndarray, float, float, bool, int]:
    """:func:`_run_numpy` as one compiled call (:mod:`.path_kernel`) when the problem has
    closed-form tables or is small enough for a dense Gram matrix; same results."""
    c0 = problem.c0[rows]
    bb = problem.bb
    empty = np.zeros(0, dtype=np.int64)
    done = _trivial(c0, bb, target_sum, eps_sq)
    if done is not None:
        return done
    data = kernel_data(problem, dense_limit=2000)
    if data is None:
        return _run_numpy(
            problem,
            rows,
            target_sum=target_sum,
            eps_sq=eps_sq,
            lam_min=lam_min,
            max_iter=max_iter,
        )
    if float(c0.max()) <= lam_min:
        return empty, np.zeros(0), float(c0.max()), bb, False, 0
    G, tables, sub = data
    act, x, lam, R, reached, it = run_path(
        np.ascontiguousarray(c0, dtype=np.float64),
        np.ascontiguousarray(rows, dtype=np.int64),
        float(bb),
        float(problem.ridge),
        np.nan if target_sum is None else float(target_sum),
        -1.0 if eps_sq is None else float(eps_sq),
        float(lam_min),
        int(max_iter),
        G,
        tables,
        sub,
    )
    return rows[act], x, float(lam), float(R), bool(reached), int(it)


def positive_homotopy(
    problem: QuadProblem,
    *,
    target_sum: float | None = None,
    target_residual: float | None = None,
    lam_min: float | None = None,
    screen: float = 0.0,
    max_iter: int = 1000,
    working: np.ndarray | None = None,
    algorithm: Literal["auto", "path"] = "auto",
    nnls_after: int | None = NNLS_AFTER,
) -> HomotopyResult:
    """Follow the nonnegative Lasso path of ``problem`` to a stopping rule.

    Parameters
    ----------
    problem : the quadratic data (Gram columns on demand)
    target_sum : stop where ``1ᵀx = target_sum`` (Algorithm 1, step 1)
    target_residual : stop where ``‖b − Ax‖ = target_residual`` (BPDN; Algorithm 1, step 3)
    lam_min : lowest λ followed (default 0 for BPDN, −inf for ``target_sum``)
    screen : first-round screening threshold θ as a share of ``max(Aᵀb)`` (0, the default: no
        screening; see the module text for when it pays)
    max_iter : most segments per round
    working : int ndarray, a first working set of atoms (replaces the screening threshold):
        the homotopy runs on it, the exact correlations of all other atoms are checked at the
        end (``problem.gram_dot`` when the problem has it), and every violator joins the set
        for another round, so the result is the same as without it
    algorithm : ``"auto"``: with ``target_sum`` (and no ``lam_min``) the path's end point is
        computed directly by the active-set method of :mod:`.active_set` (the unique solution
        of the same strictly convex QP; ``screen`` and ``working`` are not needed there,
        ``n_iter`` counts its joins and leaves); ``"path"``: always follow the path
    nnls_after : BPDN (``target_residual``, no ``lam_min``) with ``"auto"``: a path that has
        not reached ε after this many segments is checked against its end point at λ = 0,
        the nonnegative least-squares solution, computed directly (:mod:`.active_set`); if
        that misses ε too, it is the result (``reached`` False, λ = 0: what the path reaches
        after hundreds of segments more); otherwise the path is followed again up to
        ``max_iter``. 0: the end point first (for a caller who expects ε out of reach). None
        (or a problem without ridge, τ = 0): always follow the path (for a caller who expects
        ε within reach). All give the same result; only the time differs

    Returns
    -------
    HomotopyResult
    """
    if (target_sum is None) == (target_residual is None):
        raise ValueError("positive_homotopy: give exactly one of target_sum, target_residual")
    floor = lam_min if lam_min is not None else (-np.inf if target_sum is not None else 0.0)
    eps_sq = None if target_residual is None else float(target_residual) ** 2
    n = problem.n_atoms
    if n == 0:
        return HomotopyResult(np.zeros(0), 0.0, problem.bb, False, 0, 0)
    if algorithm not in ("auto", "path"):
        raise ValueError(
            f"positive_homotopy: algorithm must be 'auto' or 'path', not {algorithm!r}"
        )
    if algorithm == "auto" and target_sum is not None and lam_min is None and target_sum > 0:
        act, xa, lam, R, events = sum_constrained(problem, float(target_sum))
        x = np.zeros(n)
        x[act] = xa
        return HomotopyResult(x, lam, R, True, events, n)
    follow = functools.partial(
        _follow,
        problem,
        target_sum=target_sum,
        eps_sq=eps_sq,
        floor=floor,
        screen=screen,
        working=working,
    )
    if (
        algorithm == "auto"
        and eps_sq is not None
        and lam_min is None
        and nnls_after is not None
        and nnls_after < max_iter
        and problem.ridge > 0  # the end point is unique (and its system well-posed) with τ > 0
    ):
        # BPDN: a path still short of ε after nnls_after segments may be one that ends at
        # λ = 0 (ε out of reach); its end point, the NNLS solution, is then computed directly
        done = 0
        if nnls_after > 0:
            r, capped = follow(max_iter=nnls_after)
            if not capped:
                return r  # the same result as with max_iter: no round reached the budget
            done = r.n_iter
        end = missed_end_point(problem, eps_sq, done)
        if end is not None:
            return end
    r, capped = follow(max_iter=max_iter)
    if capped:
        warnings.warn(
            f"positive_homotopy: stopped after max_iter={max_iter} segments before its target",
            ToleranceWarning,
            stacklevel=2,
        )
    elif eps_sq is not None and r.reached and r.residual_sq > eps_sq + 1e-6 * max(eps_sq, 1.0):
        # The path says it stopped at ‖b − Ax‖² = ε² but its x has a larger residual (below ε²
        # is x = 0 meeting the target at once): it drifted off the path (seen near λ = 0 on
        # ill-scaled o-lasso rounds, where ε was out of reach: the true path never gets
        # there). The end point tells.
        r = drifted(problem, r, eps_sq)
    return r


def _follow(
    problem: QuadProblem,
    *,
    target_sum: float | None,
    eps_sq: float | None,
    floor: float,
    screen: float,
    working: np.ndarray | None,
    max_iter: int,
) -> tuple[HomotopyResult, bool]:
    """The path of :func:`positive_homotopy` with screening (module text); also whether a
    round stopped at ``max_iter`` short of its target."""
    c0 = problem.c0
    n = problem.n_atoms
    theta = screen * float(c0.max()) if screen > 0 else -np.inf
    total = 0
    capped = False
    gram_dot = getattr(problem, "gram_dot", None)
    ws = None if working is None else np.unique(np.asarray(working, dtype=np.int64))
    while True:
        rows = np.flatnonzero(c0 >= theta) if ws is None else ws
        act, xa, lam, R, reached, it = _run(
            problem,
            rows,
            target_sum=target_sum,
            eps_sq=eps_sq,
            lam_min=floor,
            max_iter=max_iter,
        )
        total += it
        capped = capped or (it >= max_iter and not reached)
        if rows.size == n:
            break
        if ws is not None:
            # KKT of the left-out atoms: c_j = c0_j − (G x)_j ≤ λ
            if gram_dot is not None:
                c_all = c0 - (gram_dot(act, xa) if act.size else 0.0)
            else:
                c_all = c0 - (problem.columns(act) @ xa if act.size else 0.0)
            out = np.ones(n, dtype=bool)
            out[ws] = False
            viol = np.flatnonzero(out & (c_all > lam + 1e-9 * max(1.0, abs(lam))))
            if viol.size == 0:
                break
            # the strongest violators join (all of them would swamp the set on a poor start)
            ws = np.union1d(ws, viol[np.argsort(-c_all[viol])[: max(ws.size // 2, 32)]])
            continue
        # certify the screened-out atoms: c_j ≤ c0_j ≤ λ means zero at the optimum
        out = np.ones(n, dtype=bool)
        out[rows] = False
        risky = np.flatnonzero(out & (c0 > lam))
        if risky.size == 0:
            break
        c = c0[risky] - (problem.columns(act, risky) @ xa if act.size else 0.0)
        if float(np.max(c)) <= lam + 1e-9 * max(1.0, abs(lam)):
            break
        theta = min(lam, theta) - 0.5 * abs(theta)
        if not np.isfinite(theta) or theta <= float(c0.min()):
            theta = -np.inf
    x = np.zeros(n)
    x[act] = xa
    return HomotopyResult(x, float(lam), float(R), bool(reached), total, int(rows.size)), capped
