"""Writing recordings, format ``rgbw.recording/1`` (``docs/recording.md``)."""

from __future__ import annotations

import csv
from pathlib import Path
from types import TracebackType
from typing import IO, Any

import msgpack

from rgbw_service.errors import RecordingError
from rgbw_service.site.model import Site
from rgbw_service.wire import codec, keys
from rgbw_service.wire.codec import Message

STREAM = "stream.msgpack"
TRUTH = "truth.csv"
SITE = "site.json"
TRUTH_HEADER = ("t", "person", "x", "y", "device")


class RecordingWriter:
    """Write a recording directory: ``site.json``, ``stream.msgpack`` and ``truth.csv``.

    Records must come in non-decreasing capture time ``t``; anything else raises
    :class:`RecordingError` rather than writing a file other readers would reject. Use as a
    context manager; files are flushed and closed on exit.
    """

    def __init__(self, directory: str | Path, site: Site, *, truth: bool = True) -> None:
        self.directory = Path(directory)
        self.site = site
        self.directory.mkdir(parents=True, exist_ok=True)
        (self.directory / SITE).write_text(site.to_json(), encoding="utf-8")
        self._stream: IO[bytes] = open(self.directory / STREAM, "wb")  # noqa: SIM115
        self._packer = msgpack.Packer(use_bin_type=True)
        self._truth_file: IO[str] | None = None
        self._truth: Any = None
        if truth:
            self._truth_file = open(self.directory / TRUTH, "w", newline="", encoding="utf-8")  # noqa: SIM115
            self._truth = csv.writer(self._truth_file, lineterminator="\n")
            self._truth.writerow(TRUTH_HEADER)
        self._last_t: int | None = None
        self._last_truth_t: int | None = None
        self.records = 0

    # -- stream ---------------------------------------------------------------------------------
    def _check_time(self, t: int) -> None:
        if self._last_t is not None and t < self._last_t:
            raise RecordingError(
                f"record {self.records}: capture time {t} is before the previous record's "
                f"{self._last_t}; stream.msgpack must be in non-decreasing time"
            )
        self._last_t = t

    def write(self, msg: Message) -> None:
        """Append a decoded message under its key expression."""
        if isinstance(msg, codec.FgFrame):
            key = keys.fg(self.site.site, msg.camera)
        else:
            key = keys.rss(self.site.site, msg.device)
        self.write_payload(key, codec.payload_of(msg))

    def write_payload(self, key: str, payload: dict[str, Any]) -> None:
        """Append ``[key, payload]`` where payload is an (unpacked) wire map."""
        self._check_time(int(payload["t"]))
        self._stream.write(self._packer.pack([key, payload]))
        self.records += 1

    def write_raw(self, key: str, t: int, payload: bytes) -> None:
        """Append ``[key, payload]`` with the payload's wire bytes copied verbatim.

        This is what the live recorder uses, so that replay → record is byte for byte.
        """
        self._check_time(int(t))
        self._stream.write(b"\x92" + self._packer.pack(key) + payload)
        self.records += 1

    # -- truth ----------------------------------------------------------------------------------
    def write_truth(self, t: int, person: int, x: float, y: float, device: str | None) -> None:
        """One row of ``truth.csv``: person ``person`` stands at (x, y) at frame time ``t``."""
        if self._truth is None:
            raise RecordingError("this writer was opened with truth=False")
        if self._last_truth_t is not None and t < self._last_truth_t:
            raise RecordingError(f"truth.csv: time {t} before {self._last_truth_t}")
        self._last_truth_t = t
        self._truth.writerow([t, person, f"{x:.4f}", f"{y:.4f}", device or ""])

    # -- lifetime -------------------------------------------------------------------------------
    def close(self) -> None:
        self._stream.close()
        if self._truth_file is not None:
            self._truth_file.close()

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
