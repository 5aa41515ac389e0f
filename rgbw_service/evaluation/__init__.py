"""Scoring: localization (recall, precision, F1, error), radius statistics, assignment."""

from rgbw_service.evaluation.identity import AnchorAssignment, assignment_accuracy
from rgbw_service.evaluation.localization import (
    MODA_THRESHOLD_M,
    PAPER_THRESHOLD_M,
    FrameMatch,
    LocalizationTally,
    match_frame,
)
from rgbw_service.evaluation.radius import ErrorStats, binned_error_stats, error_stats
from rgbw_service.evaluation.runner import EvalResult, evaluate, iter_frames, paired_truth

__all__ = [
    "MODA_THRESHOLD_M",
    "PAPER_THRESHOLD_M",
    "AnchorAssignment",
    "ErrorStats",
    "EvalResult",
    "FrameMatch",
    "LocalizationTally",
    "assignment_accuracy",
    "binned_error_stats",
    "error_stats",
    "evaluate",
    "iter_frames",
    "match_frame",
    "paired_truth",
]
