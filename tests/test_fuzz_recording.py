"""Fuzzing the recording reader, which decodes the wire payloads from ``stream.msgpack``: on any
file it yields messages or raises RecordingError (naming the record), never another error."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import msgpack
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_fuzz_wire import ANY_PACKABLE, mutated

from rgbw_service.errors import RecordingError
from rgbw_service.recording import Recording, RecordingWriter
from rgbw_service.site.default import default_site
from rgbw_service.wire import codec, keys
from rgbw_service.wire.codec import FgFrame

FUZZ = settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
SITE = default_site()


def _recording(directory: Path, stream: bytes) -> Path:
    if not directory.is_dir():
        with RecordingWriter(directory, SITE):
            pass
    (directory / "stream.msgpack").write_bytes(stream)
    return directory


def _read(directory: Path) -> list[Any]:
    """Every message of the recording, or [] when RecordingError says why it cannot be read."""
    try:
        return list(Recording(directory).messages())
    except RecordingError as exc:
        assert "stream.msgpack" in str(exc) and "\n" not in str(exc)
        return []


@FUZZ
@given(data=st.binary(max_size=80))
def test_random_bytes_are_read_or_refused(tmp_path: Path, data: bytes) -> None:
    _read(_recording(tmp_path / "rec", data))


@FUZZ
@given(records=st.lists(ANY_PACKABLE, max_size=4))
def test_random_records_are_read_or_refused(tmp_path: Path, records: list[Any]) -> None:
    _read(_recording(tmp_path / "rec", b"".join(codec.pack(r) for r in records)))


@FUZZ
@given(cases=st.lists(mutated(), min_size=1, max_size=3))
def test_recorded_mutated_payloads_are_read_or_refused(
    tmp_path: Path, cases: list[tuple[str, Any]]
) -> None:
    cam = SITE.camera(None)
    good = codec.fg_payload(FgFrame(1, cam.id, np.zeros((cam.height, cam.width), dtype=bool)))
    stream = [msgpack.packb([keys.fg("lab", cam.id), good])]
    for kind, payload in cases:
        key = keys.fg("lab", "cam0") if kind == "fg" else keys.rss("lab", "aa:bb")
        try:
            stream.append(codec.pack([key, payload]))
        except (OverflowError, TypeError, ValueError):  # msgpack cannot carry it
            continue
    _read(_recording(tmp_path / "rec", b"".join(stream)))


@pytest.mark.parametrize("key", [b"\x91\x00", b"\x80"])  # [0], {}
def test_a_map_key_that_is_an_array_or_map_is_a_recording_error(tmp_path: Path, key: bytes) -> None:
    # [ "rgbw/lab/rss/d", { <key>: 0 } ]
    stream = b"\x92" + msgpack.packb("rgbw/lab/rss/d") + b"\x81" + key + b"\x00"
    with pytest.raises(RecordingError, match=r"record 0: not msgpack"):
        list(Recording(_recording(tmp_path / "rec", stream)).messages())
