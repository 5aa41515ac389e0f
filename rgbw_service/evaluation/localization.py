"""Localization scores: per-frame optimal matching of detections to truth (paper §6.2).

In each frame the detections and the people in view are matched one-to-one by the Hungarian
algorithm on Euclidean ground distance (pairs farther than the threshold are never matched); a
matched pair closer than the threshold is a true positive. The paper uses 1 m ("a true positive
is a detection on the ground that is less than 1 m away from the ground truth"); 0.5 m, the MODA
convention, is reported beside it.

    recall    = TP / #people      precision = TP / #detections      F1 = 2PR / (P + R)

summed over all frames (micro-average); ``mean_error_m`` is the mean distance of the TP pairs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from rgbw_service.errors import InputError

PAPER_THRESHOLD_M = 1.0
MODA_THRESHOLD_M = 0.5


@dataclass(frozen=True)
class FrameMatch:
    """The outcome of matching one frame.

    Attributes
    ----------
    tp : number of true positives
    n_detections, n_truth : counts in the frame
    errors : ndarray of shape (tp,), the distances of the matched pairs, metres
    pairs : ndarray of shape (tp, 2), int: (detection index, truth index) of each TP
    """

    tp: int
    n_detections: int
    n_truth: int
    errors: np.ndarray
    pairs: np.ndarray


def as_points(a: np.ndarray, name: str) -> np.ndarray:
    """``a`` as ground points (n, 2), metres; InputError naming ``name`` for another shape
    (it is never reshaped) or a non-finite coordinate. An empty array is (0, 2)."""
    arr = np.asarray(a, dtype=float)
    if arr.size == 0:
        return np.zeros((0, 2))
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise InputError(f"{name}: expected an array of shape (n, 2), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name}: contains NaN or infinite coordinates")
    return arr


def match_frame(
    detections: np.ndarray, truth: np.ndarray, threshold: float = PAPER_THRESHOLD_M
) -> FrameMatch:
    """Match detections (k, 2) to truth (n, 2) one-to-one; see the module docstring."""
    if not threshold > 0:
        raise InputError(f"threshold: expected a positive distance in metres, got {threshold}")
    det = as_points(detections, "detections")
    tru = as_points(truth, "truth")
    if len(det) == 0 or len(tru) == 0:
        return FrameMatch(0, len(det), len(tru), np.zeros(0), np.zeros((0, 2), dtype=np.int64))
    d = np.linalg.norm(det[:, None, :] - tru[None, :, :], axis=2)
    # Pairs beyond the threshold may not be matched: give them a cost no valid matching pays,
    # so the assignment maximises the number of TPs first and then minimises their distance.
    big = 1e6
    cost = np.where(d < threshold, d, big)
    rows, cols = linear_sum_assignment(cost)
    ok = d[rows, cols] < threshold
    pairs = np.column_stack([rows[ok], cols[ok]]).astype(np.int64)
    return FrameMatch(int(ok.sum()), len(det), len(tru), d[rows[ok], cols[ok]], pairs)


@dataclass
class LocalizationTally:
    """Accumulates frame matches into the overall scores."""

    threshold: float = PAPER_THRESHOLD_M
    frames: int = 0
    tp: int = 0
    detections: int = 0
    truth: int = 0
    error_sum: float = 0.0

    def add(self, detections: np.ndarray, truth: np.ndarray) -> FrameMatch:
        m = match_frame(detections, truth, self.threshold)
        self.frames += 1
        self.tp += m.tp
        self.detections += m.n_detections
        self.truth += m.n_truth
        self.error_sum += float(m.errors.sum())
        return m

    @property
    def recall(self) -> float:
        return self.tp / self.truth if self.truth else float("nan")

    @property
    def precision(self) -> float:
        return self.tp / self.detections if self.detections else float("nan")

    @property
    def f1(self) -> float:
        p, r = self.precision, self.recall
        if not (np.isfinite(p) and np.isfinite(r)) or p + r == 0:
            return 0.0 if np.isfinite(p) and np.isfinite(r) else float("nan")
        return 2 * p * r / (p + r)

    @property
    def mean_error_m(self) -> float:
        return self.error_sum / self.tp if self.tp else float("nan")

    def summary(self) -> dict[str, float | int]:
        return {
            "frames": self.frames,
            "recall": self.recall,
            "precision": self.precision,
            "f1": self.f1,
            "mean_error_m": self.mean_error_m,
        }
