"""``rgbw record``: write what travels on the bus as a recording.

Messages arrive out of order; a recording must be in non-decreasing capture time. The recorder
keeps a reorder buffer of ``reorder_ms`` (by capture time) and writes records in time order,
copying the wire bytes verbatim (so replay → record gives back the same stream). A message older
than what was already written is counted as ``late`` and logged, never written out of order; a
payload without an integer ``t`` is counted as ``invalid``.

:func:`prepare_output` guards the recording directory: an existing non-empty directory is
refused unless ``force``, and ``force`` replaces only a recording, never other files.
"""

from __future__ import annotations

import heapq
import logging
from collections import Counter
from pathlib import Path

from rgbw_service.errors import InputError, PayloadError
from rgbw_service.recording.writer import SITE, STREAM, TRUTH, RecordingWriter
from rgbw_service.site.model import Site
from rgbw_service.wire.codec import unpack

log = logging.getLogger(__name__)

RECORDING_FILES = (SITE, STREAM, TRUTH, "meta.json")
"""The files of a recording (``docs/recording.md``; ``meta.json`` is the simulator's): what
``force`` removes from an existing output directory."""


def prepare_output(directory: str | Path, *, force: bool = False, flag: str = "-o") -> Path:
    """Check that ``directory`` can take a new recording, then clear it (see
    :func:`check_output`): the files of an old recording are removed."""
    for e in check_output(directory, force=force, flag=flag):
        e.unlink()
    return Path(directory)


def check_output(directory: str | Path, *, force: bool = False, flag: str = "-o") -> list[Path]:
    """Check that ``directory`` can take a new recording, before anything is recorded; return
    the files an old recording left there, for the caller to remove once recording can start
    (so that a session that cannot open loses nothing).

    A path that does not exist or an empty directory is fine. A file is refused. A non-empty
    directory is refused unless ``force``; with ``force`` it must hold only the files of a
    recording (:data:`RECORDING_FILES`), which are to be removed, so that nothing of the old
    recording (its ``truth.csv``, the simulator's ``meta.json``) survives next to the new
    stream. A directory holding anything else is refused even with ``force``: those files are
    not ours to delete. Problems raise :class:`InputError` naming ``flag``.
    """
    out = Path(directory)
    if out.exists() and not out.is_dir():
        raise InputError(f"{flag} {out}: exists and is not a directory (expected a directory)")
    if not out.is_dir():
        return []
    entries = sorted(out.iterdir())
    if not entries:
        return []
    if not force:
        raise InputError(
            f"{flag} {out}: the directory exists and is not empty; pass --force to replace "
            "the recording in it"
        )
    foreign = [e.name for e in entries if e.name not in RECORDING_FILES or not e.is_file()]
    if foreign:
        shown = ", ".join(foreign[:5]) + (
            f" and {len(foreign) - 5} more" if len(foreign) > 5 else ""
        )
        raise InputError(
            f"{flag} {out}: holds files that are not part of a recording ({shown}); "
            "--force replaces only a recording's files: choose another directory or remove them"
        )
    return entries


class Recorder:
    """Reorder and write bus messages into a recording directory (no truth file)."""

    def __init__(self, directory: str | Path, site: Site, *, reorder_ms: int = 2000) -> None:
        if reorder_ms < 0:
            raise InputError(f"reorder_ms: expected 0 or more ms, got {reorder_ms}")
        self.writer = RecordingWriter(directory, site, truth=False)
        self.reorder_ms = reorder_ms
        self.counters: Counter[str] = Counter()
        self._heap: list[tuple[int, int, str, bytes]] = []
        self._seq = 0
        self._written_t: int | None = None
        self._newest_t: int | None = None

    def add(self, key: str, payload: bytes) -> None:
        try:
            p = unpack(payload)
            t = p.get("t") if isinstance(p, dict) else None
            if not isinstance(t, int) or isinstance(t, bool):
                raise PayloadError("t: expected an integer")
        except PayloadError as exc:
            self.counters["invalid"] += 1
            log.warning("not recorded (%s): %s", key, exc)
            return
        if self._written_t is not None and t < self._written_t:
            self.counters["late"] += 1
            log.warning(
                "not recorded: %s at t=%d is older than the written t=%d", key, t, self._written_t
            )
            return
        self._seq += 1
        heapq.heappush(self._heap, (t, self._seq, key, payload))
        self._newest_t = t if self._newest_t is None else max(self._newest_t, t)
        self._flush(self._newest_t - self.reorder_ms)

    def _flush(self, upto: float) -> None:
        while self._heap and self._heap[0][0] <= upto:
            t, _, key, payload = heapq.heappop(self._heap)
            self.writer.write_raw(key, t, payload)
            self._written_t = t
            self.counters["written"] += 1

    def close(self) -> None:
        self._flush(float("inf"))
        self.writer.close()
