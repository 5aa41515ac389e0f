"""The fitted radio model: correction, noise detection and error bounds per antenna (§3).

:class:`RadioModel` follows the estimator contract: the constructor stores keyword parameters,
:meth:`RadioModel.fit` learns from :class:`LabelledSamples`, learned state ends in ``_``; the
parameters are a :class:`ModelParams` (:mod:`.params`). The fitted pieces, per antenna j of the
site:

- power-regression coefficients a_j, b_j (§3.1; :mod:`.correction`);
- two noise classifiers (RBF SVMs, §3.2): one on the temporal features of Eq. 4 (``lags``
  steps), one on the current step only (the Fig. 8 variant); label 1 when |r̂_j − d_j| > 1.5 m;
- lower/upper bound regressors (RBF SVRs, Eq. 5) for each noise-detection mode ("none",
  "current", "temporal"), each fitted on the readings that mode keeps — judged by
  out-of-fold classifier predictions, so the widths are honest about misclassified noise;
- the fingerprint database of the calibration walk (the ``fingerprinting`` baseline).

Saving and loading (:mod:`.modelfile`) use a documented msgpack layout (``docs/radio.md``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Literal

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.model_selection import KFold

from rgbw_service.errors import InputError, ModelError
from rgbw_service.radio.bounds import local_quantile_targets
from rgbw_service.radio.correction import apply_power_law, fit_power_law
from rgbw_service.radio.features import temporal_features
from rgbw_service.radio.fingerprint import reference_points
from rgbw_service.radio.params import NOISE_LABEL_M, ModelParams
from rgbw_service.radio.pathloss import closed_form_radius
from rgbw_service.radio.position_radius import PositionRadius, measure_position_radius
from rgbw_service.radio.rbf import RbfMachine, fit_classifier, fit_regressor
from rgbw_service.radio.samples import LabelledSamples, device_sequences
from rgbw_service.site.model import Site

__all__ = [
    "NOISE_LABEL_M",
    "NOISE_MODES",
    "SVC_GRID",
    "ModelParams",
    "NoiseMode",
    "RadioModel",
    "fit_model",
    "load_model",
]

NoiseMode = Literal["none", "current", "temporal"]
NOISE_MODES: tuple[NoiseMode, ...] = ("none", "current", "temporal")


MIN_SAMPLES = 20
"""The fewest labelled samples (RSS of the walker's phone with its true position) a fit takes."""


@dataclass(eq=False)
class RadioModel(BaseEstimator):  # type: ignore[misc]  # sklearn ships no type stubs
    """Per-antenna radio model of a site. Construct with parameters, then :meth:`fit`.

    The constructor only stores ``params``; ``get_params`` / ``set_params`` and
    ``sklearn.base.clone`` work as for a scikit-learn estimator. The fitted state (the
    attributes ending in ``_``) is set by :meth:`fit` or :func:`load_model`; before that those
    attributes are empty placeholders (a dataclass declares them), so whether the model is
    fitted is told by ``__sklearn_is_fitted__``, which ``sklearn.utils.validation.
    check_is_fitted`` asks.
    """

    params: ModelParams = field(default_factory=ModelParams)
    # fitted state
    site_id_: str | None = field(default=None, init=False, repr=False)
    site_fingerprint_: str | None = field(default=None, init=False, repr=False)
    antenna_ids_: tuple[str, ...] = field(default=(), init=False, repr=False)
    rss0_: np.ndarray = field(default_factory=lambda: np.zeros(0), init=False, repr=False)
    beta_: np.ndarray = field(default_factory=lambda: np.zeros(0), init=False, repr=False)
    a_: np.ndarray = field(default_factory=lambda: np.zeros(0), init=False, repr=False)
    b_: np.ndarray = field(default_factory=lambda: np.zeros(0), init=False, repr=False)
    fill_: np.ndarray = field(default_factory=lambda: np.zeros(0), init=False, repr=False)
    r_max_: float = field(default=0.0, init=False, repr=False)
    # temporal/current
    noise_: dict[str, tuple[RbfMachine, ...]] = field(default_factory=dict, init=False, repr=False)
    bounds_: dict[str, tuple[tuple[RbfMachine, RbfMachine], ...]] = field(
        default_factory=dict, init=False, repr=False
    )
    ref_xy_: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)), init=False, repr=False)
    ref_rss_: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)), init=False, repr=False)
    info_: dict[str, Any] = field(default_factory=dict, init=False, repr=False)
    position_radius_: PositionRadius | None = field(default=None, init=False, repr=False)

    # -- identity -----------------------------------------------------------------------------
    def __sklearn_is_fitted__(self) -> bool:
        return self.site_id_ is not None

    def _fitted(self) -> None:
        if self.site_id_ is None:
            raise ModelError("RadioModel: not fitted (call fit or load_model first)")

    @property
    def site_id(self) -> str:
        self._fitted()
        assert self.site_id_ is not None
        return self.site_id_

    @property
    def site_fingerprint(self) -> str:
        self._fitted()
        assert self.site_fingerprint_ is not None
        return self.site_fingerprint_

    @property
    def antenna_ids(self) -> tuple[str, ...]:
        self._fitted()
        return self.antenna_ids_

    def index(self, antenna: str) -> int:
        """Column of ``antenna`` in the model's arrays; InputError for an unknown id."""
        try:
            return self.antenna_ids.index(antenna)
        except ValueError:
            raise InputError(
                f"antenna: expected one of {', '.join(self.antenna_ids)}, got {antenna!r}"
            ) from None

    # -- the per-antenna maps ------------------------------------------------------------------
    def _columns(self, name: str, a: np.ndarray) -> np.ndarray:
        """``a`` as floats of shape (n, α) or (α,) in antenna order; InputError otherwise."""
        self._fitted()
        arr = np.asarray(a, dtype=float)
        alpha = len(self.antenna_ids_)
        if arr.ndim not in (1, 2) or arr.shape[-1] != alpha:
            raise InputError(
                f"{name}: expected shape (n, {alpha}), columns in antenna order "
                f"{', '.join(self.antenna_ids_)}, got {arr.shape}"
            )
        return arr

    def closed_form(self, rss: np.ndarray) -> np.ndarray:
        """Eq. 3 for an RSS matrix (n, α) in antenna order: radii (n, α), NaN stays NaN."""
        return closed_form_radius(self._columns("rss", rss), self.rss0_, self.beta_)

    def correct(self, antenna: str, r: np.ndarray) -> np.ndarray:
        """r̂ = (r / a_j)^(1 / b_j) for closed-form radii ``r`` of any shape (§3.1)."""
        j = self.index(antenna)
        return apply_power_law(r, float(self.a_[j]), float(self.b_[j]))

    def correct_all(self, r: np.ndarray) -> np.ndarray:
        """:meth:`correct` of a radius matrix (n, α) in antenna order."""
        r = self._columns("r", r)
        # §3.1: r̂_j = (r_j / a_j)^(1 / b_j), per column
        with np.errstate(invalid="ignore"):
            return np.asarray(np.power(np.maximum(r, 0.0) / self.a_, 1.0 / self.b_))

    def bounds(
        self, antenna: str, r_hat: np.ndarray, mode: NoiseMode = "temporal"
    ) -> tuple[np.ndarray, np.ndarray]:
        """(B_l, B_h) of Eq. 5 for corrected radii of shape (n,), with B_l ≤ r̂ ≤ B_h.

        ``mode`` picks the regressors fitted on the readings that noise-detection mode keeps.
        Each bound is at least ``min_half_width_m`` from r̂, and B_l ≥ 0. A radius gets the
        same bounds alone or in a batch (:meth:`RbfMachine.decision_rows`).
        """
        j = self.index(antenna)
        if mode not in self.bounds_:
            raise InputError(f"mode: expected one of {', '.join(NOISE_MODES)}, got {mode!r}")
        lo_m, hi_m = self.bounds_[mode][j]
        x = np.asarray(r_hat, dtype=float).reshape(-1)
        if not np.all(np.isfinite(x)):
            bad = x[~np.isfinite(x)][0]
            raise InputError(f"r_hat: expected finite corrected radii, metres, got {bad}")
        X = x[:, None]
        h = self.params.min_half_width_m
        # Eq. 5: B_l(r̂) < r̂ < B_h(r̂)
        lo = np.maximum(np.minimum(lo_m.decision_rows(X), x - h), 0.0)
        hi = np.maximum(hi_m.decision_rows(X), x + h)
        return lo, hi

    def features(
        self,
        t: np.ndarray,
        r_hat: np.ndarray,
        *,
        temporal: bool,
        start: np.ndarray | None = None,
    ) -> np.ndarray:
        """Eq. 4 features of one device's sequence (t (n,), r̂ (n, α)): shape (n, 2αL).

        ``start`` (int ndarray of shape (n,)) stacks several devices' sequences: row i's
        sequence begins at row ``start[i]`` (see :func:`temporal_features`).
        """
        self._fitted()
        return temporal_features(
            t,
            r_hat,
            lags=self.params.lags_of(temporal),
            window_ms=self.params.window_ms,
            fill=self.fill_,
            r_max=self.r_max_,
            start=start,
        )

    def noise_scores(self, X: np.ndarray, *, temporal: bool) -> np.ndarray:
        """SVM decision values (n, α) of feature rows X; > 0 means "noisy" (y = 1).

        A row gets the same scores alone or in a batch (:meth:`RbfMachine.decision_rows`).
        """
        self._fitted()
        machines = self.noise_["temporal" if temporal else "current"]
        return np.column_stack([m.decision_rows(X) for m in machines])

    # -- fitting ------------------------------------------------------------------------------
    def fit(self, site: Site, samples: LabelledSamples) -> RadioModel:
        """Fit every per-antenna piece on labelled samples of ``site``; returns self.

        A fit that raises leaves the model as it was (unfitted, or with its previous fit).
        """
        fitted = RadioModel(params=self.params)
        fitted._learn(site, samples)
        for f in fields(self):
            if f.name.endswith("_"):
                setattr(self, f.name, getattr(fitted, f.name))
        return self

    def _learn(self, site: Site, samples: LabelledSamples) -> None:
        """:meth:`fit` on this (fresh) model."""
        p = self.params
        ant = site.antenna_ids
        if samples.antennas != ant:
            raise InputError(f"samples.antennas: expected the site's {ant}, got {samples.antennas}")
        if len(samples) < MIN_SAMPLES:
            raise InputError(
                f"samples: expected at least {MIN_SAMPLES} labelled samples, got {len(samples)}"
            )
        rng = np.random.default_rng(p.seed)
        self.site_id_, self.site_fingerprint_, self.antenna_ids_ = (
            site.site,
            site.fingerprint(),
            ant,
        )
        self.rss0_ = np.array([a.rss0 for a in site.antennas], dtype=float)
        self.beta_ = np.array([a.beta for a in site.antennas], dtype=float)
        d = samples.true_radius(site)
        r = self.closed_form(samples.rss)
        alpha = len(ant)
        self.a_, self.b_ = np.ones(alpha), np.ones(alpha)
        for j in range(alpha):
            ok = np.isfinite(r[:, j])
            try:
                self.a_[j], self.b_[j] = fit_power_law(r[ok, j], d[ok, j], method=p.correction_fit)
            except InputError as exc:
                raise InputError(f"antenna {ant[j]}: correction: {exc}") from None
        rh = self.correct_all(r)
        self.fill_ = np.array([np.median(rh[np.isfinite(rh[:, j]), j]) for j in range(alpha)])
        self.r_max_ = _site_extent(site) * 1.5
        feats = {
            temporal: _features_by_device(self, samples, rh, temporal) for temporal in (True, False)
        }
        labels = np.abs(rh - d) > p.noise_m  # §3.2: y_j = 1 when |r̂_j − d_j| > 1.5 m
        keep_by_mode: dict[NoiseMode, np.ndarray] = {"none": np.isfinite(rh)}
        self.noise_ = {}
        for name, temporal in (("temporal", True), ("current", False)):
            machines, kept = [], np.zeros_like(rh, dtype=bool)
            for j in range(alpha):
                rows = np.flatnonzero(np.isfinite(rh[:, j]))
                X, y = feats[temporal][rows], labels[rows, j]
                train = _subsample(rows.size, p.max_train, rng)
                C, g = _select_svc(X[train], y[train], p) if p.svc_grid else (p.svc_c, p.svc_gamma)
                m, _ = fit_classifier(
                    X[train],
                    y[train],
                    C=C,
                    gamma=g / X.shape[1],
                    class_weight="balanced" if p.svc_balanced else None,
                )
                machines.append(m)
                kept[rows, j] = ~_out_of_fold_noisy(X, y, p, (C, g))
            self.noise_[name] = tuple(machines)
            keep_by_mode["temporal" if temporal else "current"] = kept
        self.bounds_ = {}
        for mode, kept in keep_by_mode.items():
            pairs = []
            for j in range(alpha):
                sel = np.flatnonzero(kept[:, j])
                if sel.size < 5:
                    sel = np.flatnonzero(np.isfinite(rh[:, j]))
                x, lo, hi = local_quantile_targets(
                    rh[sel, j], d[sel, j], quantiles=p.quantiles, k=p.bound_k
                )
                train = _subsample(x.size, min(p.max_train, 800), rng)
                lo_m, _ = fit_regressor(x[train, None], lo[train], C=p.svr_c)
                hi_m, _ = fit_regressor(x[train, None], hi[train], C=p.svr_c)
                pairs.append((lo_m, hi_m))
            self.bounds_[mode] = tuple(pairs)
        self.ref_xy_, self.ref_rss_ = reference_points(
            samples.xy, samples.rss, cell_m=p.fingerprint_cell_m
        )
        self.info_ = {
            "samples": len(samples),
            "devices": len(set(samples.device)),
            "noise_share": [float(np.mean(labels[np.isfinite(rh[:, j]), j])) for j in range(alpha)],
        }
        self.position_radius_ = None
        if p.radius_folds:  # K more fits: the positions' errors on samples not fitted on
            self.position_radius_ = measure_position_radius(site, samples, p, folds=p.radius_folds)

    def save(self, path: str | Path) -> None:
        """Write the model file (msgpack layout ``rgbw.radio-model/2``, ``docs/radio.md``)."""
        from rgbw_service.radio.modelfile import save_model

        save_model(self, path)


def _site_extent(site: Site) -> float:
    """Diagonal of the box holding the ground area and the antennas, metres."""
    g = site.ground
    xs = [g.x_min, g.x_max, *(a.x for a in site.antennas)]
    ys = [g.y_min, g.y_max, *(a.y for a in site.antennas)]
    return float(np.hypot(max(xs) - min(xs), max(ys) - min(ys)))


def _features_by_device(
    model: RadioModel, samples: LabelledSamples, r_hat: np.ndarray, temporal: bool
) -> np.ndarray:
    """Eq. 4 features of every sample, each computed within its device's own sequence."""
    L = model.params.lags_of(temporal)
    X = np.empty((len(samples), 2 * len(model.antenna_ids_) * L))
    for _, idx in device_sequences(samples):
        X[idx] = model.features(samples.t[idx], r_hat[idx], temporal=temporal)
    return X


def _subsample(n: int, cap: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of at most ``cap`` of ``n`` rows (all of them when n ≤ cap), sorted."""
    if n <= cap:
        return np.arange(n)
    return np.sort(rng.choice(n, size=cap, replace=False))


def _out_of_fold_noisy(
    X: np.ndarray, y: np.ndarray, p: ModelParams, selected: tuple[float, float]
) -> np.ndarray:
    """Noise predictions of each row by a classifier not fitted on it (contiguous folds, so
    that temporally correlated neighbours do not leak); bool of shape (n,)."""
    n = X.shape[0]
    out = np.zeros(n, dtype=bool)
    if n < 2 * p.folds:
        return y.astype(bool)
    C, g = selected
    rng = np.random.default_rng(p.seed + 1)
    for train, test in KFold(n_splits=p.folds, shuffle=False).split(X):
        sub = train[_subsample(train.size, p.max_train, rng)]
        m, _ = fit_classifier(
            X[sub],
            y[sub],
            C=C,
            gamma=g / X.shape[1],
            class_weight="balanced" if p.svc_balanced else None,
        )
        out[test] = m.decision(X[test]) > 0
    return out


SVC_GRID = ((0.3, 0.3), (0.3, 1.0), (1.0, 0.3), (1.0, 1.0), (1.0, 3.0), (3.0, 0.3), (3.0, 1.0))
"""(C, γ·d) pairs tried by :func:`_select_svc` (γ relative to 1 / n_features)."""


def _select_svc(X: np.ndarray, y: np.ndarray, p: ModelParams) -> tuple[float, float]:
    """(C, γ·d) of the grid with the best contiguous-fold ROC AUC on the calibration data."""
    from sklearn.metrics import roc_auc_score

    if len(np.unique(y)) < 2 or X.shape[0] < 4 * p.folds:
        return p.svc_c, p.svc_gamma
    best, best_auc = (p.svc_c, p.svc_gamma), -1.0
    for C, g in SVC_GRID:
        scores = np.zeros(X.shape[0])
        for train, test in KFold(n_splits=p.folds, shuffle=False).split(X):
            m, _ = fit_classifier(
                X[train],
                y[train],
                C=C,
                gamma=g / X.shape[1],
                class_weight="balanced" if p.svc_balanced else None,
            )
            scores[test] = m.decision(X[test])
        auc = float(roc_auc_score(y, scores))
        if auc > best_auc:
            best, best_auc = (C, g), auc
    return best


def fit_model(
    site: Site, samples: LabelledSamples, params: ModelParams | None = None
) -> RadioModel:
    """Fit a :class:`RadioModel` (the same code self-calibration runs live)."""
    return RadioModel(params=params or ModelParams()).fit(site, samples)


def load_model(path: str | Path, site: Site) -> RadioModel:
    """Read a model file, refusing one of another version or fitted for another site."""
    from rgbw_service.radio.modelfile import read_model

    return read_model(path, site)
