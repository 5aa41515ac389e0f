"""The ground grid: the discretised ground plane on which occupancy x and ring images live.

Cell (ix, iy) has its centre at ``(x_min + (ix + ½)·step, y_min + (iy + ½)·step)``; flat index
``k = iy · nx + ix`` (row-major with y as rows), so an image of the ground has shape (ny, nx)
and ``image.ravel()[k]`` is the value at cell k.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rgbw_service.site.model import Ground


@dataclass(frozen=True)
class GroundGrid:
    """Index arithmetic of a :class:`Ground` area."""

    ground: Ground
    _points: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        g = self.ground
        xs = g.x_min + (np.arange(self.nx) + 0.5) * g.step
        ys = g.y_min + (np.arange(self.ny) + 0.5) * g.step
        X, Y = np.meshgrid(xs, ys)  # shape (ny, nx)
        pts = np.column_stack([X.ravel(), Y.ravel()])
        pts.setflags(write=False)
        object.__setattr__(self, "_points", pts)

    @property
    def nx(self) -> int:
        return self.ground.nx

    @property
    def ny(self) -> int:
        return self.ground.ny

    @property
    def size(self) -> int:
        """Number of grid points m = nx · ny."""
        return self.nx * self.ny

    @property
    def shape(self) -> tuple[int, int]:
        """Shape (ny, nx) of a ground image."""
        return self.ny, self.nx

    @property
    def step(self) -> float:
        return self.ground.step

    @property
    def points(self) -> np.ndarray:
        """Cell centres, read-only ndarray of shape (m, 2), in flat-index order."""
        return self._points

    @property
    def xs(self) -> np.ndarray:
        """Cell-centre x coordinates, shape (nx,)."""
        return self.ground.x_min + (np.arange(self.nx) + 0.5) * self.step

    @property
    def ys(self) -> np.ndarray:
        """Cell-centre y coordinates, shape (ny,)."""
        return self.ground.y_min + (np.arange(self.ny) + 0.5) * self.step

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """Whether points of shape (n, 2) lie inside the ground area; bool of shape (n,)."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        g = self.ground
        return np.asarray(
            (xy[:, 0] >= g.x_min)
            & (xy[:, 0] < g.x_max)
            & (xy[:, 1] >= g.y_min)
            & (xy[:, 1] < g.y_max)
        )

    def index_of(self, xy: np.ndarray) -> np.ndarray:
        """Flat index of the cell holding each point (shape (n, 2)); −1 outside the area."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        g = self.ground
        ix = np.floor((xy[:, 0] - g.x_min) / g.step).astype(np.int64)
        iy = np.floor((xy[:, 1] - g.y_min) / g.step).astype(np.int64)
        inside = (ix >= 0) & (ix < self.nx) & (iy >= 0) & (iy < self.ny)
        return np.where(inside, iy * self.nx + ix, -1)

    def xy_of(self, index: np.ndarray) -> np.ndarray:
        """Cell centres of flat indices (shape (n,)); returns shape (n, 2)."""
        idx = np.asarray(index, dtype=np.int64).reshape(-1)
        return self._points[idx]
