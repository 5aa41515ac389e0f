"""A grid finer than the sparse localizers keep up with is warned of, with a step that works:
by ``rgbw site init`` and ``rgbw site show`` and, for a sparse method, at ``rgbw-serve``'s start
(``site/capacity.py``; docs/site.md, "Grid size and speed")."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

from rgbw_service.cli.main import main
from rgbw_service.cli.serve import build_parser, check_arguments
from rgbw_service.site import load_site
from rgbw_service.site.capacity import (
    REALTIME_CELLS,
    cells,
    coarser_step,
    grid_warning,
    grids,
    seen_cells,
)
from rgbw_service.site.default import default_site
from rgbw_service.site.model import Ground

HALL = [
    "site", "init", "--site", "hall", "--area", "0,0,40,30", "--camera-at=-0.5,-0.5",
    "--camera-height", "6", "--camera-tilt", "25", "--camera-hfov", "100", "--antenna", "A1:0,0",
]  # fmt: skip


def _hall(tmp_path: Path, step: str) -> Path:
    out = tmp_path / f"hall-{step}.json"
    assert main([*HALL, "--step", step, "--out", str(out)]) == 0
    return out


def test_cells_and_steps_that_grid_the_area() -> None:
    g = Ground(x_min=0, x_max=40, y_min=0, y_max=30, step=0.1)
    assert cells(g) == 120_000 and cells(g, 0.25) == 19_200
    assert grids(g, 0.25) and grids(g, 0.2) and not grids(g, 0.15) and not grids(g, 0.3)
    assert coarser_step(g, share=1.0) == 0.2  # 0.125: 76 800 cells, 0.2: 30 000
    assert coarser_step(g, share=0.3) == 0.125  # 30 % of the cells seen: 23 040 at 0.125 m
    assert coarser_step(Ground(x_min=0, x_max=7, y_min=0, y_max=7, step=1.0), 1.0) is None


def test_the_default_site_and_a_coarse_hall_are_not_warned_of(tmp_path: Path) -> None:
    assert grid_warning(default_site()) is None
    hall = load_site(_hall(tmp_path, "0.2"))
    assert max(seen_cells(hall).values()) <= REALTIME_CELLS
    assert grid_warning(hall) is None


def test_site_init_and_show_warn_of_a_fine_grid_and_name_a_step_that_keeps_up(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _hall(tmp_path, "0.1")
    init_err = capsys.readouterr().err
    assert main(["site", "show", str(path)]) == 0
    show = capsys.readouterr()
    for err in (init_err, show.err):
        (line,) = [x for x in err.splitlines() if x.startswith("warning: grid:")]
        assert "camera cam0 sees 119 521 of the 120 000 cells of 0.1 m" in line
        assert "a grid step of 0.2 m (29 880 cells seen) keeps them real-time" in line
    assert "warning" not in show.out  # stdout stays the description
    small = _hall(tmp_path, "0.5")
    capsys.readouterr()
    assert main(["site", "show", str(small)]) == 0
    assert "warning" not in capsys.readouterr().err


def test_serve_warns_for_a_sparse_method_not_for_ring_only(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    path = _hall(tmp_path, "0.1")
    model = tmp_path / "model.rgbw"
    model.write_bytes(b"")  # check_arguments only checks that it exists
    for method, warned in (("cascade", True), ("ring-only", False)):
        caplog.clear()
        args = build_parser().parse_args(
            ["--site", str(path), "--method", method, "--model", str(model)]
        )
        with caplog.at_level(logging.WARNING):
            check_arguments(args)
        lines = [r.getMessage() for r in caplog.records if "grid:" in r.getMessage()]
        assert len(lines) == int(warned), method
        if warned:
            assert lines[0].startswith("--method cascade: grid: camera cam0 sees 119 521")
