"""RGB-W localization (§4): the multi-modal dictionary, Algorithm 1 and the sparse baselines.

Pure numerical core, no I/O. Build a site's dictionary once (:func:`build_dictionary`), turn
each frame into an :class:`Observation` (Eq. 7), run :func:`cascade` (or a baseline) and
extract detections (:func:`extract_detections`); :class:`SparseLocalizer` does all of it for a
stream of frames. See ``docs/localization.md``.
"""

from rgbw_service.localize.build import RadioBounds, build_dictionary
from rgbw_service.localize.cascade import CascadeLocalizer, CascadeResult, cascade
from rgbw_service.localize.detect import extract_detections
from rgbw_service.localize.dictionary import DEFAULT_FILL, FOREGROUND_ONLY, Dictionary
from rgbw_service.localize.localizer import METHODS, Params, SparseLocalizer
from rgbw_service.localize.observation import Observation, make_observation

__all__ = [
    "DEFAULT_FILL",
    "FOREGROUND_ONLY",
    "METHODS",
    "CascadeLocalizer",
    "CascadeResult",
    "Dictionary",
    "Observation",
    "Params",
    "RadioBounds",
    "SparseLocalizer",
    "build_dictionary",
    "cascade",
    "extract_detections",
    "make_observation",
]
