"""How fine a grid the sparse localizers keep up with (docs/site.md, "Grid size and speed").

The sparse RGB-W localizers (``cascade``, ``rgbw-complete``, ``o-lasso``, …) have one candidate
point per grid cell the camera sees, and their cost per frame grows faster than the number of
those cells. Measured (cascade, 12 people, 40 × 30 m hall, one 160 × 120 camera, 55 frames,
median / 90th percentile CPU per frame; docs/site.md): 19 200 cells 14 / 21 ms, 30 000 cells
18 / 23 ms, 76 800 cells 97 / 134 ms, 120 000 cells 201 / 323 ms (a 24 × 20 m hall, 48 000
cells: 82 / 138 ms), against 10 / 13 ms for the default site's 6 400. At 15 frames/s a frame
has 67 ms. ``ring-only`` reads no dictionary: 7 ms at 120 000 cells.
"""

from __future__ import annotations

from pydantic import ValidationError

from rgbw_service.errors import InputError
from rgbw_service.site.camera import ground_coverage
from rgbw_service.site.model import Ground, Site

REALTIME_CELLS = 30_000
"""Above this many cells seen by one camera, the sparse localizers fall behind 15 frames/s."""

STEPS = (0.1, 0.125, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.75, 1.0, 1.5, 2.0)
"""Grid steps, metres, :func:`coarser_step` chooses from (those that grid the area)."""


def _restepped(ground: Ground, step: float) -> Ground | None:
    """``ground`` on a grid of ``step``, or None where ``step`` does not grid the area
    (``Ground``'s own check: a whole number of steps along each side)."""
    try:
        return Ground.model_validate({**ground.model_dump(), "step": step})
    except ValidationError:
        return None


def cells(ground: Ground, step: float | None = None) -> int:
    """Number of grid cells of ``ground`` at ``step`` (default: its own; it must grid it)."""
    g = ground if step is None else _restepped(ground, step)
    if g is None:
        raise InputError(f"step: {step:g} m does not grid the area")
    return g.nx * g.ny


def grids(ground: Ground, step: float) -> bool:
    """Whether ``step`` divides both sides of the area (as ``Ground`` requires)."""
    return _restepped(ground, step) is not None


def seen_cells(site: Site) -> dict[str, int]:
    """Per camera id, the number of grid cells whose centre it sees (its candidate points)."""
    n = cells(site.ground)
    return {cam.id: round(n * ground_coverage(cam, site.ground)) for cam in site.cameras}


def coarser_step(ground: Ground, share: float, limit: int = REALTIME_CELLS) -> float | None:
    """The finest step of :data:`STEPS` coarser than the ground's that grids the area and leaves
    at most ``limit`` cells seen, at the share ``share`` of the cells seen; None if none does."""
    for step in STEPS:
        if step > ground.step and grids(ground, step) and cells(ground, step) * share <= limit:
            return step
    return None


def _n(n: int) -> str:
    return f"{n:,}".replace(",", " ")  # 19 200, as the docs write it


def grid_warning(site: Site) -> str | None:
    """A warning when a camera sees more than :data:`REALTIME_CELLS` cells, else None."""
    seen = seen_cells(site)
    if not seen:
        return None
    camera, most = max(seen.items(), key=lambda kv: kv[1])
    if most <= REALTIME_CELLS:
        return None
    total = cells(site.ground)
    share = most / total
    step = coarser_step(site.ground, share)
    advice = (
        f"a grid step of {step:g} m ({_n(round(cells(site.ground, step) * share))} cells seen) "
        "keeps them real-time"
        if step is not None
        else "a coarser grid step or a smaller area keeps them real-time"
    )
    return (
        f"grid: camera {camera} sees {_n(most)} of the {_n(total)} cells of "
        f"{site.ground.step:g} m; above {_n(REALTIME_CELLS)} the sparse localizers (cascade, "
        "rgbw-complete, …) fall behind 15 frames/s (48 000 cells: 82 ms per frame, 120 000: "
        f'0.2 s); {advice}; ring-only is not affected (docs/site.md, "Grid size and speed")'
    )


__all__ = [
    "REALTIME_CELLS",
    "STEPS",
    "cells",
    "coarser_step",
    "grid_warning",
    "grids",
    "seen_cells",
]
