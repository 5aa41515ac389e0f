"""Stop a command on SIGINT / SIGTERM without taking a lock in the signal handler.

Python runs a signal handler in the main thread, between two bytecodes of whatever that thread
was doing. A handler that calls ``threading.Event.set()`` takes the event's internal lock; when
the signal comes while the main thread itself holds that lock (inside ``Event.wait`` or
``Event.clear``, which the daemons' loops call many times a second), the handler waits for a
lock that its own thread will never release, and the process no longer stops: systemd then
kills it after its stop timeout, so the Zenoh session, the presence token and a recorder's
reorder buffer are never closed.

:func:`stop_on_signals` keeps the handler empty. The interpreter's C-level handler writes the
signal number to a wakeup socket (``signal.set_wakeup_fd``, as asyncio does); a watcher thread
reads it and sets the event from an ordinary thread, where waiting for the lock is harmless.
"""

from __future__ import annotations

import signal
import socket
import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from types import FrameType

STOP_SIGNALS: tuple[signal.Signals, ...] = (signal.SIGINT, signal.SIGTERM)


def _nothing(_sig: int, _frame: FrameType | None) -> None:
    """The Python-level handler: the wakeup socket does the work."""


@contextmanager
def stop_on_signals(
    stop: threading.Event, signals: Sequence[signal.Signals] = STOP_SIGNALS
) -> Iterator[None]:
    """Set ``stop`` when one of ``signals`` arrives, for the duration of the block.

    Only the main thread may install signal handlers: called from another thread (a test that
    runs a command in a thread and sets ``stop`` itself), this does nothing. The previous
    handlers and wakeup fd are restored on exit.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    wanted = {int(s) for s in signals}
    reader, writer = socket.socketpair()
    writer.setblocking(False)  # set_wakeup_fd needs a non-blocking fd

    def watch() -> None:
        while True:
            try:
                data = reader.recv(64)
            except OSError:
                return
            if not data:  # the writer was closed: the block has ended
                return
            if wanted.intersection(data):
                stop.set()

    old_fd = signal.set_wakeup_fd(writer.fileno(), warn_on_full_buffer=False)
    old_handlers = {s: signal.signal(s, _nothing) for s in signals}
    watcher = threading.Thread(target=watch, name="rgbw-signals", daemon=True)
    watcher.start()
    try:
        yield
    finally:
        for s, handler in old_handlers.items():
            signal.signal(s, signal.SIG_DFL if handler is None else handler)
        signal.set_wakeup_fd(old_fd)
        writer.close()
        watcher.join(timeout=1)
        reader.close()
