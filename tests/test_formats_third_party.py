"""Site files and recordings written and read as a third-party program would, from
docs/site.md and docs/recording.md only: plain json / msgpack / csv, no rgbw writer; rgbw
must accept what the docs call valid with the documented meaning and refuse the rest naming
the file, the field or line, what it expected and what it got. And the other way round:
what rgbw writes follows the docs (field names, types, order, schema strings)."""

from __future__ import annotations

import copy
import csv
import io
import json
import math
from pathlib import Path
from typing import Any

import msgpack
import numpy as np
import pytest

from rgbw_service.cli.main import main
from rgbw_service.errors import RecordingError, SiteError
from rgbw_service.recording import Recording
from rgbw_service.serve.record import Recorder
from rgbw_service.site import GroundGrid, load_site, person_rects

T0 = 1_700_000_000_000
DEV = "a4:5e:60:0d:12:9f"

# -- a doc-based reader: the fields of docs/site.md and docs/recording.md, exactly ----------------
SITE_FIELDS = ["schema", "site", "ground", "person", "cameras", "antennas"]
GROUND_FIELDS = ["x_min", "x_max", "y_min", "y_max", "step"]
PERSON_FIELDS = ["height", "width"]
CAMERA_FIELDS = ["id", "width", "height", "P"]
ANTENNA_FIELDS = ["id", "x", "y", "z", "rss0", "beta"]
# the doc's list, written independently of sim.scene.META_FIELDS
META_CONFIG = ["preset", "people", "w_fraction", "antennas"]
META_CONFIG += ["seconds", "fps", "seed", "calibration", "outsiders"]
ID_CHARS = set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_.:-")


def _is_id(s: object) -> bool:
    return isinstance(s, str) and bool(s) and set(s) <= ID_CHARS and s[0] not in ".:-"


def _number(v: object) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def check_site_doc(site: dict[str, Any]) -> None:
    """docs/site.md's table, strictly (every field present, nothing else)."""
    assert list(site) == SITE_FIELDS and site["schema"] == "rgbw.site/1" and _is_id(site["site"])
    g = site["ground"]
    assert list(g) == GROUND_FIELDS and all(_number(g[k]) for k in GROUND_FIELDS)
    assert 0 < g["step"] <= 5 and g["x_max"] > g["x_min"] and g["y_max"] > g["y_min"]
    assert list(site["person"]) == PERSON_FIELDS
    assert 0.5 < site["person"]["height"] <= 2.5 and 0.1 < site["person"]["width"] <= 1.5
    assert site["cameras"] and len({c["id"] for c in site["cameras"]}) == len(site["cameras"])
    for c in site["cameras"]:
        assert list(c) == CAMERA_FIELDS and _is_id(c["id"])
        assert type(c["width"]) is int and type(c["height"]) is int
        assert 1 <= c["width"] <= 4096 and 1 <= c["height"] <= 4096
        assert len(c["P"]) == 3 and all(len(r) == 4 and all(map(_number, r)) for r in c["P"])
    assert len({a["id"] for a in site["antennas"]}) == len(site["antennas"])
    for a in site["antennas"]:
        assert list(a) == ANTENNA_FIELDS and _is_id(a["id"])
        assert 0 <= a["z"] <= 50 and -120 <= a["rss0"] <= 0 and 1 < a["beta"] <= 6


def read_stream_doc(path: Path, site: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    """docs/recording.md's stream.msgpack: [str, map] records in non-decreasing t, input keys of
    the site, payload fields of the documented types."""
    cams = {c["id"]: c for c in site["cameras"]}
    out, last = [], -1
    with open(path, "rb") as f:
        records = list(msgpack.Unpacker(f, raw=False))
    for rec in records:
        assert isinstance(rec, list) and len(rec) == 2
        key, p = rec
        assert isinstance(key, str) and isinstance(p, dict)
        assert type(p["t"]) is int and last <= p["t"] < 2**63
        last = p["t"]
        parts = key.split("/")
        assert parts[:2] == ["rgbw", site["site"]]
        if parts[2] == "cam":
            assert len(parts) == 5 and parts[4] == "fg" and parts[3] == p["camera"]
            assert sorted(p) == ["camera", "height", "mask", "t", "width"]
            assert (p["width"], p["height"]) == (
                cams[p["camera"]]["width"],
                cams[p["camera"]]["height"],
            )
            assert isinstance(p["mask"], bytes)
            assert len(p["mask"]) == math.ceil(p["width"] * p["height"] / 8)
        else:
            assert parts[2] == "rss" and len(parts) == 4 and parts[3] == p["device"]
            assert sorted(p) == ["device", "rss", "t"] and p["rss"]
            assert all(isinstance(k, str) and type(v) is float for k, v in p["rss"].items())
        out.append((key, p))
    return out


# -- writing by hand -----------------------------------------------------------------------------
def _P(width: int = 160, height: int = 120) -> list[list[float]]:
    """An ideal pinhole 3 m high at (0, 0), looking along the diagonal 40° down, 90° hfov, by
    hand (not rgbw's pinhole_P), scaled by -7 (P is defined up to scale)."""
    yaw, tilt = math.radians(45.0), math.radians(40.0)
    fwd = np.array(
        [math.cos(tilt) * math.cos(yaw), math.cos(tilt) * math.sin(yaw), -math.sin(tilt)]
    )
    right = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
    down = np.cross(fwd, right)
    R = np.vstack([right, down, fwd])
    f = width / 2.0  # hfov 90°
    K = np.array([[f, 0, width / 2.0], [0, f, height / 2.0], [0, 0, 1.0]])
    P = K @ np.hstack([R, (-R @ np.array([0.0, 0.0, 3.0]))[:, None]])
    return (-7.0 * P).tolist()  # type: ignore[no-any-return]


def site_dict() -> dict[str, Any]:
    return {
        "schema": "rgbw.site/1",
        "site": "lab2",
        "ground": {"x_min": -1, "x_max": 3.0, "y_min": 0, "y_max": 4, "step": 0.2},
        "person": {"height": 1.7, "width": 0.5},
        "cameras": [
            {"id": "cam0", "width": 160.0, "height": 120, "P": _P()},
            {"id": "cam_1.b:c-2", "width": 32, "height": 24, "P": _P(32, 24)},
        ],
        "antennas": [
            {"id": "A1", "x": 0, "y": 0, "z": 0, "rss0": -55, "beta": 3.5},
            {"id": "A2", "x": 9.0, "y": -4.0, "z": 50, "rss0": 0, "beta": 6},
            {"id": "_" + "a" * 120, "x": 2.0, "y": 4.0, "z": 2.5, "rss0": -120, "beta": 1.01},
        ],
    }


def _mask(w: int, h: int) -> bytes:
    m = np.zeros((h, w), dtype=bool)
    m[h // 3 : h // 2, w // 3 : w // 2] = True
    return np.packbits(m.ravel(), bitorder="big").tobytes()


def fg(t: int, cam: str = "cam0", w: int = 160, h: int = 120, **extra: Any) -> list[Any]:
    p = {"t": t, "camera": cam, "width": w, "height": h, "mask": _mask(w, h), **extra}
    return [f"rgbw/lab2/cam/{cam}/fg", p]


def rss(t: int, values: dict[str, Any], dev: str = DEV) -> list[Any]:
    return [f"rgbw/lab2/rss/{dev}", {"t": t, "device": dev, "rss": values}]


HEADER = "t,person,x,y,device\n"


def write_rec(
    d: Path,
    records: list[Any],
    truth: str | bytes | None = HEADER,
    site: dict[str, Any] | None = None,
) -> Path:
    d.mkdir()
    (d / "site.json").write_text(json.dumps(site or site_dict()), encoding="utf-8")
    with open(d / "stream.msgpack", "wb") as f:
        for r in records:
            f.write(msgpack.packb(r))
    if isinstance(truth, str):
        truth = truth.encode()
    if truth is not None:
        (d / "truth.csv").write_bytes(truth)
    return d


def _err(capsys: pytest.CaptureFixture[str]) -> list[str]:
    return capsys.readouterr().err.strip().splitlines()


# -- site files ----------------------------------------------------------------------------------
def test_a_hand_written_site_loads_with_the_documented_meaning(tmp_path: Path) -> None:
    p = tmp_path / "site.json"
    p.write_text(json.dumps(site_dict()), encoding="utf-8")
    site = load_site(p)
    assert [c.id for c in site.cameras] == ["cam0", "cam_1.b:c-2"]
    assert (site.cameras[0].width, site.antennas[1].z) == (160, 50.0)
    g = GroundGrid(site.ground)
    assert (g.nx, g.ny) == (20, 20)  # (x_max − x_min)/step columns, (y_max − y_min)/step rows
    ix, iy = 3, 7
    k = iy * g.nx + ix
    np.testing.assert_allclose(g.points[k], [-1 + (ix + 0.5) * 0.2, 0 + (iy + 0.5) * 0.2])
    assert int(g.index_of(g.points[k : k + 1])[0]) == k
    # P is defined up to scale: -7·P sees people exactly as P does
    unscaled = json.loads(json.dumps(site_dict()))
    unscaled["cameras"][0]["P"] = (np.asarray(_P()) / -7.0).tolist()
    p.write_text(json.dumps(unscaled), encoding="utf-8")
    xy = g.points[::37]
    a = person_rects(site.cameras[0], site.person, xy)
    b = person_rects(load_site(p).cameras[0], site.person, xy)
    assert all(np.array_equal(u, v) for u, v in zip(a, b, strict=True))


def test_antennas_may_be_empty_or_left_out(tmp_path: Path) -> None:
    d = site_dict()
    for antennas in ([], None):
        if antennas is None:
            del d["antennas"]
        else:
            d["antennas"] = antennas
        p = tmp_path / "site.json"
        p.write_text(json.dumps(d))
        assert load_site(p).antennas == ()


def test_a_site_file_with_a_byte_order_mark_is_read(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # docs/site.md: UTF-8 text; Windows editors put a BOM in front of it
    p = tmp_path / "site.json"
    p.write_bytes(b"\xef\xbb\xbf" + json.dumps(site_dict(), indent=1).encode())
    assert load_site(p).site == "lab2"
    assert main(["site", "show", str(p)]) == 0
    assert capsys.readouterr().out.startswith("site 'lab2'")
    # the offset of a bad byte is the file's, BOM included
    p.write_bytes(b'\xef\xbb\xbf{"a":"\xe4"}')
    with pytest.raises(
        SiteError, match=r"site.json: not a UTF-8 text file \(byte 0xe4 at offset 9\)"
    ):
        load_site(p)


def _set(d: dict[str, Any], path: str, value: Any) -> dict[str, Any]:
    d = copy.deepcopy(d)
    *head, last = path.split(".")
    node: Any = d
    for part in head:
        node = node[int(part)] if isinstance(node, list) else node[part]
    if isinstance(node, list):
        node[int(last)] = value
    elif value is _DEL:
        del node[last]
    else:
        node[last] = value
    return d


_DEL = object()

BAD_SITES = [
    ("antennas.0.z", _DEL, "antennas.0.z: field required"),
    ("antennas.0.z", 50.5, "antennas.0.z: Input should be less than or equal to 50 (got 50.5)"),
    ("antennas.0.rss0", -121, "antennas.0.rss0: Input should be greater than or equal to -120"),
    ("antennas.0.beta", 1, "antennas.0.beta: Input should be greater than 1 (got 1)"),
    ("antennas.0.beta", True, "antennas.0.beta: Input should be a valid number (got True)"),
    ("antennas.0.x", "1.5", "antennas.0.x: Input should be a valid number (got '1.5')"),
    ("ground.step", 5.5, "ground.step: Input should be less than or equal to 5 (got 5.5)"),
    ("ground.step", 0.3, "ground: the x extent 4 m is not a whole number of steps of 0.3 m"),
    ("person.height", 0.5, "person.height: Input should be greater than 0.5 (got 0.5)"),
    ("person.width", 1.6, "person.width: Input should be less than or equal to 1.5 (got 1.6)"),
    ("cameras.0.width", 160.5, "cameras.0.width: Input should be a valid integer (got 160.5)"),
    ("cameras.0.width", 4097, "cameras.0.width: Input should be less than or equal to 4096"),
    ("cameras.0.height", "120", "cameras.0.height: Input should be a valid integer (got '120')"),
    ("cameras.1.id", "cam0", "cameras: the id 'cam0' is listed twice (items 0 and 1)"),
    ("antennas.2.id", "A1", "antennas: the id 'A1' is listed twice (items 0 and 2)"),
    ("cameras", [], "cameras: at least one camera is needed (got [])"),
    ("site", "-lab", "site: must be a non-empty key-expression chunk"),
    ("site", "lab\n", r"(got 'lab\n')"),
    ("cameras.0.id", "cam/0", "cameras.0.id: must be a non-empty key-expression chunk"),
    ("antennas.0.id", "A*", "antennas.0.id: must be a non-empty key-expression chunk"),
    ("schema", "rgbw.site/2", "schema: expected 'rgbw.site/1', got 'rgbw.site/2'"),
    ("antennas.0.colour", "red", "antennas.0.colour: unknown field"),
]


@pytest.mark.parametrize(("path", "value", "expected"), BAD_SITES)
def test_site_show_refuses_what_the_doc_calls_invalid(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], path: str, value: Any, expected: str
) -> None:
    p = tmp_path / "site.json"
    p.write_text(json.dumps(_set(site_dict(), path, value)))
    assert main(["site", "show", str(p)]) == 2
    err = _err(capsys)
    assert err == [f"rgbw site show: error: {p}: {err[0].split(f'{p}: ', 1)[1]}"]
    assert expected in err[0]
    assert "(root)" not in err[0] and "Traceback" not in err[0]


# -- recordings written by hand ------------------------------------------------------------------
def test_a_hand_written_recording_with_every_option_is_read_as_documented(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    t1 = T0 + 67
    records = [
        fg(T0, note="fields rgbw does not know are ignored"),
        fg(T0, "cam_1.b:c-2", 32, 24),  # the second camera: read, not scored
        rss(T0 + 10, {"A1": -67, "A2": -71.5}),  # integers where floats are expected
        rss(T0 + 20, {"A9": -60.0}, dev="IDFA-1"),  # unknown antenna: left out, counted
        fg(t1),
        fg(t1),  # the same frame again: used once, counted
        ["rgbw/lab2/occupancy", {"t": t1, "published": t1 + 5, "people": []}],  # an output
    ]
    # truth with a BOM and CRLF, one person carrying two devices, one without
    truth = (
        "\ufefft,person,x,y,device\r\n"
        f"{T0},0,1.0,2.0,{DEV}\r\n{T0},0,1.0,2.0,IDFA-1\r\n{T0},1,-0.5,3.5,\r\n"
        f"{t1},1,-0.4,3.5,\r\n"
    ).encode()
    d = write_rec(tmp_path / "rec", records, truth)
    (d / "meta.json").write_text(json.dumps({"schema": "rgbw.sim/1", "epoch_ms": T0, "config": {}}))
    (d / "notes.txt").write_text("readers ignore files they do not know")
    rec = Recording(d)
    msgs = list(rec.messages())
    assert [i for i, _, _ in msgs] == [0, 1, 2, 3, 4, 5]
    assert [i for i, _, _ in rec.iter_raw()] == list(range(7))
    frames = list(rec.truth_frames())
    assert [f.t for f in frames] == [T0, t1]
    assert frames[0].device == (DEV, "IDFA-1", None) and len(frames[0].people_xy()) == 2
    assert main(["eval", "--method", "o-lasso", "--json", str(d)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["frames"] == 2
    assert out["left_out"]["duplicate_frames"] == 1
    assert out["left_out"]["reading: unknown antenna"] == 1
    assert main(["site", "show", str(d)]) == 0
    assert "camera cam_1.b:c-2: 32×24 px" in capsys.readouterr().out


def test_a_truth_with_only_its_header_means_nobody_in_view(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    d = write_rec(tmp_path / "rec", [fg(T0), fg(T0 + 67)], truth="\ufeff" + HEADER)
    assert list(Recording(d).truth_frames()) == []
    assert main(["eval", "--method", "o-lasso", "--json", str(d)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["frames"] == 2 and out["recall"] is None


BAD_STREAMS = [
    ([fg(T0 + 5), fg(T0)], "record 1: t=1700000000000 is before the previous record's"),
    ([fg(float(T0))], "record 0: t: expected an integer ≥ 0 (capture time, UNIX ms), got float"),
    ([fg(-1)], "record 0: t: expected an integer ≥ 0 (capture time, UNIX ms), got int -1"),
    (
        [fg(2**63)],
        "record 0: t: expected an integer ≤ 9223372036854775807, got 9223372036854775808",
    ),
    ([fg(T0, w=80, h=60)], "record 0: width, height: expected 160×120 (camera 'cam0' of the site)"),
    ([fg(T0, mask=b"\0" * 10)], "record 0: mask: expected 2400 bytes for a 160×120 mask, got 10"),
    ([fg(T0, mask="x" * 2400)], "record 0: mask: expected bin (packed bits), got str"),
    ([["rgbw/lab/cam/cam0/fg", fg(T0)[1]]], "record 0: key: site 'lab' is not this recording's"),
    ([["rgbw/lab2/cam/cam0/fg", fg(T0, "cam7")[1]]], "record 0: camera: 'cam7' does not match"),
    ([rss(T0, {})], "record 0: rss: expected at least one antenna, got an empty map"),
    ([rss(T0, {"A1": True})], "record 0: rss.A1: expected a number (dBm), got bool"),
    ([["rgbw/lab2/cam/cam0/fg", msgpack.packb(fg(T0)[1])]], "payload: expected a map"),
    ([["rgbw/lab2/cam/cam0/fg", msgpack.packb(fg(T0)[1])]], "not packed), got bin"),
    ([[b"rgbw/lab2/cam/cam0/fg", fg(T0)[1]]], "record 0: key: expected a string, got bin"),
    ([["rgbw/lab2/occupancy", {"published": T0, "people": []}]], "record 0: t: expected"),
]


@pytest.mark.parametrize(("records", "expected"), BAD_STREAMS)
def test_eval_and_replay_refuse_a_malformed_record_naming_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], records: list[Any], expected: str
) -> None:
    d = write_rec(tmp_path / "rec", records)
    stream = d / "stream.msgpack"
    assert main(["eval", "--method", "o-lasso", str(d)]) == 2
    err = _err(capsys)
    assert len(err) == 1 and err[0].startswith(f"rgbw eval: error: {stream}: record ")
    assert expected in err[0]
    # replay reads the whole stream before it publishes (a loopback session, no scouting)
    zenoh = ["--wait-subscribers", "0", "--no-multicast-scouting", "--listen", "tcp/127.0.0.1:0"]
    assert main(["replay", *zenoh, str(d)]) == 2
    err = _err(capsys)
    assert len(err) == 1 and err[0].startswith(f"rgbw replay: error: {stream}: record ")
    assert expected in err[0]


def test_a_truncated_tail_names_the_byte_to_cut_at(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    d = write_rec(tmp_path / "rec", [fg(T0)])
    whole = (d / "stream.msgpack").stat().st_size
    with open(d / "stream.msgpack", "ab") as f:
        f.write(msgpack.packb(fg(T0 + 67))[:-3])
    assert main(["eval", "--method", "o-lasso", str(d)]) == 2
    assert f"record 1: truncated (the file ends inside a record: byte {whole} to the end" in (
        capsys.readouterr().err
    )


BAD_TRUTH = [
    (
        f"{T0}.0,0,1.0,2.0,\n",
        "line 2: invalid literal for t: expected an integer (UNIX ms), got '1700000000000.0'",
    ),
    (
        f"{T0},zero,1.0,2.0,\n",
        "line 2: invalid literal for person: expected an integer (a person id), got 'zero'",
    ),
    (f'{T0},0,"1,0",2.0,\n', "line 2: x: expected a number (m), got '1,0'"),
    (f"{T0},0,1.0,,\n", "line 2: y: expected a number (m), got ''"),
    (f"{T0},0,1.0,inf,\n", "line 2: x, y must be finite numbers (m), got y = 'inf'"),
    (f"{T0},0,1.0,2.0\n", "line 2: expected 5 fields, got 4"),
    (f"{T0 + 67},0,1.0,2.0,\n{T0},0,1.0,2.0,\n", f"line 3: t={T0} before t={T0 + 67}"),
    (
        f"{T0 + 30},0,1.0,2.0,\n",
        f"line 2: t={T0 + 30}: expected the time of a frame of camera 'cam0'",
    ),
]


@pytest.mark.parametrize(("rows", "expected"), BAD_TRUTH)
def test_eval_refuses_a_malformed_truth_row_naming_line_and_column(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], rows: str, expected: str
) -> None:
    d = write_rec(tmp_path / "rec", [fg(T0), fg(T0 + 67)], truth=HEADER + rows)
    assert main(["eval", "--method", "o-lasso", str(d)]) == 2
    err = _err(capsys)
    assert len(err) == 1 and err[0].startswith(f"rgbw eval: error: {d / 'truth.csv'}: {expected}")


def test_truth_bytes_that_are_not_utf8_and_a_missing_header(tmp_path: Path) -> None:
    d = write_rec(
        tmp_path / "a", [fg(T0)], truth=(HEADER + f"{T0},0,1,2,d\xe9v\n").encode("latin-1")
    )
    with pytest.raises(
        RecordingError, match=r"truth\.csv: line 2: expected UTF-8 text, got byte 0xe9"
    ):
        list(Recording(d).truth_rows())
    d = write_rec(tmp_path / "b", [fg(T0)], truth="")
    with pytest.raises(RecordingError, match="header: expected t,person,x,y,device, got nothing"):
        list(Recording(d).truth_rows())


# -- what rgbw writes, read by the doc-based reader ------------------------------------------------
def test_simulate_writes_what_the_docs_describe(tmp_path: Path) -> None:
    site_file = tmp_path / "site.json"
    site_file.write_text(json.dumps(site_dict()))
    out = tmp_path / "sim"
    argv = ["simulate", "--site", str(site_file), "--seconds", "1", "--fps", "7", "--people", "3"]
    assert main([*argv, "--w-fraction", "0.5", "--seed", "3", "-o", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "meta.json",
        "site.json",
        "stream.msgpack",
        "truth.csv",
    ]
    site = json.loads((out / "site.json").read_text(encoding="utf-8"))
    check_site_doc(site)
    meta = json.loads((out / "meta.json").read_text(encoding="utf-8"))
    assert list(meta) == ["schema", "simulator", "epoch_ms", "config"]
    assert meta["schema"] == "rgbw.sim/2" and meta["simulator"] == 2
    assert meta["epoch_ms"] == T0 and list(meta["config"]) == META_CONFIG
    assert meta["config"]["fps"] == 7.0 and meta["config"]["people"] == 3
    records = read_stream_doc(out / "stream.msgpack", site)
    first_cam = site["cameras"][0]["id"]
    frames = [p["t"] for k, p in records if k.endswith("/fg") and p["camera"] == first_cam]
    assert frames == [T0 + round(k * 1000 / 7.0) for k in range(len(frames))] and frames
    raw = (out / "truth.csv").read_bytes().decode("utf-8")
    rows = list(csv.reader(io.StringIO(raw)))
    assert rows[0] == ["t", "person", "x", "y", "device"]
    g, last = site["ground"], T0
    for t, person, x, y, device in rows[1:]:
        assert int(t) in frames and int(t) >= last and int(person) >= 0
        last = int(t)
        assert g["x_min"] <= float(x) <= g["x_max"] and g["y_min"] <= float(y) <= g["y_max"]
        assert device == "" or _is_id(device)


def test_site_init_writes_a_strict_site_with_z_filled_in(tmp_path: Path) -> None:
    out = tmp_path / "site.json"
    argv = ["site", "init", "--site", "hall", "--area", "0,0,4,4", "-o", str(out)]
    assert main([*argv, "--antenna", "A1:0,0", "--antenna", "A2:4,4,3"]) == 0
    site = json.loads(out.read_text(encoding="utf-8"))
    check_site_doc(site)
    assert [(a["id"], a["z"]) for a in site["antennas"]] == [("A1", 2.5), ("A2", 3.0)]
    P = np.asarray(site["cameras"][0]["P"])
    assert np.linalg.norm(P[2, :3]) == pytest.approx(1.0)  # the third row gives the depth in m


def test_the_recorder_writes_site_and_stream_with_the_wire_bytes_verbatim(tmp_path: Path) -> None:
    site_file = tmp_path / "site.json"
    site_file.write_text(json.dumps(site_dict()))
    payload = msgpack.packb(
        {
            "t": T0,
            "camera": "cam0",
            "width": 160,
            "height": 120,
            "mask": _mask(160, 120),
            "extra": {"x": [1, 2]},
        }
    )
    rec = Recorder(tmp_path / "live", load_site(site_file), reorder_ms=0)
    rec.add("rgbw/lab2/cam/cam0/fg", payload)
    rec.add("rgbw/lab2/cam/cam0/fg", payload + b"\xc0")  # trailing bytes: not one msgpack map
    rec.close()
    assert rec.counters["written"] == 1 and rec.counters["invalid"] == 1
    live = tmp_path / "live"
    assert sorted(p.name for p in live.iterdir()) == ["site.json", "stream.msgpack"]
    check_site_doc(json.loads((live / "site.json").read_text(encoding="utf-8")))
    assert (live / "stream.msgpack").read_bytes() == (
        b"\x92" + msgpack.packb("rgbw/lab2/cam/cam0/fg") + payload
    )


def test_eval_says_the_stream_error_before_the_truth_error_it_causes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Time going backwards in the stream made the truth look misaligned, and eval said that
    first; the stream's own error is the one to fix."""
    truth = HEADER + f"{T0},0,1.0,1.0,\n"
    d = write_rec(tmp_path / "rec", [fg(T0 + 5), fg(T0)], truth=truth)
    assert main(["eval", "--method", "o-lasso", str(d)]) == 2
    err = _err(capsys)
    assert len(err) == 1 and "record 1: t=1700000000000 is before the previous record's" in err[0]
