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
from rgbw_service.site.camera import same_aspect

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

    def check_frame(self, frame: np.ndarray) -> np.ndarray:
        """The frame as a BGR uint8 image of shape (h, w, 3), or InputError saying why not.

        Grayscale (h, w) or (h, w, 1) and BGRA (h, w, 4) frames are converted. A frame whose
        aspect ratio is not the mask's (``out_size``, up to a pixel of rounding) is refused:
        resized, its mask would not line up with the camera's ``P``.
        """
        channels = frame.shape[2] if frame.ndim == 3 else 1
        if (
            frame.dtype != np.uint8
            or frame.ndim not in (2, 3)
            or channels not in (1, 3, 4)
            or 0 in frame.shape[:2]
        ):
            raise InputError(
                f"frame: expected a uint8 image of shape (h, w, 3), (h, w, 4) or (h, w), "
                f"got {frame.dtype} {frame.shape}"
            )
        h, w = frame.shape[:2]
        out_w, out_h = self.out_size
        if not same_aspect((w, h), (out_w, out_h)):
            raise InputError(
                f"frame: {w}×{h} pixels (aspect {w / h:.2f}) cannot give the site's "
                f"{out_w}×{out_h} mask (aspect {out_w / out_h:.2f}) without distorting it"
            )
        if frame.ndim == 2 or frame.shape[2] == 1:
            return cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
        if frame.shape[2] == 4:
            return cv2.cvtColor(frame, cv2.COLOR_BGRA2BGR)
        return frame

    def apply(self, frame: np.ndarray) -> np.ndarray | None:
        """Update the model with a frame; return the mask or None.

        ``frame`` is a uint8 BGR (h, w, 3), BGRA (h, w, 4) or grayscale (h, w) image of the
        mask's aspect ratio (see :meth:`check_frame`). Returns a bool ndarray of shape
        (out_height, out_width), or None during learning.
        """
        frame = self.check_frame(frame)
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
