"""The site model, schema ``rgbw.site/1`` (documented in ``docs/site.md``).

A site is the ground area people are located on, the person model of the dictionary, the
cameras (each a 3×4 projection matrix at the resolution of its published mask) and the
antennas (position and the nominal path-loss parameters of Eq. 2). All lengths are metres,
RSS values dBm, the world frame has x, y on the ground and z up.

Everything is validated at load time: unknown fields, wrong types and impossible values are
rejected with the field's path and the reason (:class:`rgbw_service.errors.SiteError`).
"""

from __future__ import annotations

import codecs
import json
from pathlib import Path
from typing import Annotated, Any, Literal, TypeVar

import numpy as np
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    Strict,
    ValidationError,
    field_validator,
    model_validator,
)

from rgbw_service.errors import SiteError, format_validation_error
from rgbw_service.wire.keys import is_chunk

SCHEMA = "rgbw.site/1"

# A chunk of a Zenoh key expression: no '/', no wildcards or reserved characters, not empty,
# and not starting with '@' (which '**' does not match).
KEY_CHUNK_RULE = (
    "a non-empty key-expression chunk of letters, digits and '_.:-' "
    "(not starting with '.', ':' or '-')"
)
"""What :func:`is_key_chunk` accepts, in words (for error messages)."""


def is_key_chunk(value: str) -> bool:
    """Whether ``value`` can be a site, camera or antenna id (one key-expression chunk,
    :func:`rgbw_service.wire.keys.is_chunk`: "cam0\\n" is not one)."""
    return is_chunk(value)


def _key_chunk(value: str) -> str:
    if not is_key_chunk(value):
        # the offending value is shown by format_validation_error's "(got …)"
        raise ValueError(f"must be {KEY_CHUNK_RULE}")
    return value


# Strict scalars: a site file's numbers must be JSON numbers (an integer is fine where a float is
# expected, as JSON writers emit 2 for 2.0, and 160.0 is a whole number of pixels), never strings
# or booleans; pydantic's lax mode would turn "1.5" into 1.5 and true into 1. Containers stay lax
# so that JSON arrays fill tuples.
StrictFloat = Annotated[float, Strict()]


def _whole_number(value: object) -> object:
    # JSON has one number type and JSON Schema counts 160.0 as an integer: accept it, but not
    # strings, booleans or fractions
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value


StrictInt = Annotated[int, Strict(), BeforeValidator(_whole_number)]
KeyChunk = Annotated[str, Strict(), AfterValidator(_key_chunk)]
"""An identifier that is used as one chunk of a Zenoh key expression."""


def _some_cameras(cameras: tuple[Camera, ...]) -> tuple[Camera, ...]:
    # an AfterValidator rather than Field(min_length=1): it runs only when every camera is
    # valid, so a bad camera is not followed by a spurious "at least 1 item" error
    if not cameras:
        raise ValueError("at least one camera is needed")
    return _unique_ids(cameras)


class _Frozen(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Ground(_Frozen):
    """The rectangular ground area and its discretisation into grid cells of side ``step``."""

    x_min: StrictFloat
    x_max: StrictFloat
    y_min: StrictFloat
    y_max: StrictFloat
    step: StrictFloat = Field(gt=0.0, le=5.0, description="grid cell side, metres")

    @model_validator(mode="after")
    def _check_extent(self) -> Ground:
        for lo, hi, axis in ((self.x_min, self.x_max, "x"), (self.y_min, self.y_max, "y")):
            if not hi > lo:
                raise ValueError(f"{axis}_max ({hi}) must be greater than {axis}_min ({lo})")
            cells = (hi - lo) / self.step
            if abs(cells - round(cells)) > 1e-6 * max(1.0, cells):
                raise ValueError(
                    f"the {axis} extent {hi - lo:g} m is not a whole number of steps of "
                    f"{self.step:g} m"
                )
        if self.nx * self.ny > 4_000_000:
            raise ValueError(f"the grid has {self.nx * self.ny} points; at most 4000000")
        return self

    @property
    def nx(self) -> int:
        """Number of grid columns (along x)."""
        return round((self.x_max - self.x_min) / self.step)

    @property
    def ny(self) -> int:
        """Number of grid rows (along y)."""
        return round((self.y_max - self.y_min) / self.step)


class Person(_Frozen):
    """The person model of the dictionary (§4.2): a standing box of this height and width."""

    height: StrictFloat = Field(gt=0.5, le=2.5, description="metres")
    width: StrictFloat = Field(gt=0.1, le=1.5, description="metres")


class Camera(_Frozen):
    """A camera, described at the resolution of the foreground mask it publishes."""

    id: KeyChunk
    width: StrictInt = Field(gt=0, le=4096, description="mask width, pixels")
    height: StrictInt = Field(gt=0, le=4096, description="mask height, pixels")
    P: tuple[
        tuple[StrictFloat, StrictFloat, StrictFloat, StrictFloat],
        tuple[StrictFloat, StrictFloat, StrictFloat, StrictFloat],
        tuple[StrictFloat, StrictFloat, StrictFloat, StrictFloat],
    ] = Field(description="3×4 projection matrix, world (x, y, z, 1) to pixel (u, v, 1)")

    @field_validator("P")
    @classmethod
    def _check_rank(
        cls, P: tuple[tuple[float, ...], ...]
    ) -> tuple[tuple[float, float, float, float], ...]:
        M = np.asarray(P, dtype=float)
        if np.linalg.matrix_rank(M[:, :3], tol=1e-9 * max(1.0, float(np.abs(M).max()))) < 3:
            raise ValueError("the left 3×3 block of P must have rank 3 (a real camera)")
        return P  # type: ignore[return-value]

    @property
    def matrix(self) -> np.ndarray:
        """``P`` as an ndarray of shape (3, 4)."""
        return np.asarray(self.P, dtype=float)


class Antenna(_Frozen):
    """An antenna (a beacon or a gateway radio) and its nominal path-loss law (Eq. 2)."""

    id: KeyChunk
    x: StrictFloat
    y: StrictFloat
    z: StrictFloat = Field(ge=0.0, le=50.0, description="height above the ground, metres")
    rss0: StrictFloat = Field(ge=-120.0, le=0.0, description="RSS at r0 = 1 m, dBm")
    beta: StrictFloat = Field(gt=1.0, le=6.0, description="path-loss exponent")


_Listed = TypeVar("_Listed", Camera, Antenna)


def _unique_ids(items: tuple[_Listed, ...]) -> tuple[_Listed, ...]:
    # a field's AfterValidator, so that the error names the list (``antennas``), not the root
    first: dict[str, int] = {}
    for n, item in enumerate(items):
        if item.id in first:
            raise ValueError(f"the id {item.id!r} is listed twice (items {first[item.id]} and {n})")
        first[item.id] = n
    return items


class Site(_Frozen):
    """A whole site file, schema ``rgbw.site/1``."""

    schema_: Literal["rgbw.site/1"] = Field(alias="schema")
    site: KeyChunk
    ground: Ground
    person: Person
    cameras: Annotated[tuple[Camera, ...], AfterValidator(_some_cameras)]
    antennas: Annotated[tuple[Antenna, ...], AfterValidator(_unique_ids)] = Field(default=())

    model_config = ConfigDict(
        extra="forbid", frozen=True, allow_inf_nan=False, populate_by_name=True
    )

    # -- convenience -------------------------------------------------------------------------
    def camera(self, camera_id: str | None = None) -> Camera:
        """The camera with this id (the first one when ``camera_id`` is None)."""
        if camera_id is None:
            return self.cameras[0]
        for cam in self.cameras:
            if cam.id == camera_id:
                return cam
        known = ", ".join(c.id for c in self.cameras)
        raise SiteError(f"site {self.site!r} has no camera {camera_id!r} (known: {known})")

    @property
    def antenna_ids(self) -> tuple[str, ...]:
        return tuple(a.id for a in self.antennas)

    @property
    def antenna_xy(self) -> np.ndarray:
        """Antenna ground positions, ndarray of shape (n_antennas, 2)."""
        return np.array([[a.x, a.y] for a in self.antennas], dtype=float).reshape(-1, 2)

    def to_json(self) -> str:
        """The canonical JSON text of this site (stable key order, ends with a newline)."""
        data = self.model_dump(mode="json", by_alias=True)
        return json.dumps(data, indent=2) + "\n"

    def fingerprint(self) -> str:
        """A short stable digest of the geometry, used to tie fitted models to a site."""
        import hashlib

        return hashlib.sha256(self.to_json().encode()).hexdigest()[:16]


def parse_site(data: Any, *, source: str = "site") -> Site:
    """Validate a decoded JSON object as a :class:`Site`.

    Raises
    ------
    SiteError
        naming every offending field by its path, e.g. ``antennas.0.beta``, with the reason.
    """
    if isinstance(data, dict) and data.get("schema") not in (None, SCHEMA):
        raise SiteError(
            f"{source}: schema: expected {SCHEMA!r}, got {data.get('schema')!r} "
            "(this version of rgbw reads rgbw.site/1 only)"
        )
    try:
        return Site.model_validate(data)
    except ValidationError as exc:
        raise SiteError(format_validation_error(exc, source=source)) from None


def load_site(path: str | Path) -> Site:
    """Read and validate a site file (or a recording directory holding ``site.json``)."""
    p = Path(path)
    if p.is_dir():
        p = p / "site.json"
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise SiteError(f"{p}: cannot read the site file: {exc.strerror}") from None
    # a leading byte-order mark (Windows editors write one) is skipped, as in truth.csv
    bom = len(codecs.BOM_UTF8) if raw.startswith(codecs.BOM_UTF8) else 0
    try:
        text = raw[bom:].decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SiteError(
            f"{p}: not a UTF-8 text file (byte 0x{exc.object[exc.start]:02x} at offset "
            f"{bom + exc.start}); a site file is UTF-8 JSON"
        ) from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise SiteError(f"{p}: not valid JSON: {exc.msg} at line {exc.lineno}") from None
    return parse_site(data, source=str(p))
