"""SIGINT / SIGTERM stop the daemons also when they arrive while the main thread holds the stop
event's lock (rgbw_service.cli.signals): a handler that set the event itself waited forever."""

from __future__ import annotations

import subprocess
import sys
import textwrap

# The main thread holds the event's internal lock, as inside Event.wait / Event.clear, when
# SIGTERM comes; the handler runs at the next bytecode, in that same thread.
_SCRIPT = textwrap.dedent(
    """
    import os, signal, threading, time
    from rgbw_service.cli.signals import stop_on_signals

    stop = threading.Event()
    HANDLER_SETS_EVENT = {old}

    def body():
        with stop._cond:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.2)
        print("set" if stop.wait(5) else "not set", flush=True)

    if HANDLER_SETS_EVENT:
        signal.signal(signal.SIGTERM, lambda *_: stop.set())
        body()
    else:
        with stop_on_signals(stop):
            body()
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL, "handler not restored"
    """
)


def _run(old: bool) -> subprocess.CompletedProcess[str] | None:
    try:
        return subprocess.run(
            [sys.executable, "-c", _SCRIPT.format(old=old)],
            capture_output=True,
            text=True,
            timeout=3 if old else 30,  # a hung process stays hung: 3 s show it
        )
    except subprocess.TimeoutExpired:
        return None


def test_a_signal_while_the_main_thread_holds_the_event_lock_still_stops() -> None:
    done = _run(old=False)
    assert done is not None, "the process hung: the signal handler deadlocked"
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "set"


def test_the_former_handler_deadlocks_there() -> None:
    # the hazard the helper removes (so the test above can fail): a handler calling set()
    assert _run(old=True) is None


def test_outside_the_main_thread_it_installs_nothing() -> None:
    import signal
    import threading

    from rgbw_service.cli.signals import stop_on_signals

    before = signal.getsignal(signal.SIGTERM)
    seen: list[object] = []

    def in_thread() -> None:
        with stop_on_signals(threading.Event()):
            seen.append(signal.getsignal(signal.SIGTERM))

    th = threading.Thread(target=in_thread)
    th.start()
    th.join()
    assert seen == [before]
