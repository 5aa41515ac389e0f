"""rgbw.site/1 is strict about types; errors are one line per problem, without repeats."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import pytest

from rgbw_service.errors import SiteError
from rgbw_service.site import load_site, parse_site
from rgbw_service.site.calibrate import load_points
from rgbw_service.site.default import default_site

GOLDEN = Path(__file__).parent / "data" / "golden_scene" / "recording" / "site.json"


def _good() -> dict[str, Any]:
    data: dict[str, Any] = json.loads(default_site().to_json())
    return data


def _set(data: dict[str, Any], path: str, value: Any) -> dict[str, Any]:
    data = copy.deepcopy(data)
    node: Any = data
    parts = path.split(".")
    for p in parts[:-1]:
        node = node[int(p)] if isinstance(node, list) else node[p]
    last = parts[-1]
    node[int(last) if isinstance(node, list) else last] = value
    return data


@pytest.mark.parametrize(
    ("path", "value", "expected"),
    [
        ("ground.step", True, "ground.step: Input should be a valid number (got True)"),
        ("cameras.0.width", "160", "cameras.0.width: Input should be a valid integer (got '160')"),
        ("cameras.0.width", 160.5, "cameras.0.width: Input should be a valid integer (got 160.5)"),
        ("antennas.0.x", "1.5", "antennas.0.x: Input should be a valid number (got '1.5')"),
        ("person.height", "1.7", "person.height: Input should be a valid number (got '1.7')"),
        ("cameras.0.P.1.2", "0.5", "cameras.0.P.1.2: Input should be a valid number (got '0.5')"),
        ("antennas.0.beta", False, "antennas.0.beta: Input should be a valid number (got False)"),
    ],
)
def test_wrong_types_are_rejected(path: str, value: Any, expected: str) -> None:
    with pytest.raises(SiteError) as err:
        parse_site(_set(_good(), path, value), source="x.json")
    assert str(err.value) == f"x.json: {expected}"  # one line: no follow-on "cameras:" error


def test_integers_are_accepted_where_numbers_are_expected() -> None:
    data = _set(_good(), "ground", {"x_min": 0, "x_max": 8, "y_min": 0, "y_max": 8, "step": 1})
    data = _set(data, "antennas.0.z", 2)
    data = _set(data, "person.height", 2)
    site = parse_site(data)
    assert site.ground.step == 1.0 and isinstance(site.ground.step, float)
    assert site.antennas[0].z == 2.0


def test_whole_pixel_counts_written_as_floats_are_accepted() -> None:
    # JSON has one number type (and JSON Schema counts 160.0 as an integer)
    site = parse_site(_set(_good(), "cameras.0.width", 160.0))
    assert site.cameras[0].width == 160 and isinstance(site.cameras[0].width, int)


def test_shipped_sites_still_load(tmp_path: Path) -> None:
    assert load_site(GOLDEN).cameras
    assert default_site(antennas=2, step=0.25, size=5).ground.nx == 20


def test_key_chunk_error_shows_the_value_once() -> None:
    with pytest.raises(SiteError) as err:
        parse_site(_set(_good(), "site", "a/b"), source="x.json")
    assert str(err.value).count("'a/b'") == 1


@pytest.mark.parametrize("path", ["site", "cameras.0.id", "antennas.0.id"])
def test_an_id_with_a_trailing_newline_is_refused(path: str) -> None:
    """ "lab\\n" (read from a file with its newline) is not a key chunk, as on the wire."""
    with pytest.raises(SiteError, match="key-expression chunk"):
        parse_site(_set(_good(), path, "lab\n"), source="x.json")


def test_no_cameras() -> None:
    with pytest.raises(SiteError, match="cameras: at least one camera is needed"):
        parse_site(_set(_good(), "cameras", []), source="x.json")


def test_non_utf8_site_and_points_files(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_bytes(b'{"a": "\xe9"}')
    with pytest.raises(SiteError, match=r"bad\.json: not a UTF-8 text file \(byte 0xe9"):
        load_site(bad)
    with pytest.raises(SiteError, match=r"bad\.json: not a UTF-8 text file"):
        load_points(bad)


def test_points_file_is_strict_too(tmp_path: Path) -> None:
    p = tmp_path / "p.json"
    doc = {
        "schema": "rgbw.calib-points/1",
        "image": {"width": "640", "height": 480},
        "points": [{"world": [0, 0, "1"], "pixel": [1, 2]}],
    }
    p.write_text(json.dumps(doc))
    with pytest.raises(SiteError) as err:
        load_points(p)
    assert "image.width" in str(err.value) and "points.0.world.2" in str(err.value)
