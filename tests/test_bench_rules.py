"""The benchmarks follow the project's rule (functional checks only: no timing is asserted).

Bad flags are refused (exit 2, the flag named) before any scene is simulated; ``--json`` is
strict JSON; every benchmark reports a baseline measured in the same run, the ratio to it, the
machine and its load; a cached scene is reused only for the settings it was made with.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rgbw_service.bench import serve as serve_bench
from rgbw_service.bench import serve_scene
from rgbw_service.bench.machine import dumps, ratio
from rgbw_service.bench.procs import wait_alive
from rgbw_service.bench.rings import frame_rings, uncached_device_image
from rgbw_service.bench.track import run_bench as run_track
from rgbw_service.cli.main import main
from rgbw_service.errors import RgbwError
from rgbw_service.radio.rings import RingRasterizer
from rgbw_service.site.default import default_site
from rgbw_service.site.grid import GroundGrid


def _strict(text: str) -> Any:
    def refuse(constant: str) -> None:
        raise AssertionError(f"not strict JSON: {constant}")

    return json.loads(text, parse_constant=refuse)


@pytest.fixture
def no_scene(monkeypatch: pytest.MonkeyPatch) -> None:
    """Simulating a scene is the long work that bad flags must not reach."""

    def refuse(*_: object, **__: object) -> None:
        raise AssertionError("the scene was prepared before the flags were checked")

    monkeypatch.setattr(serve_bench, "prepare", refuse)


@pytest.mark.parametrize(
    ("argv", "flag"),
    [
        (["serve", "--method", "bogus"], "--method"),
        (["serve", "--people", "0"], "--people"),
        (["serve", "--people", "61"], "--people"),
        (["serve", "--devices", "3"], "--devices"),  # fewer than the 12 people's phones
        (["serve", "--outsiders", "-1"], "--outsiders"),
        (["serve", "--devices", "20", "--outsiders", "10"], "--devices"),  # < 12 + 10
        (["serve", "--seconds", "0"], "--seconds"),
        (["serve", "--seconds", "nan"], "--seconds"),
        (["serve", "--wait-ms", "-1"], "--wait-ms"),
        (["serve", "--cameras", "0"], "--cameras"),
        (["serve", "--minutes", "0"], "--minutes"),
        (["serve", "--seed", "-1"], "--seed"),
        (["gil", "--rate", "0"], "--rate"),
        (["gil", "--seconds", "0"], "--seconds"),
        (["gil", "--method", "bogus"], "--method"),
        (["localize", "--calibration-seconds", "100000"], "--calibration-seconds"),
    ],
)
@pytest.mark.usefixtures("no_scene")
def test_bad_flags_are_refused_before_any_work(
    argv: list[str], flag: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["bench", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"rgbw bench {argv[0]}: error: {flag}:") and "Traceback" not in err


def test_serve_refuses_a_workdir_that_is_a_file(
    tmp_path: Path, no_scene: None, capsys: pytest.CaptureFixture[str]
) -> None:
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["bench", "serve", "--workdir", str(f)]) == 2
    assert capsys.readouterr().err.startswith("rgbw bench serve: error: --workdir:")


def test_a_daemon_that_exits_is_reported_not_waited_for() -> None:
    class NoToken:
        def try_recv(self) -> None:
            return None

    daemon = subprocess.Popen([sys.executable, "-c", "raise SystemExit(3)"])
    daemon.wait(timeout=20)
    with pytest.raises(RgbwError, match="camera 0 exited with code 3"):
        wait_alive(NoToken(), daemon, 0)


def test_cached_scenes_are_keyed_by_their_settings(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    made: list[str] = []
    calls: list[tuple[str, ...]] = []

    def fake_rgbw(*args: str) -> None:
        out = Path(args[args.index("-o") + 1])
        made.append(out.name)
        calls.append(args)
        if args[0] == "calibrate":
            out.write_bytes(b"")  # the model file
        else:
            out.mkdir(parents=True)
            (out / "stream.msgpack").write_bytes(b"")

    monkeypatch.setattr(serve_scene, "_rgbw", fake_rgbw)
    a = serve_scene.prepare(tmp_path, people=12, seconds=20.0, seed=7)
    b = serve_scene.prepare(tmp_path, people=12, seconds=30.0, seed=7)
    c = serve_scene.prepare(tmp_path, people=12, seconds=30.0, seed=8)
    again = serve_scene.prepare(tmp_path, people=12, seconds=30.0, seed=8)
    assert len({a.recording, b.recording, c.recording}) == 3
    assert again == c
    assert a.model == b.model != c.model and a.calibration != c.calibration
    assert len(made) == 3 + 1 + 3  # calib, model, crowd; crowd; calib, model, crowd
    assert not any("--outsiders" in args for args in calls)
    d = serve_scene.prepare(tmp_path, people=12, seconds=30.0, seed=8, outsiders=12)
    assert d.recording not in (a.recording, b.recording, c.recording) and d.model == c.model
    assert calls[-1][calls[-1].index("--outsiders") + 1] == "12" and len(made) == 8


def _fake_latency(*_: object, **__: object) -> dict[str, Any]:
    nan = float("nan")
    empty = {"n": 0, "p50": nan, "p99": nan, "max": nan}  # no occupancy arrived
    return {
        "cameras": 1,
        "frames_sent": 0,
        "rss_sent": 0,
        "bare_ms": {"n": 3, "p50": 0.2, "p99": 0.5, "max": 0.6},
        "served_ms": empty,
        "served_trace": [],
        "serve_counters": {},
        "rss_delay_ms": None,
        "per_camera": [],
        "seconds": 1.0,
        "cpu_cores": {"daemons": [nan], "daemons_total": nan, "bench": 0.1, "daemon0_threads": {}},
        "load_average": {"start": 1.0, "end": 1.0},
        "serve_mem_mb": {"start": nan, "end": nan},
        "mem_mb_per_camera": [(nan, nan)],
        "mem_trace_mb": [],
    }


def test_serve_json_is_strict_and_has_the_ratio(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(serve_bench, "prepare", lambda *_, **__: None)
    monkeypatch.setattr(serve_bench, "run_latency", _fake_latency)
    assert main(["bench", "serve", "--workdir", str(tmp_path), "--json"]) == 0
    out = _strict(capsys.readouterr().out)
    assert out["served_ms"]["p99"] is None
    assert out["served_over_bare"] == {"p50": None, "p99": None}
    assert {"cpu", "cores", "platform", "python"} <= set(out["machine"])


def test_serve_prints_the_ratio_to_the_bare_hop(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def latency(*a: object, **k: object) -> dict[str, Any]:
        res = _fake_latency()
        res["served_ms"] = {"n": 3, "p50": 20.0, "p99": 50.0, "max": 60.0}
        return res

    monkeypatch.setattr(serve_bench, "prepare", lambda *_, **__: None)
    monkeypatch.setattr(serve_bench, "run_latency", latency)
    assert main(["bench", "serve", "--workdir", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "against the bare hop (same run, wall time): p50 100×, p99 100×" in out
    assert "Python" in out and "load average" in out


def test_dumps_writes_null_for_figures_without_data() -> None:
    text = dumps({"a": float("nan"), "b": [np.float64("inf"), np.int64(3)], "c": (1.5,)})
    assert _strict(text) == {"a": None, "b": [None, 3], "c": [1.5]}
    assert ratio(2.0, 0.0) is None and ratio(float("nan"), 1.0) is None and ratio(3.0, 2.0) == 1.5


def test_the_rings_baseline_draws_the_same_images() -> None:
    site = default_site(step=0.2)
    ras = RingRasterizer(GroundGrid(site.ground))
    for dev in frame_rings(np.random.default_rng(0), site.antenna_xy, 5):
        np.testing.assert_array_equal(uncached_device_image(ras, dev), ras.device_image(dev))


def test_rings_reports_its_baseline_ratio_and_load(capsys: pytest.CaptureFixture[str]) -> None:
    args = ["bench", "rings", "--frames", "2", "--devices", "2", "--step", "0.5"]
    assert main([*args, "--json"]) == 0
    res = _strict(capsys.readouterr().out)
    assert res["speedup"] == pytest.approx(
        res["baseline_ms_per_frame_median"] / res["ms_per_frame_median"]
    )
    assert set(res["load_average"]) == {"start", "end"} and "python" in res["machine"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "baseline (distance maps not cached), same frames" in out and "load average" in out


def test_track_reports_its_baseline_ratio_and_load(capsys: pytest.CaptureFixture[str]) -> None:
    res = run_track(people=3, devices=4, frames=33, seed=0)
    assert res["frames"] == 3
    base, measured = res["baseline_ms_per_frame_median"], res["ms_per_frame_median"]
    assert isinstance(base, float) and isinstance(measured, float) and math.isfinite(base)
    assert res["over_baseline"] == pytest.approx(measured / base)
    assert isinstance(res["load_average"], dict) and set(res["load_average"]) == {"start", "end"}
    assert main(["bench", "track", "--people", "2", "--devices", "2", "--frames", "2"]) == 0
    out = capsys.readouterr().out
    assert "paper's per-frame Hungarian assignment), same frames" in out and "load average" in out
