"""Recording format ``rgbw.recording/1``: a directory of site.json, stream.msgpack, truth.csv."""

from rgbw_service.recording.reader import Recording, TruthFrame, TruthRow, open_recording
from rgbw_service.recording.writer import RecordingWriter

__all__ = ["Recording", "RecordingWriter", "TruthFrame", "TruthRow", "open_recording"]
