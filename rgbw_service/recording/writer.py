"""Writing recordings, format ``rgbw.recording/1`` (``docs/recording.md``)."""

from __future__ import annotations

import contextlib
import csv
import io
import os
import stat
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

_FLUSH_BYTES = io.DEFAULT_BUFFER_SIZE
"""Records go to ``stream.msgpack`` in writes of about this many bytes (as a buffered file's)."""


def reason(exc: OSError) -> str:
    """The cause of a failed file operation, in words (``No space left on device``)."""
    return exc.strerror or str(exc)


def write_atomically(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` (through a symbolic link, to its target) by way of a
    temporary file in the same directory, flushed to the disk and renamed over ``path``: the
    file holds its old content or the new one, never a part. A failure (a full disk, a
    directory that cannot be written) removes the temporary file and raises the OSError.
    An existing file's permission bits are kept."""
    target = Path(os.path.realpath(path))
    tmp = target.with_name(f"{target.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        with contextlib.suppress(OSError):  # a new file, or one we may not read
            os.chmod(tmp, stat.S_IMODE(os.stat(target).st_mode))
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        raise


class RecordingWriter:
    """Write a recording directory: ``site.json``, ``stream.msgpack`` and ``truth.csv``.

    Records must come in non-decreasing capture time ``t``; anything else raises
    :class:`RecordingError` rather than writing a file other readers would reject. Use as a
    context manager; files are flushed and closed on exit.

    A write that fails (a full disk, a disk gone read-only), or a ``stream.msgpack`` removed
    while it is written, raises :class:`RecordingError` naming the file and the cause, from the
    write that meets it or from :meth:`close`. ``stream.msgpack`` is then cut back to its whole
    records, so that it stays readable; :attr:`records` is how many it keeps, and every later
    write raises the same error. A ``truth.csv`` that fails is not cut (the simulator removes
    such a recording whole).
    """

    def __init__(self, directory: str | Path, site: Site, *, truth: bool = True) -> None:
        self.directory = Path(directory)
        self.site = site
        self.directory.mkdir(parents=True, exist_ok=True)
        (self.directory / SITE).write_text(site.to_json(), encoding="utf-8")
        self._stream: IO[bytes] = open(self.directory / STREAM, "wb", buffering=0)  # noqa: SIM115
        self._pending: list[bytes] = []  # packed records not yet written to the file
        self._pending_bytes = 0
        self._size = 0  # bytes of whole records in the file
        self._failed: RecordingError | None = None
        self._packer = msgpack.Packer(use_bin_type=True)
        self._truth_file: IO[str] | None = None
        self._truth: Any = None
        self._truth_failed = False
        if truth:
            self._truth_file = open(self.directory / TRUTH, "w", newline="", encoding="utf-8")  # noqa: SIM115
            self._truth = csv.writer(self._truth_file, lineterminator="\n")
            self._truth_row(TRUTH_HEADER)
        self._last_t: int | None = None
        self._last_truth_t: int | None = None
        self.records = 0
        """Records taken; after a failed write, the records ``stream.msgpack`` keeps whole."""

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
        self._append(self._packer.pack([key, payload]))

    def write_raw(self, key: str, t: int, payload: bytes) -> None:
        """Append ``[key, payload]`` with the payload's wire bytes copied verbatim.

        This is what the live recorder uses, so that replay → record is byte for byte.
        """
        self._check_time(int(t))
        self._append(b"\x92" + self._packer.pack(key) + payload)

    def _append(self, record: bytes) -> None:
        if self._failed is not None:
            raise self._failed
        self._pending.append(record)
        self._pending_bytes += len(record)
        self.records += 1
        if self._pending_bytes >= _FLUSH_BYTES:
            self._write_pending()

    def _write_pending(self) -> None:
        """Write the pending records to the file (see the class docstring for a failure)."""
        path = self.directory / STREAM
        data = memoryview(b"".join(self._pending))
        done = 0
        try:
            while done < len(data):
                done += self._stream.write(data[done:]) or 0
            removed = os.fstat(self._stream.fileno()).st_nlink == 0
        except OSError as exc:
            problem = self._cut(done)
            self._failed = RecordingError(
                f"{path}: cannot write: {reason(exc)}; the file keeps the {self.records} "
                f"records before, whole{problem}"
            )
            raise self._failed from None
        self._pending.clear()
        self._pending_bytes = 0
        self._size += done
        if removed:  # its records went to a file no one can open
            self.records = 0
            self._failed = RecordingError(
                f"{path}: the file was removed while it was written: the records written to "
                "it are lost"
            )
            raise self._failed

    def _cut(self, done: int) -> str:
        """After ``done`` bytes of the pending records were written: keep the whole records in
        the file and cut off the rest; returns what went wrong with that, in words, or ``""``."""
        whole = kept = 0
        for record in self._pending:
            if whole + len(record) > done:
                break
            whole += len(record)
            kept += 1
        self.records -= len(self._pending) - kept
        self._size += whole
        self._pending.clear()
        self._pending_bytes = 0
        try:
            os.ftruncate(self._stream.fileno(), self._size)
        except OSError as exc:
            return (
                f" (cutting off the partial record after them failed too: {reason(exc)}; "
                "readers name the byte to cut the file at)"
            )
        return ""

    # -- truth ----------------------------------------------------------------------------------
    def write_truth(self, t: int, person: int, x: float, y: float, device: str | None) -> None:
        """One row of ``truth.csv``: person ``person`` stands at (x, y) at frame time ``t``."""
        if self._truth is None:
            raise RecordingError("this writer was opened with truth=False")
        if self._last_truth_t is not None and t < self._last_truth_t:
            raise RecordingError(f"truth.csv: time {t} before {self._last_truth_t}")
        self._last_truth_t = t
        self._truth_row([t, person, f"{x:.4f}", f"{y:.4f}", device or ""])

    def _truth_row(self, row: Any) -> None:
        try:
            self._truth.writerow(row)
        except OSError as exc:
            raise self._truth_error(exc) from None

    def _truth_error(self, exc: OSError) -> RecordingError:
        self._truth_failed = True
        return RecordingError(f"{self.directory / TRUTH}: cannot write: {reason(exc)}")

    # -- lifetime -------------------------------------------------------------------------------
    def close(self) -> None:
        """Write what is pending and close the files (a failure raises RecordingError)."""
        if self._stream.closed:
            return
        try:
            if self._failed is None:
                self._write_pending()
        finally:
            self._stream.close()
            if self._truth_file is not None:
                try:
                    self._truth_file.close()  # closed also when its last write fails
                except OSError as exc:
                    if not self._truth_failed:  # (else raised already)
                        raise self._truth_error(exc) from None

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
