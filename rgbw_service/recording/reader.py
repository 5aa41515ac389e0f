"""Reading recordings, format ``rgbw.recording/1`` (``docs/recording.md``).

Readers stream: ``stream.msgpack`` is decoded record by record and ``truth.csv`` row by row,
so a one-hour recording is never loaded whole. A malformed record raises
:class:`RecordingError` with its index and the reason; nothing half-parsed is returned.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from itertools import groupby
from pathlib import Path
from typing import IO, Any

import msgpack
import numpy as np

from rgbw_service.errors import PayloadError, RecordingError, SiteError
from rgbw_service.recording.writer import SITE, STREAM, TRUTH, TRUTH_HEADER
from rgbw_service.site.model import Site, load_site
from rgbw_service.wire import codec, keys
from rgbw_service.wire.codec import Message

_CHUNK = 1 << 16


@dataclass(frozen=True)
class TruthRow:
    """One row of ``truth.csv``; ``line`` is its line number in the file (0: not read from a
    file), left out of comparisons."""

    t: int
    person: int
    x: float
    y: float
    device: str | None
    line: int = field(default=0, compare=False)


@dataclass(frozen=True)
class TruthFrame:
    """Everyone in view at one frame time: ``xy`` of shape (n, 2), ``person`` and ``device``;
    ``line`` is the ``truth.csv`` line of its first row (0: not read from a file)."""

    t: int
    person: np.ndarray
    xy: np.ndarray
    device: tuple[str | None, ...]
    line: int = field(default=0, compare=False)

    def people_xy(self) -> np.ndarray:
        """One position per person, shape (n_people, 2): a person listed once per device they
        carry counts once."""
        if len(self.person) == 0:
            return np.zeros((0, 2))
        _, first = np.unique(self.person, return_index=True)
        return self.xy[np.sort(first)]


class Recording:
    """An ``rgbw.recording/1`` directory opened for reading."""

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory)
        if not self.directory.is_dir():
            raise RecordingError(f"{self.directory}: not a directory (expected a recording)")
        stream = self.directory / STREAM
        if not stream.is_file():
            raise RecordingError(f"{self.directory}: {STREAM} is missing")
        try:
            self.site: Site = load_site(self.directory / SITE)
        except SiteError as exc:
            raise RecordingError(f"{self.directory}: {exc}") from None

    @property
    def has_truth(self) -> bool:
        return (self.directory / TRUTH).is_file()

    # -- stream ---------------------------------------------------------------------------------
    def iter_raw(self) -> Iterator[tuple[int, str, dict[str, Any]]]:
        """Yield ``(index, key, payload map)`` for every record, checking only the envelope:
        ``[str, map]``, an integer ``t`` ≥ 0, in non-decreasing time, no truncated tail."""
        path = self.directory / STREAM
        last_t: int | None = None
        with open(path, "rb") as f:
            unpacker = msgpack.Unpacker(f, raw=False, strict_map_key=False, read_size=_CHUNK)
            index = -1
            end = 0  # where the last whole record ends, bytes
            while True:
                index += 1
                try:
                    rec = unpacker.unpack()
                except msgpack.OutOfData:
                    # (the unpacker's position after OutOfData may include the partial bytes)
                    size = path.stat().st_size
                    if end != size:
                        raise RecordingError(
                            f"{path}: record {index}: truncated (the file ends inside a record: "
                            f"byte {end} to the end, {size} bytes; the {index} records before it "
                            f"are whole: cut the file to {end} bytes to read them)"
                        ) from None
                    return
                # TypeError: a map key that is an array or a map (unhashable)
                except (ValueError, TypeError, msgpack.FormatError, msgpack.StackError) as exc:
                    raise RecordingError(f"{path}: record {index}: not msgpack ({exc})") from None
                end = unpacker.tell()
                if not isinstance(rec, list | tuple) or len(rec) != 2:
                    raise RecordingError(
                        f"{path}: record {index}: expected an array [key, payload], got "
                        f"{type(rec).__name__}"
                        + (f" of length {len(rec)}" if isinstance(rec, list | tuple) else "")
                    )
                key, payload = rec
                if not isinstance(key, str):
                    raise RecordingError(
                        f"{path}: record {index}: key: expected a string, got {_kind(key)}"
                    )
                if not isinstance(payload, dict):
                    raise RecordingError(
                        f"{path}: record {index}: payload: expected a map (the wire payload "
                        f"embedded as a map, not packed), got {_kind(payload)}"
                    )
                t = payload.get("t")
                if isinstance(t, bool) or not isinstance(t, int) or t < 0:
                    got = "no t field" if "t" not in payload else f"{type(t).__name__} {t!r}"
                    raise RecordingError(
                        f"{path}: record {index}: t: expected an integer ≥ 0 (capture time, "
                        f"UNIX ms), got {got}"
                    )
                if last_t is not None and t < last_t:
                    raise RecordingError(
                        f"{path}: record {index}: t={t} is before the previous record's "
                        f"t={last_t} (records must be in non-decreasing capture time)"
                    )
                last_t = t
                yield index, key, payload

    def messages(self) -> Iterator[tuple[int, str, Message]]:
        """Yield ``(index, key, decoded message)`` of the inputs; a malformed record raises
        RecordingError. Recorded outputs of rgbw-serve (``rgbw record --outputs``) are skipped
        (read them with :meth:`iter_raw`)."""
        for index, key, payload in self.iter_raw():
            if keys.is_output(key):
                continue
            try:
                msg = check_input(self.site, key, payload)
            except PayloadError as exc:
                raise RecordingError(f"{self.directory / STREAM}: record {index}: {exc}") from None
            yield index, key, msg

    # -- truth ----------------------------------------------------------------------------------
    def truth_rows(self) -> Iterator[TruthRow]:
        """Yield the rows of ``truth.csv``; a malformed row raises RecordingError."""
        path = self.directory / TRUTH
        if not path.is_file():
            raise RecordingError(f"{self.directory}: {TRUTH} is missing (no ground truth)")
        with open(path, "rb") as f:
            reader = csv.reader(_text_lines(path, f))
            header = next(reader, None)
            if header is None or tuple(h.strip() for h in header) != TRUTH_HEADER:
                raise RecordingError(
                    f"{path}: header: expected {','.join(TRUTH_HEADER)}, got "
                    f"{','.join(header) if header else 'nothing'}"
                )
            last_t: int | None = None
            for row in reader:
                line = reader.line_num
                if len(row) != 5:
                    raise RecordingError(f"{path}: line {line}: expected 5 fields, got {len(row)}")
                where = f"{path}: line {line}"
                t = _int_cell(where, "t", row[0], "UNIX ms")
                person = _int_cell(where, "person", row[1], "a person id")
                x = _float_cell(where, "x", row[2])
                y = _float_cell(where, "y", row[3])
                if last_t is not None and t < last_t:
                    raise RecordingError(f"{path}: line {line}: t={t} before t={last_t}")
                last_t = t
                yield TruthRow(t, person, x, y, row[4].strip() or None, line)

    def truth_frames(self) -> Iterator[TruthFrame]:
        """Yield the truth grouped by frame time, in time order."""
        for t, group in groupby(self.truth_rows(), key=lambda r: r.t):
            rows = list(group)
            yield TruthFrame(
                t=t,
                person=np.array([r.person for r in rows], dtype=np.int64),
                xy=np.array([[r.x, r.y] for r in rows], dtype=float).reshape(-1, 2),
                device=tuple(r.device for r in rows),
                line=rows[0].line,
            )


def _kind(value: object) -> str:
    """The msgpack type of a decoded value, for error messages."""
    if isinstance(value, bytes):
        return "bin"
    if isinstance(value, list | tuple):
        return "array"
    return {"dict": "map", "NoneType": "nil"}.get(type(value).__name__, type(value).__name__)


def _int_cell(where: str, column: str, cell: str, what: str) -> int:
    try:
        return int(cell)
    except ValueError:
        raise RecordingError(
            f"{where}: invalid literal for {column}: expected an integer ({what}), got {cell!r}"
        ) from None


def _float_cell(where: str, column: str, cell: str) -> float:
    try:
        v = float(cell)
    except ValueError:
        raise RecordingError(f"{where}: {column}: expected a number (m), got {cell!r}") from None
    if not math.isfinite(v):
        raise RecordingError(f"{where}: x, y must be finite numbers (m), got {column} = {cell!r}")
    return v


def _text_lines(path: Path, f: IO[bytes]) -> Iterator[str]:
    """The lines of a UTF-8 file (a leading byte-order mark is skipped), line ends kept for
    :mod:`csv`; bytes that are not UTF-8 raise RecordingError naming the line."""
    for n, raw in enumerate(f, start=1):
        try:
            yield raw.decode("utf-8-sig" if n == 1 else "utf-8")
        except UnicodeDecodeError as exc:
            raise RecordingError(
                f"{path}: line {n}: expected UTF-8 text, got byte 0x{raw[exc.start]:02x} at "
                f"column {exc.start + 1} ({exc.reason})"
            ) from None


def check_input(site: Site, key: str, payload: dict[str, Any]) -> Message:
    """The decoded input record ``(key, payload)`` of a recording of ``site``, checked as
    :meth:`Recording.messages` reads it (the key's site, kind and name, the payload's layout,
    a mask of the size of its camera in the site), or PayloadError with the reason. The
    recorder writes only what passes (``serve/record.py``)."""
    parsed = keys.parse_input(key)
    if parsed.site != site.site:
        raise PayloadError(f"key: site {parsed.site!r} is not this recording's {site.site!r}")
    msg = codec.decode(parsed.kind, payload)
    if isinstance(msg, codec.FgFrame):
        if msg.camera != parsed.name:
            raise PayloadError(f"camera: {msg.camera!r} does not match the key {key!r}")
        cams = {c.id: c for c in site.cameras}
        cam = cams.get(msg.camera)
        if cam is not None and (msg.height, msg.width) != (cam.height, cam.width):
            raise PayloadError(
                f"width, height: expected {cam.width}×{cam.height} (camera {msg.camera!r} of the "
                f"site), got {msg.width}×{msg.height}"
            )
    elif msg.device != parsed.name:
        raise PayloadError(f"device: {msg.device!r} does not match the key {key!r}")
    return msg


def open_recording(directory: str | Path) -> Recording:
    return Recording(directory)
