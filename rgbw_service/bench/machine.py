"""What machine a benchmark ran on: printed beside every figure."""

from __future__ import annotations

import math
import os
import platform
from pathlib import Path

from rgbw_service.jsonout import dumps as dumps


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def machine_info() -> dict[str, str | int]:
    """Platform, CPU model, core count and the BLAS-relevant environment."""
    info: dict[str, str | int] = {
        "platform": platform.platform(),
        "python": platform.python_version(),
        "cpu": cpu_model(),
        "cores": os.cpu_count() or 0,
    }
    for var in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE", "OMP_NUM_THREADS"):
        if var in os.environ:
            info[var] = os.environ[var]
    return info


def machine_line() -> str:
    m = machine_info()
    return f"machine: {m['cpu']}, {m['cores']} cores, {m['platform']}, Python {m['python']}"


def load_average() -> list[float]:
    """The machine's 1, 5 and 15 min load averages (other jobs included: the machines are
    shared)."""
    return [round(x, 2) for x in os.getloadavg()]


def load_line(start: list[float], end: list[float]) -> str:
    """The 1 min load average at the start and end of a run, against the core count."""
    return (
        f"load average {start[0]:.1f} → {end[0]:.1f} on {os.cpu_count() or 0} cores "
        "(other jobs included: the wall clock counts their time)"
    )


def ratio(num: float, den: float) -> float | None:
    """``num / den`` (e.g. a baseline's time over the measured one: how many times faster),
    None when undefined (no data, or a zero time)."""
    if not (math.isfinite(num) and math.isfinite(den)) or den <= 0:
        return None
    return num / den


def rss_mb(pid: int | None = None) -> float:
    """Resident memory of a process (this one by default), MiB, from /proc."""
    path = Path(f"/proc/{pid or os.getpid()}/status")
    try:
        for line in path.read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")
