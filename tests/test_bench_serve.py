"""Helpers of ``rgbw bench serve`` that read a process's CPU time from /proc."""

from __future__ import annotations

import os
import time

from rgbw_service.bench.procs import cpu_seconds, thread_cpu


def test_cpu_of_this_process_and_its_threads() -> None:
    end = time.process_time() + 0.05
    while time.process_time() < end:
        pass
    total = cpu_seconds(os.getpid())
    by_name = thread_cpu(os.getpid())
    assert total >= 0.05 and by_name and all(v >= 0 for v in by_name.values())
    # the live threads' sum is at most the process's total, to the clock tick (threads that
    # ended, e.g. earlier tests' Zenoh runtimes, count in the total only), and holds the
    # 50 ms this thread just spent
    tick = len(by_name) / os.sysconf("SC_CLK_TCK")
    assert 0.05 - tick <= sum(by_name.values()) <= total + tick


def test_a_process_that_is_gone_gives_nan_and_nothing() -> None:
    gone = 2**22 + 12345  # above the default pid_max
    assert cpu_seconds(gone) != cpu_seconds(gone)  # NaN
    assert thread_cpu(gone) == {}
