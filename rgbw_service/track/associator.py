"""Gated frame-to-frame optimal assignment of detections to tracks.

For track i with predicted measurement ẑᵢ and innovation covariance Sᵢ, and detection zⱼ,

    d²ᵢⱼ = (zⱼ − ẑᵢ)ᵀ Sᵢ⁻¹ (zⱼ − ẑᵢ)

(the squared Mahalanobis distance). Pairs with d²ᵢⱼ > ``gate`` (a χ²₂ quantile) or with
‖zⱼ − ẑᵢ‖ > ``max_distance`` are infeasible; the assignment minimising Σ d²ᵢⱼ over the
feasible pairs is found by ``scipy.optimize.linear_sum_assignment``.

Confirmed tracks first (``confirmed_first``, a matching cascade as in DeepSORT)
    A tentative track starts with a wide covariance, so its d² to any nearby detection is
    small: in one joint assignment it takes the detections of the confirmed track beside it,
    which then coasts, starves and ends, and the person's identity passes to a new track.
    With ``confirmed_first`` the confirmed tracks are assigned first, and the tentative ones
    get the detections that are left. Measured on tuning scenes (12 people, truth + 0.2 m
    noise): a person keeps one track 7.1 s (duration-weighted mean) instead of 3.5 s
    (``docs/tracking.md``).

Isolated tracks first (``isolated_first``)
    Only the confirmed tracks with no other confirmed track within ``max_distance`` are served
    first; the others and the tentative ones share one joint assignment of what is left. A
    detection near an isolated track is its own person's (or an outlier of it), so a tentative
    track born beside it from an outlier cannot take its detections and fragment the person.
    In a crowd, where the neighbours' tracks are closer than that, a newcomer's tentative
    track still competes with them, so people whose track was lost are picked up again, which
    confirmed-first costs with a localizer's misses. Two people in 8 × 8 m at 0.3 m of error
    went through 3.0 tracks each in 12 s instead of 5.0 jointly; on the simulated crowds it
    moved identity and MOTA by noise-level amounts both ways, so ``LOCALIZER_TRACKING`` leaves
    it off (``docs/tracking.md``, "Isolated tracks first").
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from rgbw_service.track.base import Association, Track, Updater
from rgbw_service.track.checks import positive

CHI2_2DOF_99 = 9.21
"""99 % quantile of χ² with 2 degrees of freedom."""

_INFEASIBLE = 1e9


class GatedHungarianAssociator:
    """Mahalanobis-gated optimal assignment.

    Parameters
    ----------
    updater : gives each track's predicted measurement and innovation covariance
    gate : χ²₂ threshold on d² (default the 99 % quantile)
    max_distance : hard Euclidean gate, metres (a coasting track's covariance grows; this keeps
        its gate from swallowing the crowd)
    confirmed_first : assign the confirmed tracks before the tentative ones (see above)
    isolated_first : assign first only the confirmed tracks without another confirmed track
        within ``max_distance`` (see above; ``confirmed_first`` wins when both are set)
    """

    def __init__(
        self,
        updater: Updater,
        *,
        gate: float = CHI2_2DOF_99,
        max_distance: float = 1.0,
        confirmed_first: bool = False,
        isolated_first: bool = False,
    ) -> None:
        self.updater = updater
        # inf: no gate of that kind
        self.gate = positive("gate", gate, finite=False, unit=" (a χ²₂ threshold)")
        self.max_distance = positive("max_distance", max_distance, finite=False, unit=" (m)")
        self.confirmed_first = bool(confirmed_first)
        self.isolated_first = bool(isolated_first)

    def distances(
        self, tracks: list[Track], detections: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Squared Mahalanobis and Euclidean distances, each ndarray of shape (n_tracks, k)."""
        n, k = len(tracks), len(detections)
        if n == 0 or k == 0:
            return np.zeros((n, k)), np.zeros((n, k))
        many = getattr(self.updater, "innovation_many", None)
        if many is not None:  # one stacked inverse (the same bits as one by one)
            zhat, S = many([tr.state for tr in tracks])
            Sinv = np.linalg.inv(S)
        else:
            zhat = np.empty((n, 2))
            Sinv = np.empty((n, 2, 2))
            for i, tr in enumerate(tracks):
                zhat[i], S = self.updater.innovation(tr.state)
                Sinv[i] = np.linalg.inv(S)
        nu = detections[None, :, :] - zhat[:, None, :]  # (n, k, 2)
        # d² = νᵀ S⁻¹ ν
        d2 = np.einsum("nki,nij,nkj->nk", nu, Sinv, nu)
        return d2, np.sqrt(np.einsum("nki,nki->nk", nu, nu))

    def _crowded(self, tracks: list[Track], confirmed: np.ndarray) -> np.ndarray:
        """Which tracks have another confirmed track within ``max_distance`` (predicted
        positions), ndarray of shape (n,) of bool."""
        n = len(tracks)
        if n < 2 or not confirmed.any():
            return np.zeros(n, dtype=bool)
        xy = np.array([tr.state.mean[:2] for tr in tracks])
        d = np.linalg.norm(xy[:, None, :] - xy[None, confirmed, :], axis=2)  # (n, n_confirmed)
        d[np.flatnonzero(confirmed), np.arange(int(confirmed.sum()))] = np.inf  # not itself
        crowded: np.ndarray = (d <= self.max_distance).any(axis=1)
        return crowded

    def associate(self, tracks: list[Track], detections: np.ndarray) -> Association:
        det = np.asarray(detections, dtype=float).reshape(-1, 2)
        n, k = len(tracks), len(det)
        d2, de = self.distances(tracks, det)
        gated = (d2 <= self.gate) & (de <= self.max_distance)
        pairs: list[tuple[int, int]] = []
        if self.confirmed_first or self.isolated_first:
            first = np.array([tr.confirmed for tr in tracks], dtype=bool)
            if not self.confirmed_first:
                first &= ~self._crowded(tracks, first)
            groups = [np.flatnonzero(first), np.flatnonzero(~first)]
        else:
            groups = [np.arange(n)]
        free = np.ones(k, dtype=bool)
        for rows_of in groups:
            cols_of = np.flatnonzero(free)
            g = gated[np.ix_(rows_of, cols_of)]
            if not g.any():
                continue
            cost = np.where(g, d2[np.ix_(rows_of, cols_of)], _INFEASIBLE)
            rows, cols = linear_sum_assignment(cost)
            for i, j in zip(rows, cols, strict=True):
                if g[i, j]:
                    pairs.append((int(rows_of[i]), int(cols_of[j])))
                    free[cols_of[j]] = False
        pairs.sort()
        used_t = {i for i, _ in pairs}
        used_d = {j for _, j in pairs}
        return Association(
            pairs=tuple(pairs),
            unassigned_tracks=tuple(i for i in range(n) if i not in used_t),
            unassigned_detections=tuple(j for j in range(k) if j not in used_d),
            gated=gated,
        )
