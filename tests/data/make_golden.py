"""Regenerate ``tests/data/golden_scene/``: a short crowded recording and a radio model.

    .venv/bin/python tests/data/make_golden.py

The scene (10 people, 3 s, seed 41) and the calibration walk (120 s, seed 42, not shipped: only
the model fitted on it is) come from the simulator; the floors in
``tests/test_localize_golden.py`` were measured on this output.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from rgbw_service.radio.model import fit_model
from rgbw_service.radio.modelfile import save_model
from rgbw_service.radio.samples import labelled_samples
from rgbw_service.recording.reader import Recording
from rgbw_service.sim import SimConfig, simulate

OUT = Path(__file__).resolve().parent / "golden_scene"


def main() -> None:
    if OUT.exists():
        shutil.rmtree(OUT)
    OUT.mkdir(parents=True)
    with tempfile.TemporaryDirectory() as tmp:
        cal = Recording(simulate(SimConfig(calibration=True, seconds=120.0, seed=42), tmp))
        save_model(fit_model(cal.site, labelled_samples(cal)), OUT / "model.json")
    simulate(SimConfig(people=10, seconds=3.0, seed=41), OUT / "recording")
    size = sum(p.stat().st_size for p in OUT.rglob("*") if p.is_file())
    print(f"{OUT}: {size / 1e6:.2f} MB")


if __name__ == "__main__":
    main()
