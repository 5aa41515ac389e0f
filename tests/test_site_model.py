"""Site model rgbw.site/1: validation with field paths and reasons."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import pytest

from rgbw_service.errors import SiteError
from rgbw_service.site import load_site, parse_site
from rgbw_service.site.default import default_site


def _good() -> dict[str, Any]:
    data: dict[str, Any] = json.loads(default_site().to_json())
    return data


def test_default_site_round_trips_through_json(tmp_path: Path) -> None:
    site = default_site()
    p = tmp_path / "site.json"
    p.write_text(site.to_json())
    again = load_site(p)
    assert again == site
    assert again.fingerprint() == site.fingerprint()
    assert again.ground.nx == 80 and again.ground.ny == 80


def _mutate(path: str, value: Any) -> dict[str, Any]:
    data = copy.deepcopy(_good())
    node: Any = data
    parts = path.split(".")
    for p in parts[:-1]:
        node = node[int(p)] if isinstance(node, list) else node[p]
    last = parts[-1]
    if value is _DELETE:
        del node[last]
    elif isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value
    return data


_DELETE = object()

BAD = [
    ("schema", "rgbw.site/2", "schema"),
    ("site", "a/b", "site"),
    ("site", "", "site"),
    ("ground.step", 0.0, "ground.step"),
    ("ground.step", 0.3, "whole number of steps"),
    ("ground.x_max", -1.0, "x_max"),
    ("person.height", 4.0, "person.height"),
    ("cameras.0.width", 0, "cameras.0.width"),
    ("cameras.0.P", [[1, 0, 0, 0], [0, 1, 0, 0]], "cameras.0.P"),
    ("cameras.0.P", [[0, 0, 0, 1], [0, 0, 0, 1], [0, 0, 0, 1]], "rank 3"),
    ("antennas.0.beta", 9.0, "antennas.0.beta"),
    ("antennas.1.rss0", 5.0, "antennas.1.rss0"),
    ("antennas.1.id", "A1", "listed twice"),
    ("antennas.0.colour", "red", "antennas.0.colour: unknown field"),
    ("person", _DELETE, "person: field required"),
    ("antennas.0.x", float("nan"), "antennas.0.x"),
]


@pytest.mark.parametrize(("path", "value", "expected"), BAD)
def test_bad_sites_are_rejected_with_the_field(path: str, value: Any, expected: str) -> None:
    with pytest.raises(SiteError) as err:
        parse_site(_mutate(path, value), source="x.json")
    assert expected in str(err.value)
    assert str(err.value).startswith("x.json")


def test_unreadable_and_non_json_files(tmp_path: Path) -> None:
    with pytest.raises(SiteError, match="cannot read"):
        load_site(tmp_path / "missing.json")
    p = tmp_path / "bad.json"
    p.write_text("{not json")
    with pytest.raises(SiteError, match="not valid JSON"):
        load_site(p)


def test_sites_are_frozen() -> None:
    site = default_site()
    with pytest.raises(ValueError):
        site.ground.step = 0.2  # type: ignore[misc]


def test_camera_lookup() -> None:
    site = default_site()
    assert site.camera().id == "cam0"
    assert site.camera("cam0").id == "cam0"
    with pytest.raises(SiteError, match="no camera 'camX'"):
        site.camera("camX")
