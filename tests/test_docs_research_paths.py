"""The researcher docs (docs/radio.md, docs/localization.md, docs/tracking.md) against the code.

Every file and dotted module path they name exists, the names they give import (also from the
old homes of the modules split by role), every equation they or the modules cite is one of the
paper's eight, and the facts they state about defaults and checks hold.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import math
import re
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

from rgbw_service.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "rgbw_service"
DOCS = {name: ROOT / "docs" / name for name in ("radio.md", "localization.md", "tracking.md")}
# where a bare file name of each doc is looked up, after the repository root and the package
HOMES = {
    "radio.md": (PKG / "radio",),
    "localization.md": (PKG / "localize",),
    "tracking.md": (PKG / "track",),
}
PAPER_EQUATIONS = range(1, 9)  # the paper numbers Eqs. 1–8

_TICKED = re.compile(r"`([^`]+)`")  # a code span may wrap to the next line


def _ticked(doc: str) -> list[str]:
    spans = _TICKED.findall(DOCS[doc].read_text(encoding="utf-8"))
    return [" ".join(s.split()) for s in spans]


def _files(doc: str) -> list[str]:
    out: set[str] = set()
    for tok in _ticked(doc):
        for part in re.split(r",\s*", tok):
            if re.fullmatch(r"[\w/]+\.(py|md)", part):
                out.add(part)
    return sorted(out)


@pytest.mark.parametrize(
    ("doc", "name"), [(doc, name) for doc in DOCS for name in _files(doc)], ids=str
)
def test_every_file_a_doc_names_exists(doc: str, name: str) -> None:
    places = (ROOT, PKG, ROOT / "docs", *HOMES[doc])
    assert any((base / name).is_file() for base in places), f"{doc}: `{name}` does not exist"


_SUBPACKAGES = (
    "radio",
    "wire",
    "track",
    "evaluation",
    "localize",
    "site",
    "serve",
    "recording",
    "sim",
    "stream",
)
_FILE_SUFFIXES = {"json", "py", "md", "csv", "msgpack"}


def _dotted(doc: str) -> list[str]:
    out = set()
    for tok in _ticked(doc):
        name = tok.split("(")[0].removeprefix("rgbw_service.")
        if (
            re.fullmatch(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)+", name)
            and name.startswith(tuple(f"{p}." for p in _SUBPACKAGES))
            and name.rsplit(".", 1)[1] not in _FILE_SUFFIXES  # site.json is a file
        ):
            out.add(name)
    return sorted(out)


def _resolve(dotted: str) -> object:
    """The object a dotted path names: the longest importable module, then attributes (a
    dataclass field counts as an attribute of its class)."""
    parts = dotted.split(".")
    for k in range(len(parts), 0, -1):
        try:
            obj: object = importlib.import_module("rgbw_service." + ".".join(parts[:k]))
        except ModuleNotFoundError:
            continue
        for attr in parts[k:]:
            if dataclasses.is_dataclass(obj) and attr in {f.name for f in dataclasses.fields(obj)}:
                return obj
            obj = getattr(obj, attr)
        return obj
    raise ModuleNotFoundError(dotted)


@pytest.mark.parametrize(
    ("doc", "dotted"), [(doc, d) for doc in DOCS for d in _dotted(doc)], ids=str
)
def test_every_dotted_path_a_doc_names_resolves(doc: str, dotted: str) -> None:
    _resolve(dotted)


# (module, names) as the docs give them; the old homes of the split modules re-export theirs
NAMES = [
    ("radio.pathloss", "closed_form_radius"),
    ("radio.params", "ModelParams"),
    ("radio.model", "RadioModel fit_model load_model ModelParams"),
    ("radio.samples", "LabelledSamples SampleCollector labelled_samples"),
    ("radio.rings", "Ring RingRasterizer frame_ring_image center_of_mass"),
    ("radio.wdata", "FrameW DeviceW"),
    ("radio.pipeline", "WPipeline FrameW DeviceW NOISE_THRESHOLD FORGET_MS MIN_RINGS"),
    ("radio.device_state", "DeviceState window_radii MIN_RINGS"),
    ("radio.ring_images", "device_images centers_of_mass"),
    ("radio.features", "temporal_features"),
    ("radio.rbf", "RbfMachine"),
    ("radio.modelfile", "SCHEMA"),
    ("radio.methods", "WOnlyLocalizer FingerprintLocalizer STEPS"),
    ("radio.study", "fig2_numbers fig8_numbers"),
    ("radio.synthetic", "synthetic_walk"),
    ("wire.codec", "split_rss_values RssSample"),
    ("serve.engine", "SharedW TrackingEngine"),
    ("site.camera", "person_rects pinhole_P"),
    ("localize", "CascadeLocalizer cascade Params DEFAULT_FILL RadioBounds make_observation"),
    ("localize", "extract_detections Dictionary Observation"),
    ("localize.completion", "rgbw_complete"),
    ("localize.solvers.homotopy", "positive_homotopy"),
    ("track", "Tracker TrackState PersonRecord"),
    ("track.pipeline", "TrackerConfig CLEAN_TRACKING LOCALIZER_TRACKING RELINK_CONFIDENCE"),
    ("track.pipeline", "CLEAN_IDENTITY LOCALIZER_IDENTITY IdentityPipeline"),
    ("track.output", "DeviceRelinker PersonRecord"),
    ("track.tracklets", "TrackletSegmenter Tracklet Link"),
    ("track.identity.anchor", "AnchorAssigner"),
    ("track.identity.temporal", "TemporalIdentity TemporalParams"),
    ("track.identity.params", "TemporalParams"),
    ("track.identity.ring_filter", "filter_step ring_readings"),
    ("track.identity.position", "position_evidence"),
    ("track.detectors", "tracking_for identity_for"),
    ("track.evaluate", "run_recording perfect_association tracking_for identity_for"),
    ("track.evaluate", "with_overrides identity_summary same_track_summary"),
    ("track.summaries", "identity_summary same_track_summary"),
    ("track.overrides", "with_overrides"),
    ("track.metrics", "mot_scores"),
    ("evaluation.identity", "assignment_accuracy confidence_calibration"),
    ("evaluation.crowd", "crowd_stats"),
    ("sim", "SimConfig"),
]


@pytest.mark.parametrize(("module", "names"), NAMES, ids=str)
def test_the_names_the_docs_give_import(module: str, names: str) -> None:
    mod = importlib.import_module(f"rgbw_service.{module}")
    missing = [n for n in names.split() if not hasattr(mod, n)]
    assert not missing, f"rgbw_service.{module} has no {missing}"


_EQ = re.compile(r"Eqs?\.\s*(\d+)(?:\s*[–-]\s*(\d+))?")


def _cited(text: str) -> set[int]:
    out: set[int] = set()
    for m in _EQ.finditer(text):
        out.add(int(m.group(1)))
        if m.group(2):
            out.add(int(m.group(2)))
    return out


@pytest.mark.parametrize(
    "path",
    [
        *DOCS.values(),
        *sorted((PKG / "radio").glob("*.py")),
        *sorted((PKG / "localize").rglob("*.py")),
        *sorted((PKG / "track").rglob("*.py")),
    ],
    ids=lambda p: str(p.relative_to(ROOT)),
)
def test_every_equation_cited_is_one_of_the_papers(path: Path) -> None:
    assert _cited(path.read_text(encoding="utf-8")) <= set(PAPER_EQUATIONS)


def test_the_equations_the_radio_docs_cite_are_the_papers() -> None:
    """Eq. 2: RSS(r); Eq. 3: r(RSS); Eq. 4: the features; Eq. 5: the bounds; Eq. 7: b = [F; W]."""
    from rgbw_service.radio import pathloss

    table = DOCS["radio.md"].read_text(encoding="utf-8")
    assert "| `pathloss.py` | Eq. 2 / Eq. 3:" in table
    assert "| `features.py` | the temporal feature vector x(t) of Eq. 4" in table
    assert "| `bounds.py` | training targets of the bound regressors B_l, B_h (Eq. 5) |" in table
    doc = pathloss.__doc__ or ""
    assert "RSS = RSS₀ − 10 β log₁₀(r / r₀)                (Eq. 2)" in doc
    assert "r   = r₀ · 10^((RSS₀ − RSS) / (10 β))           (Eq. 3)" in doc


def test_the_localization_doc_names_every_method_of_rgbw_eval() -> None:
    from rgbw_service.localize.localizer import METHODS

    text = DOCS["localization.md"].read_text(encoding="utf-8")
    intro = text.split("\n## ", 1)[0]
    named = {" ".join(t.split()) for t in _TICKED.findall(intro)}
    assert set(METHODS) | {"trilateration", "fingerprinting", "ring-only"} <= named


def test_scoop_is_the_one_sparse_method_without_min_support() -> None:
    """docs/localization.md, "Candidate restriction", and the γ of rgbw-complete."""
    from rgbw_service.localize.baselines import asp, o_lasso, rgbw_asp, scoop
    from rgbw_service.localize.completion import rgbw_complete
    from rgbw_service.localize.localizer import Params

    for f in (asp, o_lasso, rgbw_asp, rgbw_complete):
        assert "min_support" in inspect.signature(f).parameters, f.__name__
    assert "min_support" not in inspect.signature(scoop).parameters
    p = Params()
    assert (p.min_support, p.ring_weight, p.complete_ring_weight) == (0.15, 0.2, 1.0)


def test_tracking_defaults_the_doc_states() -> None:
    from rgbw_service.track.output import DeviceRelinker
    from rgbw_service.track.pipeline import (
        LOCALIZER_IDENTITY,
        LOCALIZER_TRACKING,
        RELINK_CONFIDENCE,
    )
    from rgbw_service.track.tracklets import TrackletSegmenter

    assert (LOCALIZER_TRACKING.q, LOCALIZER_TRACKING.r) == (0.5, 0.35)
    assert RELINK_CONFIDENCE == 0.99 and DeviceRelinker().min_confidence == 0.8
    assert LOCALIZER_IDENTITY.relink_confidence == 0.8
    seg = TrackletSegmenter()
    assert (seg.relink_ms, seg.rebirth_margin, seg.rebirth_speed) == (30_000, 1.0, 2.0)


def test_only_temporal_knows_the_sites_antennas() -> None:
    """docs/tracking.md, "Input checks": ``AnchorAssigner`` takes no site, ``temporal`` does."""
    from rgbw_service.radio.rings import Ring
    from rgbw_service.track.identity.anchor import AnchorAssigner
    from rgbw_service.track.identity.base import Observation
    from rgbw_service.track.identity.temporal import TemporalIdentity

    obs = [Observation("d", (Ring("Z9", 0.0, 0.0, 1.0, 2.0),), None)]
    assert AnchorAssigner().assign(obs, [])["d"].track is None
    ident = TemporalIdentity({"A1": (0.0, 0.0), "A2": (8.0, 0.0)}, 5.0)
    with pytest.raises(InputError, match="Z9"):
        ident.observe(1000, obs, [])


@lru_cache(maxsize=1)
def _model() -> object:
    from rgbw_service.radio.model import ModelParams, RadioModel
    from rgbw_service.radio.synthetic import synthetic_walk
    from rgbw_service.site.default import default_site

    site = default_site(step=0.4)
    walk = synthetic_walk(site, seconds=20, seed=1)
    return RadioModel(params=ModelParams(svc_grid=False, max_train=200, lags=2)).fit(site, walk)


def test_the_per_antenna_maps_check_what_the_doc_says() -> None:
    """docs/radio.md, "Fitting": shapes everywhere; non-finite radii in ``bounds`` and features
    in ``noise_scores``; NaN passes through ``closed_form`` and ``correct_all``."""
    from rgbw_service.radio.model import RadioModel

    m = _model()
    assert isinstance(m, RadioModel)
    with pytest.raises(InputError, match=r"^rss: expected shape"):
        m.closed_form(np.zeros((2, 3)))
    with pytest.raises(InputError, match=r"^r: expected shape"):
        m.correct_all(np.zeros((2, 5)))
    with pytest.raises(InputError, match=r"^r_hat: expected finite"):
        m.bounds("A1", np.array([1.0, math.inf]))
    d = m.features(np.array([0]), np.ones((1, 4)), temporal=True).shape[1]
    with pytest.raises(InputError, match=r"^X: expected finite features"):
        m.noise_scores(np.full((1, d), np.nan), temporal=True)
    rss = np.array([[-60.0, np.nan, -70.0, -65.0]])
    assert np.isnan(m.closed_form(rss)[0, 1])
    assert np.isnan(m.correct_all(m.closed_form(rss))[0, 1])
