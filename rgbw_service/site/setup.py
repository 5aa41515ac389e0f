"""Site set-up: a starter site from a few numbers, a text summary, and a top-view plot.

Used by ``rgbw site init`` and ``rgbw site show`` (``docs/site_tools.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rgbw_service.errors import InputError
from rgbw_service.site.camera import camera_center, feet_in_image, ground_coverage, pinhole_P
from rgbw_service.site.default import DEFAULT_MASK
from rgbw_service.site.grid import GroundGrid
from rgbw_service.site.model import SCHEMA, Site, parse_site


@dataclass(frozen=True)
class CameraSpec:
    """A mounted pinhole camera: where it is, where it looks, and its mask size.

    ``yaw_deg=None`` points it at the centre of the ground area.
    """

    id: str = "cam0"
    x: float = 0.0
    y: float = 0.0
    height: float = 3.0
    yaw_deg: float | None = None
    tilt_deg: float = 35.0
    hfov_deg: float = 90.0
    width: int = DEFAULT_MASK[0]
    height_px: int = DEFAULT_MASK[1]


@dataclass(frozen=True)
class AntennaSpec:
    """An antenna at (x, y, z) metres with the nominal path-loss law of Eq. 2."""

    id: str
    x: float
    y: float
    z: float = 2.5
    rss0: float = -55.0
    beta: float = 3.5


@dataclass(frozen=True)
class SiteSpec:
    """Everything ``rgbw site init`` asks for."""

    site: str
    area: tuple[float, float, float, float]  # x_min, y_min, x_max, y_max
    step: float = 0.1
    camera: CameraSpec = field(default_factory=CameraSpec)
    antennas: tuple[AntennaSpec, ...] = ()
    person_height: float = 1.7
    person_width: float = 0.5


def starter_site(spec: SiteSpec) -> Site:
    """The site of ``spec``, validated by :func:`parse_site`.

    Raises
    ------
    SiteError
        naming the field when a value is impossible (e.g. an extent that is not a whole
        number of steps).
    InputError
        for an impossible camera (field of view, tilt).
    """
    x0, y0, x1, y1 = spec.area
    cam = spec.camera
    yaw = cam.yaw_deg
    if yaw is None:
        cx, cy = (x0 + x1) / 2.0, (y0 + y1) / 2.0
        if math.hypot(cx - cam.x, cy - cam.y) < 1e-9:
            yaw = 0.0
        else:
            yaw = math.degrees(math.atan2(cy - cam.y, cx - cam.x))
    P = pinhole_P(
        x=cam.x, y=cam.y, z=cam.height, yaw_deg=yaw, tilt_deg=cam.tilt_deg,
        hfov_deg=cam.hfov_deg, width=cam.width, height=cam.height_px,
    )  # fmt: skip
    data = {
        "schema": SCHEMA,
        "site": spec.site,
        "ground": {"x_min": x0, "x_max": x1, "y_min": y0, "y_max": y1, "step": spec.step},
        "person": {"height": spec.person_height, "width": spec.person_width},
        "cameras": [{"id": cam.id, "width": cam.width, "height": cam.height_px, "P": P.tolist()}],
        "antennas": [
            {"id": a.id, "x": a.x, "y": a.y, "z": a.z, "rss0": a.rss0, "beta": a.beta}
            for a in spec.antennas
        ],
    }
    return parse_site(data, source="site init")


def share_text(share: float) -> str:
    """A share in [0, 1] as a whole percentage; never "0%" for a camera that sees a little, nor
    "100%" for one that misses a little (``site init`` refuses only a camera that sees none)."""
    text = f"{100 * share:.0f}%"
    if text == "0%" and share > 0.0:
        return "under 1%"
    if text == "100%" and share < 1.0:
        return "over 99%"
    return text


def describe(site: Site) -> str:
    """A few lines about a site: area, grid, cameras (with ground coverage), antennas."""
    g = site.ground
    grid = GroundGrid(g)
    lines = [
        f"site {site.site!r}: ground x [{g.x_min:g}, {g.x_max:g}] × "
        f"y [{g.y_min:g}, {g.y_max:g}] m, "
        f"grid {grid.nx} × {grid.ny} cells of {g.step:g} m",
    ]
    for cam in site.cameras:
        c = np.round(camera_center(cam.matrix), 2) + 0.0  # + 0.0: no "-0.00" for a rounding error
        lines.append(
            f"camera {cam.id}: {cam.width}×{cam.height} px at ({c[0]:.2f}, {c[1]:.2f}, "
            f"{c[2]:.2f}) m, sees {share_text(ground_coverage(cam, g))} of the ground"
        )
    for a in site.antennas:
        lines.append(
            f"antenna {a.id}: ({a.x:g}, {a.y:g}, {a.z:g}) m, RSS0 {a.rss0:g} dBm, β {a.beta:g}"
        )
    if not site.antennas:
        lines.append("no antennas")
    return "\n".join(lines)


def _pyplot() -> Any:
    """matplotlib.pyplot on the Agg backend; InputError when matplotlib is not installed."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise InputError("--plot needs matplotlib: pip install 'rgbw[plot]'") from None
    return plt


def check_plot_path(path: str | Path, *, name: str = "--plot") -> Path:
    """Check, before drawing, that :func:`plot_site` can write ``path``.

    Its directory must exist and its suffix must be a format matplotlib writes (``.png``,
    ``.svg``, ``.pdf``, …). Raises InputError naming ``name`` (the flag) otherwise.
    """
    out = Path(path)
    _pyplot()
    from matplotlib.backend_bases import FigureCanvasBase

    # .pgf is left out: matplotlib writes it only with a LaTeX installation
    formats = sorted(set(FigureCanvasBase.get_supported_filetypes()) - {"pgf"})
    suffix = out.suffix.lower().lstrip(".")
    if suffix not in formats:
        raise InputError(
            f"{name}: expected a file name ending in .png, .svg or .pdf (or another format "
            f"matplotlib writes: {', '.join('.' + f for f in formats)}), got {str(path)!r}"
        )
    if out.is_dir():
        raise InputError(f"{name}: expected a file name, got the directory {str(path)!r}")
    parent = out.parent
    if not parent.is_dir():
        raise InputError(
            f"{name}: the directory {str(parent)!r} does not exist (got {str(path)!r})"
        )
    return out


def plot_site(site: Site, path: str | Path, *, dpi: int = 120) -> Path:
    """Draw the top view (ground, grid, camera footprints, antennas) to an image file.

    The file type follows the suffix (``.png``, ``.svg``, ``.pdf``; :func:`check_plot_path`).
    Needs matplotlib (the ``plot`` extra).
    """
    out = check_plot_path(path)
    plt = _pyplot()
    from matplotlib.patches import Rectangle

    g = site.ground
    grid = GroundGrid(g)
    fig, ax = plt.subplots(figsize=(7, 7))
    try:
        ax.add_patch(Rectangle((g.x_min, g.y_min), g.x_max - g.x_min, g.y_max - g.y_min,
                               fill=False, lw=1.5, color="black", label="ground"))  # fmt: skip
        every = max(1, math.ceil(max(grid.nx, grid.ny) / 40))  # at most ~40 grid lines a side
        for ix in range(0, grid.nx + 1, every):
            x = g.x_min + ix * g.step
            ax.plot([x, x], [g.y_min, g.y_max], color="0.85", lw=0.5, zorder=0)
        for iy in range(0, grid.ny + 1, every):
            y = g.y_min + iy * g.step
            ax.plot([g.x_min, g.x_max], [y, y], color="0.85", lw=0.5, zorder=0)
        xs = [g.x_min, g.x_max, *(a.x for a in site.antennas)]
        ys = [g.y_min, g.y_max, *(a.y for a in site.antennas)]
        centres = [camera_center(cam.matrix) for cam in site.cameras]
        xs += [float(c[0]) for c in centres]
        ys += [float(c[1]) for c in centres]
        pad = 0.05 * max(max(xs) - min(xs), max(ys) - min(ys)) + 0.5
        lo_x, hi_x, lo_y, hi_y = min(xs) - pad, max(xs) + pad, min(ys) - pad, max(ys) + pad
        # the footprint over the whole view (also outside the ground), on a fine lattice
        fx, fy = np.linspace(lo_x, hi_x, 241), np.linspace(lo_y, hi_y, 241)
        FX, FY = np.meshgrid(fx, fy)
        lattice = np.column_stack([FX.ravel(), FY.ravel()])
        inside = grid.contains(grid.points)
        for k, (cam, c) in enumerate(zip(site.cameras, centres, strict=True)):
            color = f"C{k}"
            seen = feet_in_image(cam, lattice).reshape(FX.shape).astype(float)
            ax.contourf(fx, fy, seen, levels=[0.5, 1.5], colors=[color], alpha=0.2)
            share = share_text(float(feet_in_image(cam, grid.points)[inside].mean()))
            ax.plot(c[0], c[1], marker="s", color=color, ms=9,
                    label=f"camera {cam.id} (sees {share} of the ground)")  # fmt: skip
            fwd = cam.matrix[2, :3] / np.linalg.norm(cam.matrix[2, :3])
            if np.hypot(fwd[0], fwd[1]) > 1e-6:
                d = fwd[:2] / np.hypot(fwd[0], fwd[1])
                ax.annotate("", xy=(c[0] + d[0], c[1] + d[1]), xytext=(c[0], c[1]),
                            arrowprops={"arrowstyle": "->", "color": color})  # fmt: skip
        for a in site.antennas:
            ax.plot(a.x, a.y, marker="^", color="crimson", ms=9)
            ax.annotate(a.id, (a.x, a.y), textcoords="offset points", xytext=(5, 5))
        if site.antennas:
            ax.plot([], [], "^", color="crimson", label="antennas")
        ax.set_xlim(lo_x, hi_x)
        ax.set_ylim(lo_y, hi_y)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_title(f"site {site.site}: top view (shaded: where the camera sees the feet)")
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=3, fontsize="small")
        try:
            fig.savefig(out, dpi=dpi, bbox_inches="tight")
        except OSError as exc:
            raise InputError(f"--plot: cannot write {str(out)!r}: {exc.strerror}") from None
    finally:
        plt.close(fig)
    return out
