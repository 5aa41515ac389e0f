"""Site model (``rgbw.site/1``), camera geometry and the ground grid."""

from rgbw_service.site.camera import (
    camera_center,
    feet_in_image,
    ground_coverage,
    person_rect,
    person_rects,
    pinhole_P,
    project,
)
from rgbw_service.site.grid import GroundGrid
from rgbw_service.site.model import (
    SCHEMA,
    Antenna,
    Camera,
    Ground,
    Person,
    Site,
    load_site,
    parse_site,
)

__all__ = [
    "SCHEMA",
    "Antenna",
    "Camera",
    "Ground",
    "GroundGrid",
    "Person",
    "Site",
    "camera_center",
    "feet_in_image",
    "ground_coverage",
    "load_site",
    "parse_site",
    "person_rect",
    "person_rects",
    "pinhole_P",
    "project",
]
