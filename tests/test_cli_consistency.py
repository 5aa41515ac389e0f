"""The ``rgbw`` command line as a whole: ``-v`` after the command, ``--json`` alone on stdout and
strict, Ctrl-C as a short message and exit code 130 (also inside compiled code, and without
leaving an incomplete recording behind), and help texts that give defaults and units."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_cli_offline_errors import _recording

import rgbw_service.cli.eval as eval_cli
import rgbw_service.cli.simulate as simulate_cli
import rgbw_service.demo.live as demo_live
from rgbw_service.cli.main import build_parser, main, verbosity
from rgbw_service.methods import MethodInfo, registry
from rgbw_service.recording.output import RECORDING_FILES


def _strict(text: str) -> Any:
    """``text`` as JSON, refusing NaN and Infinity (which strict JSON has not)."""

    def refuse(constant: str) -> Any:
        raise ValueError(f"not strict JSON: {constant}")

    return json.loads(text, parse_constant=refuse)


def _leaves(parser: argparse.ArgumentParser) -> list[argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return [leaf for p in action.choices.values() for leaf in _leaves(p)]
    return [parser]


# -- -v before or after the command -----------------------------------------------------------
@pytest.mark.parametrize(
    ("argv", "count"),
    [
        (["-v", "eval", "R", "--method", "m"], 1),
        (["eval", "R", "--method", "m", "-v"], 1),
        (["eval", "R", "--method", "m", "-vv"], 2),
        (["-v", "eval", "R", "--method", "m", "-v"], 2),
        (["site", "init", "--verbose"], 1),
        (["eval", "R", "--method", "m"], 0),
    ],
)
def test_verbose_counts_before_and_after_the_command(argv: list[str], count: int) -> None:
    assert verbosity(build_parser().parse_args(argv)) == count


def test_every_command_takes_verbose_after_it() -> None:
    leaves = _leaves(build_parser())
    assert len(leaves) > 10
    for leaf in leaves:
        assert "-v" in leaf._option_string_actions, leaf.prog


@pytest.mark.parametrize(
    ("argv", "prefix"),
    [
        (["site", "init", "--site", "x", "--area", "0,0,8,8", "--step", "0"], "rgbw site init"),
        (["bench", "track", "--frames", "-1"], "rgbw bench track"),
        (["eval", "/nonexistent-recording", "--method", "cascade"], "rgbw eval"),
    ],
)
def test_an_error_names_the_whole_command(
    argv: list[str], prefix: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """A grouped command's error said only its group (``rgbw site: error:``)."""
    assert main(argv) == 2
    assert capsys.readouterr().err.startswith(f"{prefix}: error: ")


def test_eval_runs_with_verbose_after_the_command(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    rec = _recording(tmp_path / "rec")
    registry.available()
    nobody = MethodInfo("test-nobody", "test only", False, lambda site, m: _Nobody())
    monkeypatch.setitem(registry._REGISTRY, nobody.name, nobody)
    assert main(["eval", str(rec), "--method", "test-nobody", "--json", "-v"]) == 0
    out = _strict(capsys.readouterr().out)
    assert out["recall"] == 0.0 and out["precision"] is None  # NaN: nothing detected


class _Nobody:
    def localize(self, frame: Any) -> np.ndarray:
        return np.zeros((0, 2))


# -- rgbw demo --json: the JSON alone on stdout, and strict -----------------------------------
def test_demo_json_is_alone_on_stdout_and_strict(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def fake_run_demo(workdir: Path, **kwargs: Any) -> dict[str, Any]:
        print("1/4 simulating a calibration walk ...")  # as run_demo's steps and live view
        return {
            "method": kwargs["method"],
            "live": {"recall": float("nan"), "frames": np.int64(3)},
            "latency_ms": {"p50": np.float64("nan"), "p99": float("inf")},
            "pictures": [],
        }

    monkeypatch.setattr(demo_live, "run_demo", fake_run_demo)
    assert main(["demo", "--json", "--method", "ring-only", "-o", str(tmp_path / "pics")]) == 0
    cap = capsys.readouterr()
    out = _strict(cap.out)
    assert out["live"] == {"recall": None, "frames": 3}
    assert out["latency_ms"] == {"p50": None, "p99": None}
    assert "1/4 simulating" in cap.err


# -- Ctrl-C -----------------------------------------------------------------------------------
def test_interrupt_inside_compiled_code_is_exit_130(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def run(args: argparse.Namespace) -> int:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:  # what Numba makes of Ctrl-C in a callback
            raise SystemError("CPUDispatcher(...) returned a result with an exception set") from exc

    monkeypatch.setattr(eval_cli, "run", run)
    assert main(["eval", "R", "--method", "o-lasso"]) == 130
    assert capsys.readouterr().err == "rgbw eval: interrupted\n"


def test_other_system_errors_are_not_taken_for_an_interrupt(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def run(args: argparse.Namespace) -> int:
        raise SystemError("a real bug")

    monkeypatch.setattr(eval_cli, "run", run)
    with pytest.raises(SystemError, match="a real bug"):
        main(["eval", "R", "--method", "o-lasso"])


@pytest.mark.parametrize("existed", [False, True])
def test_interrupted_simulate_removes_its_incomplete_recording(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    existed: bool,
) -> None:
    out = tmp_path / "scene"
    if existed:
        out.mkdir()

    def interrupted(config: Any, directory: str, **kwargs: Any) -> Path:
        Path(directory).mkdir(exist_ok=True)
        for name in RECORDING_FILES:  # a recording cut short, whose meta.json says 60 s
            (Path(directory) / name).write_text("partial", encoding="utf-8")
        raise KeyboardInterrupt

    monkeypatch.setattr(simulate_cli, "simulate", interrupted)
    assert main(["simulate", "-o", str(out)]) == 130
    assert "interrupted: removed the incomplete recording" in capsys.readouterr().err
    assert out.is_dir() == existed
    assert not existed or not any(out.iterdir())


def test_interrupted_video_keeps_the_whole_recording(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    out, video = tmp_path / "scene", tmp_path / "scene.avi"

    def simulated(config: Any, directory: str, **kwargs: Any) -> Path:
        Path(directory).mkdir()
        (Path(directory) / "stream.msgpack").write_bytes(b"whole")
        return Path(directory)

    def interrupted(config: Any, path: str, **kwargs: Any) -> Path:
        Path(path).write_bytes(b"partial")
        raise KeyboardInterrupt

    monkeypatch.setattr(simulate_cli, "simulate", simulated)
    monkeypatch.setattr(simulate_cli, "render_video", interrupted)
    assert main(["simulate", "-o", str(out), "--video", str(video)]) == 130
    assert "removed the incomplete video" in capsys.readouterr().err
    assert not video.exists() and (out / "stream.msgpack").read_bytes() == b"whole"


# -- help texts give defaults and units -------------------------------------------------------
def _help(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit):
        main([*argv, "--help"])
    return " ".join(capsys.readouterr().out.split())


@pytest.mark.parametrize(
    ("command", "phrases"),
    [
        (["demo"], ["(default 10)", "s (default 20)", "(default 7;", "(default out/demo)"]),
        (["calibrate"], ["Eq. 4 (default 4)", "ms (default 3000)", "seed (default 0)"]),
        (["record"], ["s (default: at Ctrl-C or SIGTERM)", "ms (default 2000)"]),
        (
            ["camera"],
            ["frames/s (default: none)", "--method {mog2,knn} (default mog2)", "(default 30)"],
        ),
        (["replay"], ["default 1)", "recording directory"]),
        (["simulate"], ["(default indoor)", "s (default 60)", "frames/s (default 15)"]),
        (["eval"], ["(temporal, hungarian or greedy)", "strict JSON object on stdout"]),
    ],
)
def test_help_gives_defaults_and_units(
    command: list[str], phrases: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    text = _help(command, capsys)
    for phrase in phrases:
        assert phrase in text, phrase
