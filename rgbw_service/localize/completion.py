"""RGB first, then W: the cascade in the other order (``rgbw-complete``, beyond the paper).

Why. On our simulator a device's rings place it only a little better than chance inside a
dense crowd (Table 1: ``ring-only`` against the ``chance`` row, N points drawn uniformly over
the crowd), while the foreground locates the people the camera sees to a few decimetres.
Algorithm 1 spends its step 1 mass ‖x‖₁ = N on the RGB-W atoms first; with weak rings the
constraint (λ < 0) spreads those N units thinly over the crowd and misplaces even the visible
people. Here the precise
modality goes first and W only accounts for what it cannot see:

1. **RGB**: re-weighted ℓ1 BPDN on the foreground atoms (``o-lasso``, [1]) and its detections
   ``V`` (:mod:`.detect`), each snapped to its nearest candidate point.
2. **Devices to visible people**: the devices i and visible points v are matched one-to-one
   (Hungarian, ``scipy.optimize.linear_sum_assignment``) maximising the ring-block fit
   ``γ²(⟨ring_{S_i}(v), W_i⟩ − ½‖ring_{S_i}(v)‖²)`` of the per-device dictionary (one ring block
   per device, ``docs/localization.md``, "Per-device blocks").
3. **The remaining devices**: every device left over is a person the camera does not resolve
   (hidden, or merged with a neighbour into one blob).

   a. A device with a W-only position wᵢ (the centre of mass of its ring intersection, paper
      footnote 1; ``obs.device_xy``) is found there. Measured on the development scenes, this
      beats placing a dictionary unit for it (3b): 87.7 / 87.3 against 77.3 / 81.2 recall /
      precision at 1 m, 58.2 / 58.0 against 54.1 / 56.8 at 0.5 m. The unit fit of 3b is pulled
      towards foreground the o-lasso detections leave unexplained; wᵢ uses the rings alone.
      With ``w_merge`` > 0 a wᵢ that close to a visible detection (or to an earlier wᵢ) is taken
      for the same person and dropped: on the same scenes 0.4 m gives 79.4 / 91.4, so the
      default keeps them (a hidden person often stands right behind a visible one).
      A wᵢ farther than ``w_near_foreground`` (0.3 m) from every candidate point (a rectangle
      with at least ``min_support`` foreground, where someone could stand, seen or hidden) is
      dropped: the camera sees nobody there, so the phone is outside the area or its rings are
      wrong. Chosen on tuning seeds 500–501 (12 people, 20 s; inf / 1.0 / 0.6 / 0.3 / 0.15 m):
      precision 79.5 → 83.9 and 79.9 → 89.0 % for −0.4 points of recall, and with 12 phones
      outside the area (``rgbw simulate --outsiders``) 46.3 → 60.1 and 46.4 → 60.8 %.
   b. A device without wᵢ (fewer than two clean rings), or every remaining device with
      ``unit_at="fit"``, gets exactly one unit of mass (x ∈ {0, 1}: one device, one person, the
      ℓ0 form of step 1's ‖x‖₁ = N) at the point minimising ``f(x) = ½‖b − Ax‖² + ½τ‖x‖²``
      over the per-device atoms, with the other units fixed. With ``c = Aᵀ(b − Ax)`` the change
      of f when unit atom j is added is ``−c_j + ½G_jj`` (G = AᵀA + τI), so units are placed
      greedily (largest ``c_j − ½G_jj`` over all free devices first), then moved one at a time
      to their best point (``sweeps`` rounds of exact coordinate descent on the discrete
      problem: f never rises). Hidden people stand behind others, so a unit's point must have
      a rectangle at least ``hidden_support`` foreground, and no two units (visible or not)
      closer than ``exclusion``.
4. **Confidence** (3b units): a unit is kept if its relative gain ``(c_j + ½G_jj) / G_jj`` at
   the final x (the share of its own atom energy that removing it would cost; 1: it explains
   its atom exactly, ½: break-even) is at least ``min_gain``.

The detections are the visible ones, the W units and the kept 3b units. They are returned as such,
not re-extracted from an occupancy: a unit ``exclusion`` away from a visible person would
merge with that person's spread o-lasso mass in :func:`extract_detections` (measured: −4
points of recall on the development scenes).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.optimize import linear_sum_assignment

from rgbw_service.errors import InputError
from rgbw_service.localize.baselines.l1 import o_lasso
from rgbw_service.localize.checks import check_min_support, check_noise
from rgbw_service.localize.detect import extract_detections
from rgbw_service.localize.dictionary import Dictionary, DictionaryProblem
from rgbw_service.localize.observation import Observation


@dataclass(frozen=True)
class CompletionResult:
    """Output of :func:`rgbw_complete`.

    Attributes
    ----------
    detections : ndarray of shape (n_v + n_kept, 2), the visible detections then the kept
        units, metres
    occupancy : ndarray of shape (m,), o-lasso x plus the kept units (all candidate points)
    visible : ndarray of shape (n_v, 2), the RGB step's detections, metres
    device_of_visible : ndarray of shape (n_v,), the device (position in ``obs.kinds``) matched
        to each visible detection, −1 for none
    units : ndarray of shape (n_u, 2), the points of the W units (kept or not), metres
    device_of_unit : ndarray of shape (n_u,), the device of each unit
    gain : ndarray of shape (n_u,), each unit's relative gain (step 4)
    kept : bool ndarray of shape (n_u,), gain ≥ ``min_gain``
    w_units : ndarray of shape (n_w, 2), the W-only positions of the remaining devices (3a)
    device_of_w_unit : ndarray of shape (n_w,), the device of each of them
    """

    detections: np.ndarray
    occupancy: np.ndarray
    visible: np.ndarray
    device_of_visible: np.ndarray
    units: np.ndarray
    device_of_unit: np.ndarray
    gain: np.ndarray
    kept: np.ndarray
    w_units: np.ndarray
    device_of_w_unit: np.ndarray


def gram_diagonal(problem: DictionaryProblem) -> np.ndarray:
    """``diag(AᵀA) + τ`` of a dictionary problem: ndarray of shape (n_atoms,).

    Foreground part ``κ²·area(rect_p)``; ring part ``γ² Σ_{j,k ∈ S} T_jk[bin_j(p), bin_k(p)]``
    for the antenna subset S of the atom's kind (:mod:`.rings`).
    """
    d = problem.dictionary
    m = d.n_points
    K = len(problem.kinds)
    out = np.tile(d.fill * d.fill * d.foreground.area.astype(np.float64), K)
    rings = d.rings
    if rings is not None and d.w_scale > 0:
        pb = rings.point_bin
        for b in range(K):
            ants = np.flatnonzero(problem.M[b])
            s = np.zeros(m)
            for j in ants:
                for k in ants:
                    s += rings.cross[j, k][pb[j], pb[k]]
            out[b * m : (b + 1) * m] += d.w_scale * s
    return out + d.ridge


class _Units:
    """The discrete state of steps 2–3: one atom (or none) per device, and c = Aᵀ(b − Ax)."""

    def __init__(self, problem: DictionaryProblem, xy: np.ndarray, ok: np.ndarray) -> None:
        self.p = problem
        self.m = problem.dictionary.n_points
        self.K = len(problem.kinds)
        self.xy = xy
        self.ok = ok  # points a hidden unit may take
        self.G = gram_diagonal(problem)
        self.c = problem.c0.astype(np.float64).copy()
        self.atom = np.full(self.K, -1, dtype=np.int64)
        self._cols: dict[int, np.ndarray] = {}

    def _col(self, j: int) -> np.ndarray:
        col = self._cols.get(j)
        if col is None:
            col = np.asarray(self.p.columns(np.array([j]))[:, 0], dtype=np.float64).copy()
            col[j] += self.p.ridge
            self._cols[j] = col
        return col

    def put(self, s: int, j: int) -> None:
        self.atom[s] = j
        self.c -= self._col(j)

    def take(self, s: int) -> None:
        self.c += self._col(int(self.atom[s]))
        self.atom[s] = -1

    def best(self, s: int, blocked_xy: np.ndarray, exclusion: float) -> tuple[int, float]:
        """Best atom of device s: (atom, c_j − ½G_jj), or (−1, −inf) if none is allowed."""
        lo, hi = s * self.m, (s + 1) * self.m
        score = self.c[lo:hi] - 0.5 * self.G[lo:hi]
        allowed = self.ok.copy()
        if len(blocked_xy):
            dx = self.xy[:, None, :] - blocked_xy[None, :, :]
            allowed &= np.min(np.hypot(dx[..., 0], dx[..., 1]), axis=1) >= exclusion
        if not allowed.any():
            return -1, -np.inf
        score = np.where(allowed, score, -np.inf)
        p = int(np.argmax(score))
        return lo + p, float(score[p])

    def gain(self, s: int) -> float:
        j = int(self.atom[s])
        return float((self.c[j] + 0.5 * self.G[j]) / self.G[j])


def _others_xy(u: _Units, s: int, fixed_xy: np.ndarray) -> np.ndarray:
    pts = [int(a) % u.m for t, a in enumerate(u.atom) if t != s and a >= 0]
    return np.vstack([fixed_xy.reshape(-1, 2), u.xy[pts].reshape(-1, 2)])


def rgbw_complete(
    dictionary: Dictionary,
    obs: Observation,
    *,
    noise: float = 0.25,
    min_support: float = 0.15,
    hidden_support: float = 0.5,
    exclusion: float = 0.4,
    min_gain: float = 0.25,
    sweeps: int = 2,
    threshold: float = 0.5,
    radius: float = 0.4,
    unit_at: Literal["w", "fit"] = "w",
    w_merge: float = 0.0,
    w_near_foreground: float = 0.3,
) -> CompletionResult:
    """Steps 1–4 of the module text on one frame.

    Parameters
    ----------
    dictionary : the site's dictionary (with ring tables for steps 2–3)
    obs : the frame's observation, with per-device ring images
    noise : ε² of the RGB step as a share of ‖F‖²
    min_support : least foreground share of a candidate rectangle (all steps)
    hidden_support : least foreground share of a hidden unit's rectangle
    exclusion : least distance between any two units, metres
    min_gain : least relative gain of a kept unit (step 4)
    sweeps : coordinate-descent rounds over the hidden units
    threshold, radius : detection extraction of the RGB step (:func:`extract_detections`)
    unit_at : ``"w"``: a remaining device with a W-only position (``obs.device_xy``) is found
        there (3a), the others get a dictionary unit (3b); ``"fit"``: every remaining device
        gets a dictionary unit
    w_merge : a W unit closer than this to a visible detection or an earlier W unit is the
        same person and dropped, metres (0: never)
    w_near_foreground : a W unit farther than this from every candidate point (a rectangle
        with at least ``min_support`` foreground) is dropped: the camera sees nobody near
        where the device's rings put it, metres (inf: never)

    Returns
    -------
    CompletionResult
    """
    if unit_at not in ("w", "fit"):
        raise InputError(f"unit_at: expected 'w' or 'fit', got {unit_at!r}")
    if not w_near_foreground >= 0:  # NaN too
        raise InputError(
            "w_near_foreground: expected a distance ≥ 0 in metres (inf: off), "
            f"got {w_near_foreground}"
        )
    check_noise(noise)
    check_min_support(min_support)
    F = obs.F.astype(np.float64)
    full = dictionary.n_points
    keep = dictionary.supported(F, min_support) if min_support > 0 else np.arange(full)
    sub = dictionary.restrict(keep)
    m = sub.n_points
    xy = sub.foreground.xy
    x_rgb = o_lasso(sub, obs, noise=noise) if m else np.zeros(0)
    visible = extract_detections(xy, x_rgb, threshold=threshold, radius=radius) if m else None
    visible = np.zeros((0, 2)) if visible is None else visible
    empty = np.zeros((0, 2))
    dev_v = np.full(len(visible), -1, dtype=np.int64)
    occ = np.zeros(full)
    occ[keep] = x_rgb
    K = obs.n_w
    if K == 0 or m == 0 or sub.rings is None or len(obs.device_images) != K:
        z = np.zeros(0, dtype=np.int64)
        return CompletionResult(
            visible, occ, visible, dev_v, empty, z, np.zeros(0), np.zeros(0, dtype=bool), empty, z
        )
    problem = sub.problem(F, obs.W, obs.kinds, device_images=obs.device_images)
    share = sub.foreground.correlate(F) / np.maximum(sub.foreground.area, 1)
    u = _Units(problem, xy, share >= hidden_support)
    # step 2: devices ↔ visible points, by the ring-block fit alone
    pv = np.array([int(np.argmin(np.hypot(*(xy - q).T))) for q in visible], dtype=np.int64).reshape(
        -1
    )
    if pv.size:
        fg_c = sub.fill * sub.foreground.correlate(F)
        fg_g = sub.fill * sub.fill * sub.foreground.area + sub.ridge
        idx = np.arange(K)[:, None] * m + pv[None, :]  # (K, n_v) atoms
        fit = (u.c[idx] - fg_c[pv]) - 0.5 * (u.G[idx] - fg_g[pv])
        rows, cols = linear_sum_assignment(-fit)
        for s, q in zip(rows, cols, strict=True):
            u.put(int(s), int(idx[s, q]))
            dev_v[q] = s
    unmatched = visible[dev_v < 0]
    free = [s for s in range(K) if u.atom[s] < 0]
    # step 3a: a remaining device with a W-only position is found there
    w_xy: list[tuple[float, float]] = []
    w_dev: list[int] = []
    if unit_at == "w" and len(obs.device_xy) == K:
        for s in free:
            q = obs.device_xy[s]
            if q is None:
                continue
            near = [*visible.reshape(-1, 2).tolist(), *w_xy]
            if w_merge > 0 and near and np.min(np.hypot(*(np.array(near) - q).T)) < w_merge:
                continue  # the same person twice
            if np.isfinite(w_near_foreground) and not (
                np.hypot(*(xy - q).T).min() <= w_near_foreground
            ):
                continue  # nobody in view near it: a phone outside the area (or a lost one)
            w_xy.append(q)
            w_dev.append(s)
        free = [s for s in free if s not in set(w_dev) and obs.device_xy[s] is None]
    fixed = [s for s in range(K) if u.atom[s] >= 0]
    fixed_xy = np.vstack(
        [
            xy[u.atom[fixed] % m].reshape(-1, 2),
            unmatched.reshape(-1, 2),
            np.array(w_xy, dtype=np.float64).reshape(-1, 2),
        ]
    )
    # step 3b: the others get a dictionary unit, placed greedily, then by coordinate descent
    todo = list(free)
    while todo:
        cand = [(u.best(s, _others_xy(u, s, fixed_xy), exclusion), s) for s in todo]
        (j, _v), s = max(cand, key=lambda t: t[0][1])
        if j < 0:
            break
        u.put(s, j)
        todo.remove(s)
    for _ in range(sweeps):
        moved = False
        for s in free:
            if u.atom[s] < 0:
                continue
            j0 = int(u.atom[s])
            u.take(s)
            j, _ = u.best(s, _others_xy(u, s, fixed_xy), exclusion)
            u.put(s, j0 if j < 0 else j)
            moved |= j >= 0 and j != j0
        if not moved:
            break
    placed = [s for s in free if u.atom[s] >= 0]
    gains = np.array([u.gain(s) for s in placed])
    pts = u.atom[placed] % m
    kept = gains >= min_gain
    np.add.at(occ, keep[pts[kept]], 1.0)
    wu = np.array(w_xy, dtype=np.float64).reshape(-1, 2)
    if len(wu):  # a W unit adds its one unit of occupancy at the nearest candidate point
        near_pt = np.argmin(np.hypot(*(xy[:, None, :] - wu[None, :, :]).transpose(2, 0, 1)), 0)
        np.add.at(occ, keep[near_pt], 1.0)
    return CompletionResult(
        detections=np.vstack([visible.reshape(-1, 2), wu, xy[pts[kept]].reshape(-1, 2)]),
        occupancy=occ,
        visible=visible,
        device_of_visible=dev_v,
        units=xy[pts].reshape(-1, 2),
        device_of_unit=np.asarray(placed, dtype=np.int64),
        gain=gains,
        kept=kept,
        w_units=wu,
        device_of_w_unit=np.asarray(w_dev, dtype=np.int64),
    )
