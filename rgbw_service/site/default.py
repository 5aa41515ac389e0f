"""The embedded default site: an 8 × 8 m lab, one mounted camera, four antennas at the corners.

Used by ``make demo``, the simulator's presets and the benchmarks, so that nothing needs a site
file to get started. ``rgbw site init`` writes files of the same shape.
"""

from __future__ import annotations

from rgbw_service.site.camera import pinhole_P
from rgbw_service.site.model import Antenna, Camera, Ground, Person, Site

DEFAULT_MASK = (160, 120)


def default_site(
    *, site: str = "lab", antennas: int = 4, step: float = 0.1, size: float = 8.0
) -> Site:
    """The default site.

    Parameters
    ----------
    site : site id (a key-expression chunk)
    antennas : how many of the four corner antennas to list (1–4)
    step : ground grid step, metres
    size : side of the square ground area, metres

    The camera is mounted 3 m high just outside the corner (0, 0), looking along the diagonal
    42° below the horizon with a 90° horizontal field of view: an oblique view under which
    people occlude each other heavily, as in the paper's data (§6.1).
    """
    if not 1 <= antennas <= 4:
        raise ValueError(f"antennas: expected 1 to 4, got {antennas}")
    w, h = DEFAULT_MASK
    P = pinhole_P(
        x=-1.0, y=-1.0, z=3.0, yaw_deg=45.0, tilt_deg=42.0, hfov_deg=90.0, width=w, height=h
    )
    corners = [(0.0, 0.0), (size, 0.0), (size, size), (0.0, size)]
    return Site.model_validate(
        {
            "schema": "rgbw.site/1",
            "site": site,
            "ground": Ground(x_min=0.0, x_max=size, y_min=0.0, y_max=size, step=step),
            "person": Person(height=1.7, width=0.5),
            "cameras": [Camera(id="cam0", width=w, height=h, P=P.tolist())],
            "antennas": [
                Antenna(id=f"A{i + 1}", x=x, y=y, z=2.5, rss0=-55.0, beta=3.5)
                for i, (x, y) in enumerate(corners[:antennas])
            ],
        }
    )
