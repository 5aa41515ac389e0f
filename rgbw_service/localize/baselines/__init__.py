"""RGB-only baselines of Table 1 on the foreground-only dictionary, and the single-solver RGB-W one.

- :func:`asp` — BPDN by an active-set method ([15]); ours is the nonnegative homotopy
  (LARS-Lasso with positivity), an active-set method that adds or removes one atom per step.
- :func:`o_lasso` — re-weighted ℓ1 ([1]): BPDN solved repeatedly with weights 1/(x + δ).
- :func:`scoop` — greedy set cover ([17]): binary occupancy picked one rectangle at a time.
- :func:`rgbw_asp` — one BPDN over the whole multi-modal dictionary, no cascade.
"""

from rgbw_service.localize.baselines.l1 import asp, o_lasso, rgbw_asp
from rgbw_service.localize.baselines.scoop import scoop

__all__ = ["asp", "o_lasso", "rgbw_asp", "scoop"]
