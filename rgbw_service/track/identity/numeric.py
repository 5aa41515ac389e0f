"""Numerical helpers of the identity models: a stable log-sum-exp."""

from __future__ import annotations

import numpy as np


def logsumexp(a: np.ndarray, axis: int | None = None, keepdims: bool = False) -> np.ndarray:
    """log Σ exp(a) along ``axis``, stable (scipy's version costs ~0.1 ms a call)."""
    a = np.asarray(a, dtype=float)
    m = np.max(a, axis=axis, keepdims=True)
    out: np.ndarray = np.log(np.sum(np.exp(a - m), axis=axis, keepdims=True)) + m
    if keepdims:
        return out
    return np.squeeze(out, axis=axis) if axis is not None else out.reshape(())
