"""Registry entries of the sparse localization methods (``rgbw eval --method NAME``)."""

from __future__ import annotations

from pathlib import Path

from rgbw_service.errors import InputError
from rgbw_service.localize.localizer import SparseLocalizer
from rgbw_service.methods.base import Factory, MethodInfo
from rgbw_service.methods.registry import register
from rgbw_service.radio.model import load_model
from rgbw_service.site.model import Site


def _factory(method: str, needs_model: bool) -> Factory:
    def make(site: Site, model_path: Path | None) -> SparseLocalizer:
        if needs_model and model_path is None:
            raise InputError(f"--model: method {method!r} needs a fitted radio model")
        model = load_model(model_path, site) if needs_model and model_path else None
        return SparseLocalizer(site, method, model)

    return make


_ENTRIES = (
    (
        "o-lasso",
        "RGB only: re-weighted ℓ1 BPDN on the foreground dictionary ([1])",
        False,
        "RGB only",
    ),
    (
        "scoop",
        "RGB only: greedy set cover of the foreground by rectangles ([17])",
        False,
        "RGB only",
    ),
    ("asp", "RGB only: BPDN by nonnegative homotopy (active set, [15])", False, "RGB only"),
    ("rgbw-asp", "RGB-W: one BPDN on the multi-modal dictionary, no cascade", True, "RGB-W"),
    (
        "cascade",
        "RGB-W: Algorithm 1 as in the paper (summed ring image W, Eq. 7)",
        True,
        "RGB-W",
    ),
    (
        "cascade-device",
        "RGB-W: Algorithm 1 with one ring block per device (experimental, beyond the paper)",
        True,
        "RGB-W",
    ),
    (
        "cascade-detected",
        "RGB-W (ours): Algorithm 1 whose step 2 subtracts only the step-1 units that make "
        "detections",
        True,
        "RGB-W",
    ),
    (
        "rgbw-complete",
        "RGB-W (ours): o-lasso first, then one unit per device the camera does not resolve",
        True,
        "RGB-W",
    ),
)

for _name, _summary, _needs, _family in _ENTRIES:
    register(MethodInfo(_name, _summary, _needs, _factory(_name, _needs), _family))
