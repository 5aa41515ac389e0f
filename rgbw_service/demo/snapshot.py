"""A snapshot laid out like the paper's Fig. 6: mask, ring image, top view with people."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rgbw_service.site.camera import camera_center
from rgbw_service.site.model import Site
from rgbw_service.wire.codec import PersonOut


def draw_fig6(
    path: str | Path,
    site: Site,
    *,
    mask: np.ndarray,
    ring_image: np.ndarray | None,
    people: Sequence[PersonOut],
    truth_xy: np.ndarray | None = None,
    title: str = "",
    rgb: np.ndarray | None = None,
) -> Path:
    """Write a PNG with the foreground mask, the frame's ring image and the top view.

    Parameters
    ----------
    mask : bool ndarray of shape (height, width), the foreground F
    ring_image : float ndarray of shape (ny, nx) on the site's ground grid, or None
    people : the located people (position, track, device)
    truth_xy : ndarray of shape (n, 2), the true positions (drawn as grey rings)
    rgb : optional uint8 image of shape (h, w, 3) shown first (the paper's first row)
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    g = site.ground
    extent = (g.x_min, g.x_max, g.y_min, g.y_max)
    panels = 3 + (rgb is not None)
    fig, axes = plt.subplots(1, panels, figsize=(4.2 * panels, 4.4))
    k = 0
    if rgb is not None:
        axes[k].imshow(rgb)
        axes[k].set_title("RGB")
        axes[k].axis("off")
        k += 1
    axes[k].imshow(mask, cmap="gray", interpolation="nearest")
    axes[k].set_title("foreground silhouettes F")
    axes[k].axis("off")
    k += 1
    ax = axes[k]
    if ring_image is not None:
        ax.imshow(ring_image, origin="lower", extent=extent, cmap="gray", interpolation="nearest")
    ax.set_title("ring image W (top view)")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    k += 1
    ax = axes[k]
    ax.set_xlim(g.x_min - 1.2, g.x_max + 0.5)
    ax.set_ylim(g.y_min - 1.2, g.y_max + 0.5)
    ax.set_aspect("equal")
    ax.add_patch(
        Rectangle((g.x_min, g.y_min), g.x_max - g.x_min, g.y_max - g.y_min, fill=False, lw=1)
    )
    for a in site.antennas:
        ax.plot(a.x, a.y, "k^", ms=8)
        ax.annotate(a.id, (a.x, a.y), textcoords="offset points", xytext=(4, 4), fontsize=8)
    for cam in site.cameras:
        c = camera_center(cam.matrix)
        ax.plot(c[0], c[1], "ks", ms=7)
        ax.annotate(cam.id, (c[0], c[1]), textcoords="offset points", xytext=(4, -10), fontsize=8)
    if truth_xy is not None and len(truth_xy):
        ax.scatter(truth_xy[:, 0], truth_xy[:, 1], s=160, facecolors="none", edgecolors="0.6")
    cmap = plt.get_cmap("tab20")
    for p in people:
        colour = cmap((p.track or 0) % 20) if p.track is not None else "tab:red"
        ax.plot(p.x, p.y, "o", color=colour, ms=6)
        label = "" if p.track is None else f"#{p.track}"
        if p.device:
            label += f" {p.device[-5:]}"
        if label:
            ax.annotate(
                label.strip(), (p.x, p.y), textcoords="offset points", xytext=(4, 3), fontsize=7
            )
    ax.set_title("RGB-W localization (top view)")
    ax.set_xlabel("x (m)")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out
