"""Ring images and centres of mass of many devices at once (paper Eq. 5, footnote 1).

:func:`device_images` draws every device's rings in one pass per antenna and
:func:`centers_of_mass` finds the weighted centres of their intersections in one pass over the
images; both give the bits of drawing and locating device by device
(:class:`~rgbw_service.radio.rings.RingRasterizer`,
:func:`~rgbw_service.radio.rings.center_of_mass_spread`).
"""

from __future__ import annotations

import numpy as np

from rgbw_service.errors import InputError
from rgbw_service.radio.rings import RingRasterizer
from rgbw_service.site.grid import GroundGrid


def device_images(
    rasterizer: RingRasterizer,
    axy: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    *,
    fitted: bool,
) -> np.ndarray:
    """Ring images of devices with bounds (n_devices, α) (NaN: no ring) around the antennas
    at ``axy`` (α, 2), as :meth:`RingRasterizer.device_image` draws them: uint8 ndarray
    (n_devices, ny, nx). ``fitted``: the bounds come from a fitted model (not fixed-width)."""
    D = lo.shape[0]
    out = np.zeros((D, *rasterizer.grid.shape), dtype=np.uint8)
    w = rasterizer.min_width
    # The distance maps are float32. The fitted bounds are compared at float32 (they reach
    # the rasterizer as Python floats), the fixed-width ones at float64 (numpy scalars).
    cmp = np.float32 if fitted else np.float64
    for j in range(len(axy)):
        ok = np.flatnonzero(np.isfinite(lo[:, j]))
        if not ok.size:
            continue
        a, b = lo[ok, j], hi[ok, j]
        # rings narrower than the grid step are widened about their middle
        mid = 0.5 * (a + b)
        narrow = b - a < w
        a = np.where(narrow, np.maximum(mid - w / 2, 0.0), a).astype(cmp)
        b = np.where(narrow, mid + w / 2, b).astype(cmp)
        d = rasterizer.distance_map(float(axy[j, 0]), float(axy[j, 1]))
        out[ok] += (d >= a[:, None, None]) & (d <= b[:, None, None])
    out.setflags(write=False)
    return out


def centers_of_mass(
    grid: GroundGrid, images: np.ndarray, levels: int
) -> list[tuple[tuple[float, float], float] | None]:
    """:func:`~rgbw_service.radio.rings.center_of_mass_spread` of every image of ``images``
    (uint8 ndarray of shape (n, ny, nx)), with the same bits.

    The intersection cells of all images are found in one pass, in each image's row-major
    order (the order of ``np.nonzero``). The weights are whole numbers, so their sums are exact
    in any order (one ``bincount``); the three dot products of an image are the same ``np.dot``
    calls on the same values as image by image, and the rest is elementwise."""
    n = images.shape[0]
    if n == 0:
        return []
    if levels < 1:
        raise InputError(f"levels: expected ≥ 1, got {levels}")
    ny, nx = grid.shape
    cells = ny * nx
    k = images.reshape(n, cells).max(axis=1)
    # cells covered by at least max(2, k − levels + 1) rings: none when k < 2
    floor = np.maximum(k.astype(np.int64) - levels + 1, 2).astype(images.dtype)
    idx = np.flatnonzero(images >= floor[:, None, None])
    ends = np.searchsorted(idx, cells * np.arange(1, n + 1)).tolist()
    cell = idx % cells
    # footnote 1: weights = number of overlapping rings at each cell
    w = images.reshape(-1)[idx].astype(float)
    px, py = np.tile(grid.xs, ny)[cell], np.repeat(grid.ys, nx)[cell]
    sw = np.bincount(idx // cells, weights=w, minlength=n).tolist()
    spans: list[tuple[int, int, int]] = []  # image, first cell, end
    xy: list[tuple[float, float]] = []
    start = 0
    for i, end in enumerate(ends):
        if end > start:
            wi = w[start:end]
            x = float(np.dot(px[start:end], wi) / sw[i])
            y = float(np.dot(py[start:end], wi) / sw[i])
            spans.append((i, start, end))
            xy.append((x, y))
        start = end
    out: list[tuple[tuple[float, float], float] | None] = [None] * n
    if not spans:
        return out
    counts = [e - b for _, b, e in spans]
    cx = np.repeat([p[0] for p in xy], counts)
    cy = np.repeat([p[1] for p in xy], counts)
    d2 = (px - cx) ** 2 + (py - cy) ** 2
    for (i, b, e), p in zip(spans, xy, strict=True):
        out[i] = (p, float(np.sqrt(np.dot(d2[b:e], w[b:e]) / sw[i])))
    return out
