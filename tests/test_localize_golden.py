"""Golden test: the localizers on the shipped scene stay above measured recall/precision floors.

Scene and model: ``tests/data/make_golden.py``. Measured (every 3rd frame scored): see the
FLOORS comments; floors sit a few points below so that only a regression fails.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

import pytest

from rgbw_service.experiments.localization import score
from rgbw_service.methods.registry import build
from rgbw_service.recording.reader import Recording

DATA = Path(__file__).parent / "data" / "golden_scene"

FLOORS = {
    # method: (recall floor, precision floor); measured with κ = 0.53 and the camera-facing
    # person rectangles: 87/150 TP, 104 detections (R 0.580, P 0.837) for the cascade and
    # 56/150, 57 (R 0.373, P 0.982) for asp. (cascade-device: 74/150, 94, R 0.493, P 0.787,
    # not guarded here.) o-lasso 67/150, 68 (R 0.447, P 0.985). rgbw-complete (RGB first,
    # then the remaining devices at their W-only positions): 122/150, 141 (R 0.813, P 0.865).
    # cascade-detected (step 2 on the detected step-1 mass): 89/150, 106 (R 0.593, P 0.840).
    "cascade": (0.54, 0.80),
    "cascade-detected": (0.55, 0.80),
    "asp": (0.34, 0.95),
    "o-lasso": (0.42, 0.95),
    "rgbw-complete": (0.77, 0.82),
}
RGB_ONLY = ("o-lasso", "asp")
RECALL_MARGIN = 0.24
"""The paper's recall margin of RGB-W over the best RGB-only method (Table 1: +24 points)."""


@cache
def _measure(method: str) -> tuple[float, float]:
    rec = Recording(DATA / "recording")
    loc = build(method, rec.site, DATA / "model.json")
    tp, nd, nt, _ = score(rec, loc, 3)
    return tp / nt, tp / max(nd, 1)


@pytest.mark.slow
@pytest.mark.parametrize("method", sorted(FLOORS))
def test_golden_scene_floors(method: str) -> None:
    recall, precision = _measure(method)
    r_floor, p_floor = FLOORS[method]
    assert recall >= r_floor, f"{method}: recall {recall:.3f} < floor {r_floor}"
    assert precision >= p_floor, f"{method}: precision {precision:.3f} < floor {p_floor}"


@pytest.mark.slow
def test_rgbw_complete_keeps_the_paper_recall_margin() -> None:
    best = max(_measure(m)[0] for m in RGB_ONLY)
    ours = _measure("rgbw-complete")[0]
    assert ours - best >= RECALL_MARGIN, f"recall {ours:.3f} vs best RGB-only {best:.3f}"
