"""The text form of ``rgbw experiment table3`` (its ``--json`` is the dict printed here)."""

from __future__ import annotations

import math
from typing import Any

PAPER_TABLE3 = {2: (61.7, 64.0), 4: (52.0, 57.2), 6: (45.6, 53.4), 8: (36.1, 45.3),
                10: (27.3, 30.2), 12: (21.0, 28.6)}  # fmt: skip
"""Paper Table 3: people → (greedy %, "our model" %)."""


def print_table3(out: dict[str, Any]) -> None:
    """Print the table of :func:`.tracking.run_table3`'s result ``out``, beside the paper."""
    note = f" ({out['detector_note']})" if out["detector_note"] else ""
    print(f"Table 3 — detector {out['detector']}{note}, {out['preset']}, seeds {out['seeds']}")
    if out["overrides"]:
        print(f"temporal parameters overridden: {', '.join(out['overrides'])}")
    if out["crowd_overrides"]:
        crowd = ", ".join(f"{k}={v:g}" for k, v in sorted(out["crowd_overrides"].items()))
        print(f"crowd model overridden: {crowd}")
    if out["outsiders"]:
        print(
            f"{out['outsiders']} phones outside the area; their anchors put on a person "
            "(greedy / hungarian / temporal):"
        )
        for r in out["rows"]:
            share = " / ".join(
                f"{100 * r[f'{m}_uncarried_on_person']:.1f}%"
                for m in ("greedy", "hungarian", "temporal")
            )
            print(f"  {r['people']} people: {share}")
    extra = " | perfect association≥10s (diagnostic)" if out["perfect_association"] else ""
    print("people | paper greedy | paper model | greedy | hungarian | temporal | temporal≥10s "
          "| tracked | MOTA  | IDF1  | same track s | conf (ECE) | assigned: conf (ECE) "
          "| spacing m | speed m/s"
          + extra)  # fmt: skip
    for r in out["rows"]:
        pg, pm = PAPER_TABLE3.get(r["people"], (math.nan, math.nan))
        print(
            f"{r['people']:6d} | {pg:11.1f}% | {pm:10.1f}% | {100 * r['greedy_accuracy']:5.1f}% "
            f"| {100 * r['hungarian_accuracy']:8.1f}% | {100 * r['temporal_accuracy']:7.1f}% "
            f"| {100 * r['temporal_accuracy_after_10s']:11.1f}% "
            f"| {100 * r['temporal_carrier_tracked']:6.1f}% | {r['mota']:.3f} "
            f"| {r['idf1']:.3f} | {r['same_track_s']:4.1f} ({r['same_track_weighted_s']:.1f}) "
            f"| {r['temporal_mean_confidence_after_10s']:.2f} "
            f"({r['temporal_calibration_error_after_10s']:.2f}) "
            f"| {r['temporal_mean_confidence_assigned_after_10s']:.2f} "
            f"({r['temporal_calibration_error_assigned_after_10s']:.2f}) "
            f"| {r['crowd']['spacing_median']:.2f} ({r['crowd']['spacing_p10']:.2f}–"
            f"{r['crowd']['spacing_p90']:.2f}) | {r['crowd']['moving_speed_median']:.2f}"
            + (
                f" | {100 * r['perfect_association_after_10s']:.1f}%"
                if "perfect_association_after_10s" in r
                else ""
            )
        )
    print(
        "device within 1 m of its carrier after 10 s, the carrier in view (greedy / hungarian "
        "/ temporal; the device's W-only position, no camera):"
    )
    for r in out["rows"]:
        share = " / ".join(
            f"{100 * r[f'{m}_within_1m_after_10s']:.1f}%"
            for m in ("greedy", "hungarian", "temporal")
        )
        print(
            f"  {r['people']} people: {share}; W-only {100 * r['w_only_within_1m_after_10s']:.1f}%"
        )
