"""Checks of the files a command is about to write, before it does any work."""

from __future__ import annotations

import os
from pathlib import Path

from rgbw_service.errors import InputError


def check_file_to_write(path: Path, flag: str, what: str = "a file") -> Path:
    """``path`` as a file to write: not a directory, in a directory that exists and is
    writable; otherwise InputError naming ``flag`` (``what``: the file, in words)."""
    if path.is_dir():
        raise InputError(f"{flag} {path}: is a directory (expected {what} to write)")
    parent = path.parent
    if not parent.is_dir():
        raise InputError(f"{flag} {path}: the directory {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"{flag} {path}: the directory {parent} is not writable")
    return path


def check_out(path: str | Path, *, force: bool, flag: str = "--out", what: str = "a file") -> Path:
    """``path`` as a file to write: its directory exists, and it is new unless ``force``
    (``rgbw site init --out``, ``rgbw calibrate -o``; ``what``: the file, in words)."""
    out = check_file_to_write(Path(path), flag, what)
    if out.exists() and not force:
        raise InputError(f"{flag} {out}: the file exists; pass --force to overwrite it")
    return out
