"""Guarding a recording's output directory (``rgbw record -o``, ``rgbw simulate -o``).

An existing non-empty directory is refused unless ``force``, and ``force`` replaces only a
recording, never other files.
"""

from __future__ import annotations

from collections.abc import Collection
from pathlib import Path

from rgbw_service.errors import InputError
from rgbw_service.recording.writer import SITE, STREAM, TRUTH

RECORDING_FILES = (SITE, STREAM, TRUTH, "meta.json")
"""The files of a recording (``docs/recording.md``; ``meta.json`` is the simulator's): what
``force`` removes from an existing output directory."""


def prepare_output(directory: str | Path, *, force: bool = False, flag: str = "-o") -> Path:
    """Check that ``directory`` can take a new recording, then clear it (see
    :func:`check_output`): the files of an old recording are removed."""
    for e in check_output(directory, force=force, flag=flag):
        e.unlink()
    return Path(directory)


def check_output(
    directory: str | Path,
    *,
    force: bool = False,
    flag: str = "-o",
    also: Collection[str] = (),
) -> list[Path]:
    """Check that ``directory`` can take a new recording, before anything is recorded; return
    the files an old recording left there, for the caller to remove once recording can start
    (so that a session that cannot open loses nothing).

    A path that does not exist or an empty directory is fine. A file is refused. A non-empty
    directory is refused unless ``force``; with ``force`` it must hold only the files of a
    recording (:data:`RECORDING_FILES`), which are to be removed, so that nothing of the old
    recording (its ``truth.csv``, the simulator's ``meta.json``) survives next to the new
    stream. A directory holding anything else is refused even with ``force``: those files are
    not ours to delete, except the names in ``also`` (files the same command is about to
    write again, e.g. ``rgbw simulate --video``). Problems raise :class:`InputError` naming
    ``flag``.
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
    ours = {*RECORDING_FILES, *also}
    foreign = [e.name for e in entries if e.name not in ours or not e.is_file()]
    if foreign:
        shown = ", ".join(foreign[:5]) + (
            f" and {len(foreign) - 5} more" if len(foreign) > 5 else ""
        )
        raise InputError(
            f"{flag} {out}: holds files that are not part of a recording ({shown}); "
            "--force replaces only a recording's files: choose another directory or remove them"
        )
    return entries
