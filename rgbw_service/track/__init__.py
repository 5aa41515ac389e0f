"""Online tracking on ground-plane detections and device identity (paper §5, and beyond).

The tracker (:class:`Tracker`) is a loop over small roles (:mod:`.base`); it cuts tracks into
tracklets at sensitive moments (:mod:`.tracklets`). :mod:`.identity` assigns devices to
tracks: the paper's per-anchor matching and our temporal model. :mod:`.pipeline` runs the
whole identity pipeline online or on a recording; :mod:`.output` gives per-person records.
Scoring on recordings: :mod:`.evaluate` (runs), :mod:`.detectors` (which detections, and the
parameters for them), :mod:`.summaries` (the metrics of a run), :mod:`.metrics` (MOTA, IDF1).
"""

from rgbw_service.track.output import PersonRecord
from rgbw_service.track.tracker import Tracker, TrackState

__all__ = ["PersonRecord", "TrackState", "Tracker"]
