"""``rgbw demo`` on an install without the ``plot`` extra (``pip install rgbw``): it used to
simulate, serve and score for the whole run, then die with ModuleNotFoundError while drawing,
and the figures were lost. It now says so at the start, and prints the figures."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import pytest

import rgbw_service.cli.demo as demo_cli
import rgbw_service.demo.live as demo_live
from rgbw_service.cli.main import main


@pytest.fixture
def no_matplotlib(monkeypatch: pytest.MonkeyPatch) -> None:
    """``import matplotlib`` fails, as where it is not installed."""
    for name in [m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "matplotlib", None)


@pytest.mark.usefixtures("no_matplotlib")
def test_the_demo_warns_first_and_draws_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    seen: dict[str, Any] = {}

    def fake_run_demo(workdir: Path, **kwargs: Any) -> dict[str, Any]:
        seen.update(kwargs)
        print("1/4 simulating a calibration walk ...", file=sys.stderr)
        return {"method": kwargs["method"], "live": {}, "pictures": []}

    monkeypatch.setattr(demo_live, "run_demo", fake_run_demo)
    assert not demo_cli.plotting_available()
    assert main(["demo", "--json", "--method", "ring-only", "-o", str(tmp_path / "p")]) == 0
    err = capsys.readouterr().err
    assert seen["pictures"] is False
    warning = "matplotlib is not installed (pip install 'rgbw[plot]')"
    assert warning in err and err.index(warning) < err.index("1/4 simulating")


@pytest.mark.usefixtures("no_matplotlib")
def test_a_short_demo_runs_to_its_figures_without_matplotlib(tmp_path: Path) -> None:
    out = tmp_path / "pictures"
    res = demo_live.run_demo(
        tmp_path / "work", people=2, seconds=2.0, method="ring-only", out=out, pictures=False
    )
    assert res["pictures"] == [] and not out.exists()
    assert res["live"]["frames"] > 0 and res["offline"]["frames"] > 0


def test_the_console_says_dash_not_nan_before_anything_is_detected() -> None:
    from rgbw_service.demo.live import _share

    assert _share(float("nan")) == "     —" and _share(0.5) == " 50.0%"
