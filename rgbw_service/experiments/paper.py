"""The paper's published figures that the localization experiments print beside ours (Alahi et
al., ICCV 2015, Tables 1 and 2)."""

from __future__ import annotations

PAPER_TABLE1: dict[str, tuple[float, float]] = {
    "o-lasso": (45.6, 60.1),
    "scoop": (43.4, 43.2),
    "asp": (43.4, 39.2),
    "trilateration": (27.2, 6.1),
    "fingerprinting": (27.0, 9.2),
    "ring-only": (40.5, 61.7),
    "rgbw-asp": (43.4, 26.6),
    "cascade": (69.5, 72.7),
}
"""Table 1 of the paper: method → (recall %, precision %). ``cascade`` is Algorithm 1 on the
summed ring image, as in the paper. ``cascade-device`` (one ring block per device) and
``rgbw-complete`` (RGB first, then one unit per unresolved device) are beyond the paper and
have no paper figure ("—" in the table, null in ``--json``); compare them with the cascade's."""
PAPER_TABLE2: dict[float, tuple[float, float]] = {
    1.0: (82.0, 98.1),
    0.8: (78.0, 98.0),
    0.6: (77.0, 99.0),
    0.4: (75.0, 98.6),
    0.2: (71.0, 94.5),
    0.0: (74.0, 96.0),
}
