"""Algorithm 1: the cascade of a sum-constrained Lasso (RGB-W atoms) and BPDN (foreground atoms).

1. ``x_RGBW = argmin ‖b − A_W x‖₂ s.t. ‖x‖₁ = N, x ≥ 0`` over the incomplete RGB-W atoms of
   the antenna subsets that occur in the frame (N: devices with a clean ring);
2. ``b ← b − A_W x_RGBW``;
3. ``x_RGB = argmin ‖x‖₁ s.t. ‖b_F − A_F x‖₂ ≤ ε, x ≥ 0`` over the foreground-only atoms, on the
   foreground part of the residual (the ring part cannot be changed by them);
4. ``x = x_RGBW + x_RGB`` (summed per ground point).

Candidate points. A point whose person rectangle is mostly background cannot hold a visible
person; with ``min_support`` > 0 only the points whose rectangle is at least that share of
foreground enter the problem (both steps, both solver paths). In a crowded frame this keeps a
few hundred of the 6 400 points, which is most of the speed of the fast path, and removes
atoms whose only use is to fit ring mass where the camera sees nobody.

Noise level. The rectangles of the person model never equal real silhouettes (bodies are not
boxes, shadows, holes and false blobs), so the part of F that a perfect explanation leaves is a
share of the foreground: ``ε² = noise · ‖F‖²`` (‖F‖² is the number of foreground pixels).

Ring blocks. ``rings="summed"`` is the paper's b = [F; γW] with W = Σ_i W_i; ``rings="device"``
(beyond the paper, experimental) keeps one ring block per device, b = [F; γW₁; …; γW_N], with
one atom per (point, device) whose ring part sits in that device's block only
(:mod:`.dictionary`, ``docs/localization.md``). Its fast path starts the homotopy from a
working set of each device's best-correlated atoms and adds KKT violators (exact).

Step 2 on detected mass only (``subtract="detected"``, beyond the paper; method
``cascade-detected``). Step 1's ‖x‖₁ = N puts no sparsity pressure on x_RGBW: a device whose
rings cross several people, or one person seen only in part, gets its unit spread over many
points, none of which the detection step keeps, yet that spread mass still explains the
person's foreground in step 2, so step 3 places nobody there. On a lone walker (calibration walk
of seed 50501) the cascade misses 21 % of the frames, with 0.24 of the unit within 0.4 m of the
person on a miss against 0.45 on a hit. With ``"detected"`` step 2 subtracts only the clusters
the detection step emits; the rest of x_RGBW is dropped, and the foreground it claimed goes to
step 3.

``cascade`` is the pure function; :class:`CascadeLocalizer` the thin estimator around it.
Both steps go through :mod:`.solvers`: ``solver="fast"`` (homotopy with screening) or
``"reference"`` (exact OSQP QPs).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Literal

import numpy as np
from sklearn.base import BaseEstimator

from rgbw_service.errors import InputError
from rgbw_service.localize.checks import check_min_support, check_noise
from rgbw_service.localize.detect import detected_mass
from rgbw_service.localize.dictionary import FOREGROUND_ONLY, Dictionary
from rgbw_service.localize.observation import Observation
from rgbw_service.localize.solvers.homotopy import ToleranceWarning, positive_homotopy
from rgbw_service.localize.solvers.problem import QuadProblem, SubsetProblem
from rgbw_service.localize.solvers.reference import reference_bpdn, reference_lasso_sum

Solver = Literal["fast", "reference"]
RingMode = Literal["device", "summed"]
Subtract = Literal["all", "detected"]


@dataclass(frozen=True)
class StepResult:
    """x (n_atoms,), λ, ‖b − Ax‖², and whether the target was reached, of one step."""

    x: np.ndarray
    lam: float
    residual_sq: float
    reached: bool


def solve_lasso_sum(
    problem: QuadProblem,
    total: float,
    solver: Solver = "fast",
    working: np.ndarray | None = None,
) -> StepResult:
    """Step 1: ``min ½‖b − Ax‖² + ½τ‖x‖²`` s.t. ``1ᵀx = total``, x ≥ 0.

    ``working`` is a first working set of the fast path (exact: violators join it).
    """
    if solver == "fast":
        r = positive_homotopy(problem, target_sum=total, working=working, max_iter=5000)
        return StepResult(r.x, r.lam, r.residual_sq, r.reached)
    if solver == "reference":
        q = reference_lasso_sum(problem, total)
        return StepResult(q.x, q.lam, q.residual_sq, True)
    raise InputError(f"solver: expected 'fast' or 'reference', got {solver!r}")


def solve_bpdn(problem: QuadProblem, eps: float, solver: Solver = "fast") -> StepResult:
    """Step 3 (and the ASP baseline): ``min 1ᵀx s.t. ‖b − Ax‖ ≤ eps``, x ≥ 0."""
    if solver == "fast":
        r = positive_homotopy(problem, target_residual=eps)
        return StepResult(r.x, r.lam, r.residual_sq, r.reached)
    if solver == "reference":
        q = reference_bpdn(problem, eps)
        return StepResult(q.x, q.lam, q.residual_sq, q.residual_sq <= eps * eps * (1 + 1e-6))
    raise InputError(f"solver: expected 'fast' or 'reference', got {solver!r}")


@dataclass(frozen=True)
class CascadeResult:
    """Output of :func:`cascade`.

    Attributes
    ----------
    occupancy : ndarray of shape (m,), x = x_RGBW + x_RGB summed over kinds per candidate point
    x_rgbw : ndarray of shape (n_kinds, m), step 1 per incomplete-atom kind (summed W) or
        per device (per-device blocks)
    kinds : the kinds of ``x_rgbw``'s rows (one per device with per-device blocks)
    x_rgb : ndarray of shape (m,), step 3
    lam_rgbw, lam_rgb : final λ of each step
    residual_sq : ‖b_F − A_F x‖² after step 3
    eps : ε of step 3
    reached : step 3 reached ε
    """

    occupancy: np.ndarray
    x_rgbw: np.ndarray
    kinds: tuple[int, ...]
    x_rgb: np.ndarray
    lam_rgbw: float
    lam_rgb: float
    residual_sq: float
    eps: float
    reached: bool


def _prior_atoms(
    dictionary: Dictionary, obs: Observation, kinds: tuple[int, ...], share: float
) -> np.ndarray:
    """Atoms (device i, point p) whose ring agreement is ≥ ``share`` of device i's maximum."""
    rings = dictionary.rings
    assert rings is not None
    M = dictionary.membership(kinds)
    m = dictionary.n_points
    out = []
    for i, Wi in enumerate(obs.device_images):
        u = M[i] @ rings.correlate(Wi)  # ⟨ring_{S_i}(p), W_i⟩, (m,)
        top = float(u.max(initial=0.0))
        out.append(i * m + np.flatnonzero(u >= share * top) if top > 0 else np.zeros(0, int))
    return np.concatenate(out).astype(np.int64)


def cascade(
    dictionary: Dictionary,
    obs: Observation,
    *,
    noise: float = 0.35,
    min_support: float = 0.0,
    solver: Solver = "fast",
    rings: RingMode = "summed",
    device_prior: float = 0.0,
    working: int = 60,
    subtract: Subtract = "all",
    threshold: float = 0.5,
    radius: float = 0.4,
) -> CascadeResult:
    """Algorithm 1 on one frame.

    Parameters
    ----------
    dictionary : the site's multi-modal dictionary
    obs : the frame's observation (Eq. 7) and W side information
    noise : ε² as a share of ‖F‖² (module text)
    min_support : candidate points whose rectangle is less foreground than this share are left
        out of both steps (a person there could not be seen; module text)
    solver : ``"fast"`` or ``"reference"``
    rings : ``"summed"``: b = [F; γW] with W = Σ_i W_i (Eq. 7, the paper's formulation), one
        atom per point and antenna subset; ``"device"``: b = [F; γW₁; …; γW_N], one atom per
        point and device with its ring part in that device's block (module text; needs
        ``obs.device_images``)
    device_prior : with per-device blocks, device i's atoms are kept only at the points whose
        ring agreement ``γ²⟨ring_{S_i}(p), W_i⟩`` is at least this share of its maximum (a
        localized prior from the device's own rings; 0: every point)
    working : with per-device blocks, the fast path starts from the ``working`` atoms of each
        device with the largest ``(Aᵀb)`` and adds KKT violators (exact; 0: screening instead)
    subtract : what step 2 takes from b: ``"all"`` of x_RGBW (the paper), or ``"detected"``,
        only the step-1 mass that the detection step would emit (clusters of at least
        ``threshold`` within ``radius``, :func:`.detect.detected_mass`; module text); the
        rest of x_RGBW is dropped and its foreground left to step 3 (beyond the paper)
    threshold, radius : the detection step's, for ``subtract="detected"``

    Returns
    -------
    CascadeResult
    """
    check_noise(noise)
    check_min_support(min_support)
    if subtract not in ("all", "detected"):
        raise InputError(f"subtract: expected 'all' or 'detected', got {subtract!r}")
    F = obs.F.astype(np.float64)
    full_m = dictionary.n_points
    keep = dictionary.supported(F, min_support) if min_support > 0 else np.arange(full_m)
    dictionary = dictionary.restrict(keep) if keep.size < full_m else dictionary
    m = dictionary.n_points
    if rings not in ("device", "summed"):
        raise InputError(f"rings: expected 'device' or 'summed', got {rings!r}")
    per_device = rings == "device"
    if per_device and len(obs.device_images) != obs.n_w:
        raise InputError("rings='device' needs the per-device ring images (obs.device_images)")
    kinds: tuple[int, ...] = ()
    if dictionary.rings is not None:
        kinds = obs.kinds if per_device else obs.distinct_kinds
    x1 = np.zeros((len(kinds), m))
    lam1 = 0.0
    if kinds and obs.n_w > 0:
        # Step 1: x_RGBW = argmin ‖b − Ax‖ s.t. ‖x‖₁ = N, x ≥ 0
        imgs = obs.device_images if per_device else None
        p1: QuadProblem = dictionary.problem(F, obs.W, kinds, device_images=imgs)
        sel = None
        if per_device and device_prior > 0:
            sel = _prior_atoms(dictionary, obs, kinds, device_prior)
            p1 = SubsetProblem(p1, sel)
        ws = None
        if per_device and working > 0 and sel is None:
            # first working set: the `working` best-correlated atoms of each device
            cb = p1.c0.reshape(len(kinds), m)
            top = np.argsort(-cb, axis=1)[:, :working]
            ws = (top + m * np.arange(len(kinds))[:, None]).ravel()
        s1 = solve_lasso_sum(p1, float(obs.n_w), solver, ws)
        xs = s1.x
        if sel is not None:
            xs = np.zeros(len(kinds) * m)
            xs[sel] = s1.x
        x1 = xs.reshape(len(kinds), m)
        lam1 = s1.lam
    # Step 2: b ← b − A x_RGBW (its foreground part: the ring part is not used by step 3)
    per_point = x1.sum(axis=0)
    if subtract == "detected":
        per_point = detected_mass(
            dictionary.foreground.xy, per_point, threshold=threshold, radius=radius
        )
        x1 = np.where(per_point > 0, x1, 0.0)  # each point's mass is kept whole or dropped
    on = np.flatnonzero(per_point > 0)
    F_res = F - dictionary.paint(per_point[on], on) if on.size else F
    # Step 3: x_RGB = argmin ‖x‖₁ s.t. ‖b − Ax‖₂ ≤ ε over the foreground-only atoms
    eps = float(np.sqrt(noise * F.sum()))
    p3 = dictionary.problem(F_res, None, (FOREGROUND_ONLY,))
    s3 = solve_bpdn(p3, eps, solver)
    # Step 4: x = x_RGBW + x_RGB
    occ = np.zeros(full_m)
    occ[keep] = per_point + s3.x
    x1_full = np.zeros((len(kinds), full_m))
    x1_full[:, keep] = x1
    x3_full = np.zeros(full_m)
    x3_full[keep] = s3.x
    return CascadeResult(
        occupancy=occ,
        x_rgbw=x1_full,
        kinds=tuple(kinds),
        x_rgb=x3_full,
        lam_rgbw=lam1,
        lam_rgb=s3.lam,
        residual_sq=s3.residual_sq,
        eps=eps,
        reached=s3.reached,
    )


class CascadeLocalizer(BaseEstimator):  # type: ignore[misc]  # sklearn ships no type stubs
    """Estimator around :func:`cascade` (scikit-learn style: ``get_params``, ``set_params``
    and ``sklearn.base.clone`` work; ``fit`` learns, fitted state ends in ``_``).

    Parameters
    ----------
    noise : ε² as a share of ‖F‖²
    min_support : least foreground share of a candidate rectangle
    solver : ``"fast"`` or ``"reference"``

    Attributes
    ----------
    coef_ : ndarray of shape (m,), the occupancy of the last fit
    result_ : the :class:`CascadeResult` of the last fit
    """

    def __init__(
        self, *, noise: float = 0.35, min_support: float = 0.0, solver: Solver = "fast"
    ) -> None:
        self.noise = noise
        self.min_support = min_support
        self.solver = solver

    def fit(self, dictionary: Dictionary, obs: Observation) -> CascadeLocalizer:
        """Run Algorithm 1 on one frame; warns when the residual target ε was not reached."""
        res = cascade(
            dictionary, obs, noise=self.noise, min_support=self.min_support, solver=self.solver
        )
        if not res.reached and obs.F.any():
            warnings.warn(
                f"cascade: ‖b − Ax‖ = {np.sqrt(res.residual_sq):.1f} stayed above ε = "
                f"{res.eps:.1f} (the nonnegative least-squares end of the path)",
                ToleranceWarning,
                stacklevel=2,
            )
        self.result_ = res
        self.coef_ = res.occupancy
        return self
