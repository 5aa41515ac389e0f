"""The demo's console view: one block of lines updated in place on a terminal, and a plain
line every few seconds otherwise (CI logs, pipes)."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class LiveView:
    def __init__(self, stream: TextIO | None = None, *, every_s: float = 2.0) -> None:
        self.stream = stream or sys.stdout
        self.tty = self.stream.isatty()
        self.every_s = every_s
        self._last = 0.0
        self._lines = 0

    def show(self, lines: list[str], *, force: bool = False) -> None:
        now = time.monotonic()
        if self.tty:
            if now - self._last < 0.2 and not force:
                return
            if self._lines:
                self.stream.write(f"\x1b[{self._lines}F")
            for ln in lines:
                self.stream.write("\x1b[2K" + ln + "\n")
            self._lines = len(lines)
        else:
            if now - self._last < self.every_s and not force:
                return
            self.stream.write(" | ".join(lines) + "\n")
        self._last = now
        self.stream.flush()
