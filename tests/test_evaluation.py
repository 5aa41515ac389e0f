"""The evaluation harness, tested with oracles."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rgbw_service.cli.main import main
from rgbw_service.errors import InputError
from rgbw_service.evaluation import (
    AnchorAssignment,
    LocalizationTally,
    assignment_accuracy,
    binned_error_stats,
    error_stats,
    evaluate,
    match_frame,
)
from rgbw_service.methods import MethodInfo, registry
from rgbw_service.recording import Recording, RecordingWriter
from rgbw_service.site.default import default_site
from rgbw_service.stream import FrameBundle, bundle_frames
from rgbw_service.wire import FgFrame, RssSample

# People on a 4 m lattice, so that a 1.5 m shift brings nobody within 1 m of anyone.
_LATTICE = np.array([[4.0 * i, 4.0 * j] for i in range(3) for j in range(3)])
TRUTH = [_LATTICE[:n] + 0.01 * k for k, n in enumerate((3, 5, 0, 7, 4))]


def _score(dets: list[np.ndarray], threshold: float = 1.0) -> LocalizationTally:
    tally = LocalizationTally(threshold=threshold)
    for d, t in zip(dets, TRUTH, strict=True):
        tally.add(d, t)
    return tally


def test_truth_as_detections_scores_one() -> None:
    s = _score([t.copy() for t in TRUTH])
    assert (s.recall, s.precision, s.f1, s.mean_error_m) == (1.0, 1.0, 1.0, 0.0)


def test_truth_shifted_by_1_5_m_scores_zero() -> None:
    s = _score([t + np.array([1.5, 0.0]) for t in TRUTH])
    assert s.recall == 0.0 and s.precision == 0.0 and s.f1 == 0.0
    # ... but within the threshold when it is 2 m.
    assert _score([t + np.array([1.5, 0.0]) for t in TRUTH], threshold=2.0).recall == 1.0


def test_missing_person_lowers_recall_only() -> None:
    s = _score([t[1:] for t in TRUTH])
    assert s.precision == 1.0 and s.recall == pytest.approx(1 - 4 / 19)


def test_spurious_detection_lowers_precision_only() -> None:
    s = _score([np.vstack([t, [[-50.0, -50.0]]]) for t in TRUTH])
    assert s.recall == 1.0 and s.precision == pytest.approx(19 / 24)


def test_matching_is_one_to_one_and_optimal() -> None:
    # Two people 0.8 m apart and a detection between them: one TP, one miss.
    m = match_frame(np.array([[0.4, 0.0]]), np.array([[0.0, 0.0], [0.8, 0.0]]))
    assert m.tp == 1 and m.n_truth == 2
    # Greedy nearest would pair d0 with t1 and lose d1; Hungarian finds both.
    det = np.array([[0.55, 0.0], [1.5, 0.0]])
    tru = np.array([[0.0, 0.0], [0.9, 0.0]])
    assert match_frame(det, tru).tp == 2
    # The 0.5 m MODA threshold is stricter: (1.5, 0) is 0.6 m from (0.9, 0).
    assert match_frame(det, tru, threshold=0.5).tp == 1
    with pytest.raises(InputError, match="shape"):
        match_frame(np.zeros((2, 3)), tru)
    with pytest.raises(InputError, match="threshold"):
        match_frame(det, tru, threshold=0)


def test_radius_statistics() -> None:
    st = error_stats(np.array([-1.0, 0.0, 2.0, -3.0]))
    assert st.mean == -0.5 and st.median == -0.5 and st.outlier_share == 0.5
    bins = binned_error_stats(np.array([1.0, 2.5, 7.0]), np.array([1.5, 3.0, 5.0]), (0, 2, 4, 6))
    assert [b[2].n for b in bins] == [1, 1, 1]
    assert bins[2][2].mean == 2.0


def test_assignment_accuracy() -> None:
    anchors = [
        AnchorAssignment(t=0, devices=("a", "b"), assigned={"a": 1, "b": 1}),
        AnchorAssignment(t=20_000, devices=("a", "b"), assigned={"a": 1, "b": 2}),
        AnchorAssignment(t=30_000, devices=("a", "b"), assigned={"a": None}),
    ]
    acc, n = assignment_accuracy(anchors, {"a": 1, "b": 2})
    assert (acc, n) == (pytest.approx(3 / 6), 6)
    acc10, n10 = assignment_accuracy(
        anchors, {"a": 1, "b": 2}, first_heard={"a": 0, "b": 0}, after_ms=10_000
    )
    assert (acc10, n10) == (pytest.approx(2 / 4), 4)


def test_share_within() -> None:
    from rgbw_service.evaluation.identity import share_within

    inf = float("inf")
    anchors = [
        AnchorAssignment(0, ("a", "b"), {"a": 1}, distance_m={"a": 0.4, "b": inf}),
        AnchorAssignment(20_000, ("a", "b"), {"a": 2, "b": 2}, distance_m={"a": 0.9, "b": 1.5}),
        # a's carrier out of view (no distance): not counted; "x" is carried by nobody
        AnchorAssignment(30_000, ("a", "b", "x"), {}, distance_m={"b": 1.0}),
    ]
    carrier = {"a": 1, "b": 2}
    assert share_within(anchors, carrier) == (pytest.approx(3 / 5), 5)
    assert share_within(anchors, carrier, radius_m=2.0) == (pytest.approx(4 / 5), 5)
    late = share_within(anchors, carrier, first_heard={"a": 0, "b": 0}, after_ms=10_000)
    assert late == (pytest.approx(2 / 3), 3)
    nan, none = share_within(anchors[:1], carrier, first_heard={"a": 0, "b": 0}, after_ms=10_000)
    assert none == 0 and nan != nan


def test_bundles_use_a_causal_window() -> None:
    mask = np.zeros((2, 2), dtype=bool)
    msgs = [
        RssSample(0, "a", {"A1": -50.0}),
        RssSample(900, "b", {"A1": -50.0}),
        FgFrame(1000, "cam0", mask),
        RssSample(1000, "c", {"A1": -50.0}),
        RssSample(1500, "d", {"A1": -50.0}),
        FgFrame(2000, "cam0", mask),
    ]
    b = list(bundle_frames(msgs, window_ms=1000))
    assert [x.t for x in b] == [1000, 2000]
    # 0 is outside (0, 1000]; "c" at exactly 1000 is inside, though recorded after the frame.
    assert b[0].devices == ("b", "c")
    assert b[1].devices == ("d",)


def _tiny_recording(directory: Path) -> None:
    site = default_site()
    with RecordingWriter(directory, site) as w:
        for k in range(6):
            t = 1000 + 100 * k
            w.write(FgFrame(t=t, camera="cam0", mask=np.zeros((120, 160), dtype=bool)))
            for p in range(k % 3):
                w.write_truth(t, p, 1.0 + p, 2.0 + 0.1 * k, None)


class _Oracle:
    """A test-only method that returns the truth it is handed (shifted by ``shift``)."""

    def __init__(self, rec: Recording, shift: float) -> None:
        self.by_t = {f.t: f.xy for f in rec.truth_frames()}
        self.shift = shift

    def localize(self, frame: FrameBundle) -> np.ndarray:
        return self.by_t.get(frame.t, np.zeros((0, 2))) + self.shift


def test_runner_scores_a_recording(tmp_path: Path) -> None:
    _tiny_recording(tmp_path)
    rec = Recording(tmp_path)
    res = evaluate(rec, _Oracle(rec, 0.0), method="oracle")
    assert res.as_dict()["recall"] == 1.0 and res.as_dict()["frames"] == 6
    assert res.frames_without_truth == 2
    assert res.as_dict()["at_0.5m"]["precision"] == 1.0
    far = evaluate(rec, _Oracle(rec, 1.5), method="oracle").as_dict()
    assert far["recall"] == 0.0 and far["precision"] == 0.0


def oracle_method(directory: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    """Write the tiny recording to ``directory`` and register ``test-oracle`` (its truth)."""
    _tiny_recording(directory)
    info = MethodInfo(
        name="test-oracle",
        summary="test only",
        needs_model=False,
        factory=lambda site, model: _Oracle(Recording(directory), 0.0),
    )
    monkeypatch.setitem(registry._REGISTRY, info.name, info)
    return info.name


def test_eval_cli_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    oracle_method(tmp_path, monkeypatch)
    assert main(["eval", str(tmp_path), "--method", "test-oracle", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"method", "frames", "recall", "precision", "f1", "mean_error_m"} <= set(out)
    assert out["method"] == "test-oracle" and out["recall"] == 1.0
    assert main(["eval", str(tmp_path), "--method", "nope"]) == 2
    assert "unknown method 'nope'" in capsys.readouterr().err
