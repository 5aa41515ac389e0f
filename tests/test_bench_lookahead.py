"""``bench/lookahead_beam.py``, the look-ahead measurement of docs/tracking.md: its beam of
width 1 is the tracker itself, and the alternatives it weighs are the gate-allowed swaps
between confirmed tracks."""

from __future__ import annotations

from types import ModuleType

import numpy as np
from bench_scripts import load_script
from track_fakes import FPS, Walkers, noisy_detections

from rgbw_service.track.pipeline import CLEAN_TRACKING


def _load() -> ModuleType:
    return load_script("lookahead_beam")


def _frames(seed: int) -> list[tuple[int, np.ndarray]]:
    w, rng = Walkers(6, seed=seed), np.random.default_rng(seed)
    return [
        (round(k * 1000 / FPS), noisy_detections(w.step(), rng, sd=0.25, miss=0.1))
        for k in range(90)
    ]


def test_a_beam_of_one_is_the_tracker() -> None:
    lb = _load()
    frames = _frames(3)
    seq = lb.beam(frames, CLEAN_TRACKING.build(), 1)
    plain = CLEAN_TRACKING.build()
    assert len(seq) == len(frames)
    for (t, det), (tracks, events) in zip(frames, seq, strict=True):
        want = plain.update(t, det)
        assert [(s.track, s.xy.tolist(), s.detected) for s in tracks] == [
            (s.track, s.xy.tolist(), s.detected) for s in want
        ]
        assert events == plain.events


def test_swaps_are_the_gate_allowed_exchanges_between_confirmed_tracks() -> None:
    from rgbw_service.track.base import Association

    lb = _load()
    gated = np.array([[True, True, False], [True, True, False], [False, False, True]])
    a = Association(
        pairs=((0, 0), (1, 1), (2, 2)), unassigned_tracks=(), unassigned_detections=(), gated=gated
    )
    d2 = np.array([[0.5, 1.0, 99.0], [1.5, 0.2, 99.0], [99.0, 99.0, 0.1]])
    ld = np.zeros(3)
    [b] = lb.swaps(a, d2, ld, np.array([True, True, True]))  # 2 is in no other gate
    assert b.pairs == ((0, 1), (1, 0), (2, 2))
    gain = lb.cost_of(b, d2, ld, np.ones(3, bool)) - lb.cost_of(a, d2, ld, np.ones(3, bool))
    assert abs(gain - 1.8) < 1e-12  # (1.0 + 1.5) − (0.5 + 0.2)
    assert lb.swaps(a, d2, ld, np.array([True, False, True])) == []  # a tentative track: none
    far = d2.copy()
    far[0, 1] = far[1, 0] = 10.0  # costs more than D_MAX = 6 above the tracker's own
    assert lb.swaps(a, far, ld, np.array([True, True, True])) == []
