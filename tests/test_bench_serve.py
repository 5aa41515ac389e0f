"""Helpers of ``rgbw bench serve`` that read a process's CPU time from /proc."""

from __future__ import annotations

import os
import time

from rgbw_service.bench.serve import cpu_seconds, thread_cpu


def test_cpu_of_this_process_and_its_threads() -> None:
    end = time.process_time() + 0.05
    while time.process_time() < end:
        pass
    total = cpu_seconds(os.getpid())
    by_name = thread_cpu(os.getpid())
    assert total >= 0.05 and by_name and all(v >= 0 for v in by_name.values())
    # the threads' sum is the process's total, to the clock tick
    assert abs(sum(by_name.values()) - total) <= 0.05 + len(by_name) / os.sysconf("SC_CLK_TCK")


def test_a_process_that_is_gone_gives_nan_and_nothing() -> None:
    gone = 2**22 + 12345  # above the default pid_max
    assert cpu_seconds(gone) != cpu_seconds(gone)  # NaN
    assert thread_cpu(gone) == {}
