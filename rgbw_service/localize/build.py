"""Building a site's dictionary once: candidate points, rectangles, ring tables, γ."""

from __future__ import annotations

import numpy as np

from rgbw_service.localize.dictionary import DEFAULT_FILL, Dictionary
from rgbw_service.localize.foreground import build_foreground_atoms
from rgbw_service.localize.rings import RingBounds, RingTables
from rgbw_service.radio.model import NoiseMode, RadioModel
from rgbw_service.site.grid import GroundGrid
from rgbw_service.site.model import Site


class RadioBounds:
    """:class:`RingBounds` from a fitted radio model: ``[B_l(d), B_h(d)]`` (Eq. 5) at r̂ = d.

    A person at ground distance d from antenna j is expected to give a corrected radius near d;
    its clean ring is then the model's bounds at d, widened to ``min_width`` like the radio
    pipeline's rasteriser does.
    """

    def __init__(self, model: RadioModel, *, mode: NoiseMode = "temporal", min_width: float = 0.0):
        self.model, self.mode, self.min_width = model, mode, float(min_width)

    def expected_bounds(self, antenna: str, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        d = np.asarray(d, dtype=float).ravel()
        lo, hi = self.model.bounds(antenna, d, self.mode)
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        narrow = hi - lo < self.min_width
        mid = 0.5 * (lo + hi)
        lo = np.where(narrow, np.maximum(mid - self.min_width / 2, 0.0), lo)
        hi = np.where(narrow, mid + self.min_width / 2, hi)
        return lo, hi


def build_dictionary(
    site: Site,
    bounds: RingBounds | None = None,
    *,
    camera: str | None = None,
    ring_weight: float = 1.0,
    fill: float = DEFAULT_FILL,
    bin_width: float | None = None,
) -> Dictionary:
    """The dictionary of a site's camera; with ring atoms when ``bounds`` is given.

    Parameters
    ----------
    site : the site (ground grid, person model, antennas)
    bounds : the expected rings (``RadioBounds(model)``); None: foreground atoms only
    camera : camera id (default: the site's first)
    ring_weight : see :mod:`.dictionary` (γ²)
    fill : κ, see :mod:`.dictionary`
    bin_width : radial bin of the ring tables (default: half the grid step)
    """
    grid = GroundGrid(site.ground)
    fg = build_foreground_atoms(site.camera(camera), site.person, grid)
    rings = None
    if bounds is not None and site.antennas:
        rings = RingTables(
            grid, site.antenna_xy, site.antenna_ids, fg.xy, bounds, bin_width=bin_width
        )
    return Dictionary(fg, rings, ring_weight=ring_weight, fill=fill)
