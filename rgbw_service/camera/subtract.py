"""Background subtraction for the camera agent: RGB frames → the binary foreground mask F.

OpenCV's MOG2 or KNN model, with shadows detected and removed (they are marked 127 in the
model's output; only 255 is foreground), a learning period at start during which no mask is
produced, morphological opening (speckle) and closing (holes), and a downsizing to the site's
mask resolution with area averaging (a mask pixel is foreground when at least half of the
pixels it covers are).
"""

from __future__ import annotations

from typing import Literal

import cv2
import numpy as np

from rgbw_service.errors import InputError

Method = Literal["mog2", "knn"]


class ForegroundExtractor:
    """Estimator-style wrapper around an OpenCV background model.

    Parameters
    ----------
    out_size : (width, height) of the published mask, pixels
    method : ``"mog2"`` or ``"knn"``
    learning_frames : frames used only to learn the background at start
    history : frames of history of the background model
    open_px, close_px : sizes of the opening / closing kernels at input resolution (0: none)
    learning_rate : the model's learning rate after the learning period: slow (0.002, about a
        minute at 15 fps), so that a person standing still does not melt into the background;
        −1 is OpenCV's adaptive default
    """

    def __init__(
        self,
        *,
        out_size: tuple[int, int] = (160, 120),
        method: Method = "mog2",
        learning_frames: int = 30,
        history: int = 500,
        open_px: int = 3,
        close_px: int = 7,
        learning_rate: float = 0.002,
    ) -> None:
        self.out_size = out_size
        self.method = method
        self.learning_frames = learning_frames
        self.history = history
        self.open_px = open_px
        self.close_px = close_px
        self.learning_rate = learning_rate
        if method not in ("mog2", "knn"):
            raise InputError(f"method: expected 'mog2' or 'knn', got {method!r}")
        if learning_frames < 0:
            raise InputError(f"learning_frames: expected 0 or more frames, got {learning_frames}")
        if out_size[0] <= 0 or out_size[1] <= 0:
            raise InputError(f"out_size: expected positive (width, height), got {out_size}")
        self.model_: cv2.BackgroundSubtractor
        if method == "mog2":
            self.model_ = cv2.createBackgroundSubtractorMOG2(history=history, detectShadows=True)
        else:
            self.model_ = cv2.createBackgroundSubtractorKNN(history=history, detectShadows=True)
        self.frames_seen_ = 0

    @property
    def learning(self) -> bool:
        """Whether the learning period is still running."""
        return self.frames_seen_ < self.learning_frames

    def apply(self, frame: np.ndarray) -> np.ndarray | None:
        """Update the model with an RGB/BGR frame (h, w, 3) uint8; return the mask or None.

        Returns a bool ndarray of shape (out_height, out_width), or None during learning.
        """
        if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
            raise InputError(
                f"frame: expected a uint8 image of shape (h, w, 3), got {frame.dtype} {frame.shape}"
            )
        learning = self.learning
        rate = 1.0 / max(self.learning_frames, 1) if learning else self.learning_rate
        raw = self.model_.apply(frame, learningRate=rate)
        self.frames_seen_ += 1
        if learning:
            return None
        fg = (raw == 255).astype(np.uint8)  # 127 = shadow: not foreground
        if self.open_px > 1:
            k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (self.open_px, self.open_px))
            fg = cv2.morphologyEx(fg, cv2.MORPH_OPEN, k)
        if self.close_px > 1:
            k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (self.close_px, self.close_px))
            fg = cv2.morphologyEx(fg, cv2.MORPH_CLOSE, k)
        small = cv2.resize(fg.astype(np.float32), self.out_size, interpolation=cv2.INTER_AREA)
        return np.asarray(small >= 0.5)
