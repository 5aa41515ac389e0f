"""The daemons of ``rgbw bench serve`` as processes: starting ``rgbw-serve`` on loopback,
waiting for its liveliness token, and the CPU time it and its threads used (from /proc, Linux)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from rgbw_service.errors import RgbwError
from rgbw_service.transport import free_port


def cpu_seconds(pid: int) -> float:
    """CPU time (user + system) a process has used so far, seconds, from /proc (NaN if gone)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return float("nan")
    fields = stat.rsplit(")", 1)[1].split()  # after "pid (comm)": state is fields[0]
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def thread_cpu(pid: int) -> dict[str, float]:
    """CPU seconds used so far by the threads of a process, summed by thread name (``comm``:
    Zenoh's runtimes name theirs, e.g. ``rx-0``, ``net-0``; Python's threads are all named after
    the interpreter here, main thread included); empty if the process is gone."""
    out: dict[str, float] = {}
    tick = os.sysconf("SC_CLK_TCK")
    try:
        tasks = list(Path(f"/proc/{pid}/task").iterdir())
    except OSError:
        return out
    for task in tasks:
        try:
            stat = (task / "stat").read_text()
        except OSError:
            continue
        head, tail = stat.rsplit(")", 1)
        name = head.split("(", 1)[1]
        f = tail.split()
        out[name] = out.get(name, 0.0) + (int(f[11]) + int(f[12])) / tick
    return out


def start_daemon(
    site: Path,
    model: Path,
    *,
    method: str,
    ident: str,
    wait_ms: int,
    ports: list[int],
    fixed_wait: bool,
    self_calibration: bool = True,
) -> subprocess.Popen[bytes]:
    cmd = [
        sys.executable,
        "-m",
        "rgbw_service.cli.serve",
        "--site",
        str(site),
        "--model",
        str(model),
        "--method",
        method,
        "--id",
        ident,
        "--wait-ms",
        str(wait_ms),
        "--listen",
        f"tcp/127.0.0.1:{free_port()}",
        "--no-multicast-scouting",
        *(["--fixed-wait"] if fixed_wait else []),
        *([] if self_calibration else ["--no-self-calibration"]),
    ]
    for p in ports:
        cmd += ["--connect", f"tcp/127.0.0.1:{p}"]
    return subprocess.Popen(cmd, env=dict(os.environ))


ALIVE_TIMEOUT_S = 300.0
"""How long a daemon may take to announce itself (building and warming up its engine)."""


def wait_alive(alive: Any, daemon: subprocess.Popen[bytes], k: int) -> None:
    """Wait for camera ``k``'s daemon's liveliness token; refuse one that exited or hangs."""
    deadline = time.monotonic() + ALIVE_TIMEOUT_S
    while alive.try_recv() is None:
        code = daemon.poll()
        if code is not None:
            raise RgbwError(
                f"rgbw-serve of camera {k} exited with code {code} before it announced "
                "itself (its error is above)"
            )
        if time.monotonic() > deadline:
            raise RgbwError(
                f"rgbw-serve of camera {k} did not announce itself within {ALIVE_TIMEOUT_S:g} s"
            )
        time.sleep(0.05)
