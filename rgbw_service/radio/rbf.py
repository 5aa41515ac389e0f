"""A fitted RBF-kernel SVM or SVR as plain arrays, evaluated without scikit-learn.

scikit-learn fits (``StandardScaler`` + ``SVC``/``SVR`` with ``kernel="rbf"``); this module keeps
only what the decision function needs, so that a model file holds numbers, never pickles:

    z = (x − mean) / scale
    f(x) = Σ_i c_i · exp(−γ ‖z − s_i‖²) + b

with support vectors s_i, dual coefficients c_i and intercept b. For a binary ``SVC`` f is its
``decision_function`` (f > 0 means ``classes_[1]``); for an ``SVR`` it is ``predict``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC, SVR

from rgbw_service.errors import InputError
from rgbw_service.radio.arrays import field, pack_array, unpack_array


@dataclass(frozen=True)
class RbfMachine:
    """The arrays of a fitted RBF machine.

    Attributes
    ----------
    mean, scale : ndarrays of shape (d,), the standardisation of the inputs
    support : ndarray of shape (m, d), support vectors in standardised units (m may be 0)
    coef : ndarray of shape (m,), dual coefficients
    intercept : the constant b
    gamma : the RBF kernel width γ (of the standardised inputs)
    """

    mean: np.ndarray
    scale: np.ndarray
    support: np.ndarray
    coef: np.ndarray
    intercept: float
    gamma: float

    def __post_init__(self) -> None:
        d = self.mean.shape[0] if self.mean.ndim == 1 else -1
        if (
            d < 1
            or self.scale.shape != (d,)
            or self.support.ndim != 2
            or self.support.shape[1] != d
            or self.coef.shape != (self.support.shape[0],)
        ):
            raise InputError(
                "RbfMachine: expected mean, scale (d,), support (m, d), coef (m,), got "
                f"{self.mean.shape}, {self.scale.shape}, {self.support.shape}, {self.coef.shape}"
            )
        if not (np.isfinite(self.gamma) and self.gamma > 0) or np.any(self.scale <= 0):
            raise InputError(f"RbfMachine: expected gamma > 0 and scale > 0, got γ={self.gamma}")

    @property
    def n_features(self) -> int:
        return int(self.mean.shape[0])

    def _rows(self, X: np.ndarray) -> np.ndarray:
        """``X`` as finite floats of shape (n, d); InputError otherwise."""
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != self.n_features:
            raise InputError(f"X: expected shape (n, {self.n_features}), got {X.shape}")
        if not np.all(np.isfinite(X)):
            raise InputError("X: expected finite features, got NaN or infinite values")
        return X

    def decision(self, X: np.ndarray) -> np.ndarray:
        """f(x) for each row of ``X`` (shape (n, d)): ndarray of shape (n,)."""
        X = self._rows(X)
        if self.support.shape[0] == 0:
            return np.full(X.shape[0], self.intercept)
        Z = (X - self.mean) / self.scale
        # ‖z − s‖² = ‖z‖² + ‖s‖² − 2 z·s
        d2 = (Z * Z).sum(1)[:, None] + (self.support**2).sum(1)[None, :] - 2.0 * Z @ self.support.T
        K = np.exp(-self.gamma * np.maximum(d2, 0.0))
        return np.asarray(K @ self.coef + self.intercept)

    def decision_rows(self, X: np.ndarray) -> np.ndarray:
        """f(x) for each row of ``X``, computed so that a row's value does not depend on the
        other rows.

        :meth:`decision` lets BLAS choose its kernel by the batch's shape, so the last bits of
        a row differ between scoring it alone and in a batch. Here every row goes through the
        same sequence of floating-point operations (the cross products feature by feature,
        the kernel sum by numpy's row-wise reduction): the streaming pipeline can batch the
        readings of many devices and still give each reading the value it would get alone.
        Slower than :meth:`decision` for large batches of many features.

        Parameters
        ----------
        X : ndarray of shape (n, d)

        Returns
        -------
        ndarray of shape (n,)
        """
        X = self._rows(X)
        if self.support.shape[0] == 0:
            return np.full(X.shape[0], self.intercept)
        Z = (X - self.mean) / self.scale
        St = self._support_t
        # z·s = Σ_k z_k s_k, accumulated feature by feature (elementwise: no kernel choice)
        cross = np.multiply.outer(Z[:, 0], St[0])
        term = np.empty_like(cross)
        for k in range(1, self.n_features):
            cross += np.multiply(Z[:, k, None], St[k], out=term)
        # ‖z − s‖² = ‖z‖² + ‖s‖² − 2 z·s
        d2 = (Z * Z).sum(1)[:, None] + self._support_sq[None, :] - 2.0 * cross
        K = np.exp(-self.gamma * np.maximum(d2, 0.0))
        return np.asarray((K * self.coef).sum(axis=1) + self.intercept)

    @functools.cached_property
    def _support_t(self) -> np.ndarray:
        """The support vectors as rows of features: ndarray of shape (d, m), C order."""
        return np.ascontiguousarray(self.support.T)

    @functools.cached_property
    def _support_sq(self) -> np.ndarray:
        """‖s_i‖²: ndarray of shape (m,)."""
        return np.asarray((self.support**2).sum(1))

    @staticmethod
    def constant(value: float, n_features: int) -> RbfMachine:
        """A machine that always answers ``value`` (a classifier fitted on one class only)."""
        return RbfMachine(
            mean=np.zeros(n_features),
            scale=np.ones(n_features),
            support=np.zeros((0, n_features)),
            coef=np.zeros(0),
            intercept=float(value),
            gamma=1.0,
        )

    # -- (de)serialisation as plain msgpack-able values ------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {
            "mean": pack_array(self.mean),
            "scale": pack_array(self.scale),
            "support": pack_array(self.support),
            "coef": pack_array(self.coef),
            "intercept": float(self.intercept),
            "gamma": float(self.gamma),
        }

    @staticmethod
    def from_dict(data: Any, where: str) -> RbfMachine:
        return RbfMachine(
            mean=unpack_array(field(data, "mean", where), f"{where}.mean", ndim=1),
            scale=unpack_array(field(data, "scale", where), f"{where}.scale", ndim=1),
            support=unpack_array(field(data, "support", where), f"{where}.support", ndim=2),
            coef=unpack_array(field(data, "coef", where), f"{where}.coef", ndim=1),
            intercept=float(field(data, "intercept", where, float)),
            gamma=float(field(data, "gamma", where, float)),
        )


def _scaler(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    sc = StandardScaler().fit(X)
    scale = np.where(sc.scale_ > 0, sc.scale_, 1.0)
    return np.asarray(sc.mean_, dtype=float), np.asarray(scale, dtype=float)


def default_gamma(n_features: int) -> float:
    """scikit-learn's ``gamma="scale"`` for standardised inputs: 1 / n_features."""
    return 1.0 / max(n_features, 1)


def fit_classifier(
    X: np.ndarray,
    y: np.ndarray,
    *,
    C: float = 1.0,
    gamma: float | None = None,
    class_weight: str | None = "balanced",
) -> tuple[RbfMachine, SVC | None]:
    """Fit standardisation + an RBF ``SVC`` on (X (n, d), y (n,) in {0, 1}).

    Returns the array machine and the scikit-learn estimator (None when ``y`` has one class:
    the machine is then the constant ±1 of that class).
    """
    X = np.asarray(X, dtype=float)
    y = np.asarray(y).astype(int)
    d = X.shape[1]
    if len(np.unique(y)) < 2:
        return RbfMachine.constant(1.0 if (y.size and y[0] == 1) else -1.0, d), None
    mean, scale = _scaler(X)
    g = default_gamma(d) if gamma is None else float(gamma)
    svc = SVC(kernel="rbf", C=C, gamma=g, class_weight=class_weight)
    svc.fit((X - mean) / scale, y)
    # For a binary SVC, decision_function = dual_coef_ · K + intercept_, positive → classes_[1].
    sign = 1.0 if int(svc.classes_[1]) == 1 else -1.0
    machine = RbfMachine(
        mean=mean,
        scale=scale,
        support=np.asarray(svc.support_vectors_, dtype=float),
        coef=sign * np.asarray(svc.dual_coef_[0], dtype=float),
        intercept=sign * float(svc.intercept_[0]),
        gamma=g,
    )
    return machine, svc


def fit_regressor(
    X: np.ndarray,
    y: np.ndarray,
    *,
    C: float = 10.0,
    epsilon: float = 0.05,
    gamma: float | None = None,
) -> tuple[RbfMachine, SVR]:
    """Fit standardisation + an RBF ``SVR`` on (X (n, d), y (n,))."""
    X = np.asarray(X, dtype=float)
    mean, scale = _scaler(X)
    g = default_gamma(X.shape[1]) if gamma is None else float(gamma)
    svr = SVR(kernel="rbf", C=C, epsilon=epsilon, gamma=g)
    svr.fit((X - mean) / scale, np.asarray(y, dtype=float))
    machine = RbfMachine(
        mean=mean,
        scale=scale,
        support=np.asarray(svr.support_vectors_, dtype=float),
        coef=np.asarray(svr.dual_coef_[0], dtype=float),
        intercept=float(svr.intercept_[0]),
        gamma=g,
    )
    return machine, svr
