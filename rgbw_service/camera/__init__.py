"""The camera agent (edge): capture, background subtraction, publication of masks."""

from rgbw_service.camera.agent import CameraAgent
from rgbw_service.camera.source import NewestFrameReader, OpenCVSource, RateLimiter, open_source
from rgbw_service.camera.subtract import ForegroundExtractor

__all__ = [
    "CameraAgent",
    "ForegroundExtractor",
    "NewestFrameReader",
    "OpenCVSource",
    "RateLimiter",
    "open_source",
]
