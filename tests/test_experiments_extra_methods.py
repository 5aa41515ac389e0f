"""table1 / fig7 score more registered methods (a plugin's) with --extra-methods; table2's
--methods takes any registered method. Bad names are refused before any scene is simulated."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rgbw_service.cli.main import main
from rgbw_service.errors import InputError
from rgbw_service.experiments.localization import evaluate_methods
from rgbw_service.methods import MethodInfo, registry
from rgbw_service.sim import SimConfig, simulate
from rgbw_service.stream.frames import FrameBundle

TINY = ["--people", "2", "--seconds", "1", "--seeds", "11", "--calibration-seconds", "20"]


class _Centre:
    def localize(self, frame: FrameBundle) -> np.ndarray:
        return np.array([[4.0, 4.0]])


@pytest.fixture
def mine(monkeypatch: pytest.MonkeyPatch) -> str:
    """A method registered as a plugin would register it."""
    reg = dict(registry.available())
    reg["qa-centre"] = MethodInfo("qa-centre", "the floor's centre", False, lambda s, m: _Centre())
    monkeypatch.setattr(registry, "_REGISTRY", reg)
    return "qa-centre"


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["table1", "--extra-methods", "nope"], "--extra-methods: unknown method 'nope'"),
        (["table1", "--extra-methods", "cascade"], "'cascade' is already one of this exp"),
        (["table1", "--extra-methods", "chance"], "--extra-methods: unknown method 'chance'"),
        (["fig7", "--extra-methods", "asp"], "'asp' is already one of this experiment's"),
        (["table2", "--methods", "nope"], "--methods: unknown method 'nope'"),
        (["table2", "--methods", "cascade", "cascade"], "--methods: expected distinct values"),
    ],
)
def test_bad_method_names_are_refused_before_any_scene(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], expected: str
) -> None:
    wd = tmp_path / "wd"
    assert main(["experiment", *argv, "--workdir", str(wd)]) == 2
    err = capsys.readouterr().err
    assert expected in err and "Traceback" not in err
    assert not wd.exists() or not any(wd.iterdir())


def test_table1_scores_an_extra_method_beside_the_papers(
    mine: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["experiment", "table1", *TINY, "--extra-methods", mine, "--json"]
    assert main([*argv, "--workdir", str(tmp_path)]) == 0
    rows = {r["method"]: r for r in json.loads(capsys.readouterr().out)["rows"]}
    assert list(rows)[-2:] == [mine, "chance"]  # after the paper's rows, before the diagnostic
    assert rows[mine]["family"] == "other" and rows[mine]["paper_recall"] is None
    assert 0.0 <= rows[mine]["recall"] <= 100.0
    # methods beyond the paper carry no paper figure (they once showed the cascade's row)
    for beyond in ("cascade-device", "rgbw-complete"):
        assert rows[beyond]["paper_recall"] is None and rows[beyond]["paper_precision"] is None
    assert (rows["cascade"]["paper_recall"], rows["cascade"]["paper_precision"]) == (69.5, 72.7)


def test_an_unregistered_name_is_an_error_not_a_missing_row(tmp_path: Path) -> None:
    rec = simulate(SimConfig(people=1, seconds=0.4, seed=3), tmp_path / "rec")
    from rgbw_service.recording.reader import Recording

    with pytest.raises(InputError, match="unknown localization method 'gone'"):
        evaluate_methods([Recording(rec)], tmp_path / "no-model.json", ("gone",), 5, "t")


def test_a_method_the_paper_has_no_figure_for_prints_a_dash_not_nan() -> None:
    from rgbw_service.experiments.localization import _pct

    assert _pct(float("nan")) == "      —" and _pct(None) == "      —"
    assert _pct(45.6) == "  45.6%" and len(_pct(100.0)) == 7


def test_fig7_columns_line_up_whatever_the_method_names(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    long = "qa-a-rather-long-method-name"
    reg = dict(registry.available())
    reg[long] = MethodInfo(long, "the floor's centre", False, lambda s, m: _Centre())
    monkeypatch.setattr(registry, "_REGISTRY", reg)
    argv = ["experiment", "fig7", "--counts", "2", "--seconds", "1", "--seeds", "11"]
    argv += ["--calibration-seconds", "20", "--extra-methods", long, "--workdir", str(tmp_path)]
    assert main(argv) == 0
    table = capsys.readouterr().out.strip().splitlines()[1:]  # the header row, then a row each
    assert table[-1].startswith(long) and len({len(line) for line in table}) == 1
