"""``bench/bridge_load.py``: bad flags refused up front, and its same-run baseline (functional
checks only: no timing is asserted)."""

from __future__ import annotations

import pytest
from test_bridge_load import load_bench


@pytest.mark.parametrize(
    ("argv", "lines"),
    [
        (["--devices", "0"], ["--devices: expected a number of phones ≥ 1, got 0"]),
        (["--connections", "0"], ["--connections: expected a number of HTTP connections ≥ 1"]),
        (["--samples", "0", "--requests", "-1"], ["--requests: ", "--samples: "]),
        (["--samples", "5000"], ["--samples: expected at most the bridge's max_samples (1000)"]),
    ],
)
def test_bad_flags_exit_2_before_anything_starts(
    argv: list[str],
    lines: list[str],
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    bench = load_bench()

    def refuse(**_: int) -> None:
        raise AssertionError("the load ran before the flags were checked")

    monkeypatch.setattr(bench, "run", refuse)
    monkeypatch.setattr(bench, "run_baseline", refuse)
    with pytest.raises(SystemExit) as exc:
        bench.main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == len(lines)
    for got, want in zip(sorted(err), sorted(lines), strict=True):
        assert got.startswith(f"bridge_load.py: error: {want}")


def test_the_baseline_takes_the_same_load() -> None:
    bench = load_bench()
    b = bench.run_baseline(devices=2, requests=3, samples=4, connections=2)
    assert b.http_accepted == 2 * 3 * 4
    assert b.seconds > 0 and b.p99_ms >= b.p50_ms > 0


def test_main_prints_the_ratio_the_machine_and_the_load(
    capsys: pytest.CaptureFixture[str],
) -> None:
    bench = load_bench()
    bench.main(["--devices", "2", "--requests", "2", "--samples", "2", "--connections", "2"])
    out = capsys.readouterr().out
    assert "bridge / baseline: throughput " in out and "baseline         : bare uvicorn" in out
    assert "Python" in out and "load average     : " in out
    assert "Zenoh received   : 8 (lost 0, duplicated 0)" in out
