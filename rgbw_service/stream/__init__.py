"""Streaming layer: synchronising foreground frames with the RSS of their window."""

from rgbw_service.stream.frames import DEFAULT_WINDOW_MS, FrameBundle, bundle_frames

__all__ = ["DEFAULT_WINDOW_MS", "FrameBundle", "bundle_frames"]
