"""The identity pipeline: tracker + W + device assignment, online per frame and offline on a
recording (what ``rgbw eval --task identity`` and ``rgbw experiment table3`` run).

Anchor points
    A device's anchor points are the frames at which a new RSS sample of it arrives (the first
    frame whose window holds the sample). At such a frame every method assigns all the devices
    it knows; the metric counts the (device, anchor) pairs of the devices with a new sample, so
    each RSS sample is scored exactly once, and an unassigned device is a wrong pair.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np
from scipy.optimize import linear_sum_assignment

from rgbw_service.errors import InputError
from rgbw_service.evaluation.identity import AnchorAssignment
from rgbw_service.recording.reader import Recording, TruthFrame
from rgbw_service.site.model import Site
from rgbw_service.stream.frames import FrameBundle
from rgbw_service.track.identity.anchor import AnchorAssigner
from rgbw_service.track.identity.base import DeviceAssignment, WObservation
from rgbw_service.track.identity.params import TemporalParams
from rgbw_service.track.identity.temporal import TemporalIdentity
from rgbw_service.track.output import DeviceRelinker, PersonRecord, person_records
from rgbw_service.track.tracker import Tracker, TrackState

Method = Literal["greedy", "hungarian", "temporal"]
METHODS: tuple[Method, ...] = ("greedy", "hungarian", "temporal")


@dataclass(frozen=True)
class TrackerConfig:
    """The tracker's role parameters (``docs/tracking.md``).

    Attributes
    ----------
    q : white-noise acceleration of the predictor, m²/s³
    r : detection noise sd of the updater, m (match it to the localizer's error)
    max_distance : association cap, m
    min_hits : hits to confirm a track
    max_coast_ms : a confirmed track ends after this long without a detection, ms
    confirmed_first : assign detections to the confirmed tracks before the tentative ones
        (``GatedHungarianAssociator``); on by default, off in ``LOCALIZER_TRACKING`` (with a
        localizer's detections it tracked fewer people, see there)
    isolated_first : assign first only the confirmed tracks with no other confirmed track
        within ``max_distance`` (``GatedHungarianAssociator``; ignored with
        ``confirmed_first``); off by default and in ``LOCALIZER_TRACKING`` (it fragments a
        sparse scene less; on the simulated crowds it changed nothing beyond noise)
    error_floor : sd of the position error the filter's covariance misses, m; it widens
        ``error_m`` only (``Tracker``; ``docs/tracking.md``, "Error radius")
    """

    q: float = 1.0
    r: float = 0.2
    max_distance: float = 1.0
    min_hits: int = 3
    max_coast_ms: int = 1500
    confirmed_first: bool = True
    isolated_first: bool = False
    error_floor: float = 0.0

    def __post_init__(self) -> None:
        self.build()  # the roles refuse impossible values (InputError naming the field)

    def build(self) -> Tracker:
        from rgbw_service.track.associator import GatedHungarianAssociator
        from rgbw_service.track.deleter import CoastingDeleter
        from rgbw_service.track.initiator import MOfNInitiator
        from rgbw_service.track.predictor import ConstantVelocityPredictor
        from rgbw_service.track.updater import PositionUpdater

        up = PositionUpdater(r=self.r)
        return Tracker(
            predictor=ConstantVelocityPredictor(q=self.q),
            updater=up,
            associator=GatedHungarianAssociator(
                up,
                max_distance=self.max_distance,
                confirmed_first=self.confirmed_first,
                isolated_first=self.isolated_first,
            ),
            initiator=MOfNInitiator(min_hits=self.min_hits),
            deleter=CoastingDeleter(max_coast_ms=self.max_coast_ms),
            error_floor=self.error_floor,
        )


CLEAN_TRACKING = TrackerConfig()
"""For detections within ≈ 0.1 m (noisy truth): the tracker's defaults."""
LOCALIZER_TRACKING = TrackerConfig(q=0.5, r=0.35, confirmed_first=False, error_floor=0.3)
"""For a real localizer's detections (errors ≈ 0.3–0.5 m; tuned on seeds 500–501). Joint
assignment, not confirmed-first: with the cascade's detections confirmed-first left the
identity accuracy as it was (tuning seeds 500–503: 17.3 % against 17.2 %) but tracked fewer
people (carriers tracked 80.3 % against 86.0 %; ``make demo``, seed 7: tracked recall 75.4 %
against 84.5 %), because a newcomer's first detections go to a neighbour's confirmed track.
Not isolated-first either (session 13): it fragments a sparse scene less, but on the
simulated crowds it moved identity and MOTA by noise-level amounts both ways
(``docs/tracking.md``, "Isolated tracks first").
The error floor of 0.3 m (chosen on seeds 500–503, cascade and rgbw-complete, for 95 % of the
records matched to a person within ``error_m``) makes ``error_m`` a 95 % radius: without it,
59 % of the cascade's matched records on the held-out seeds were within it."""

CLEAN_IDENTITY = TemporalParams(confidence_temperature=0.125)
"""``temporal`` parameters for clean tracks (noisy truth): the defaults, with the confidence
sharpened (T = 1/8, chosen on seeds 500–503 at 12 people for the smallest calibration error):
untempered it said 0.26 on average where 91 % of the answers were right."""
LOCALIZER_IDENTITY = TemporalParams(
    position_weight=3.0,
    rebirth_penalty=4.0,
    confidence_temperature=4.0,
    min_score=-2.0,
    confidence_calibration=(1.39, 0.49, -0.81),
    relink_confidence=0.8,
)
"""``temporal`` parameters for a real localizer's tracks, which hop between people every
second or two: the chain evidence is impure, so the device's current W position counts too
(β = 3), and a rebirth link costs more (tuned on seeds 500–503, 2, 6 and 12 people, with the
cascade's detections). The confidence is tempered (T = 4, chosen on seeds 500–503 at 12 people
for the smallest calibration error): untempered, it said 0.36 on average where 17 % of the
answers were right. A device stays unassigned only when every free track is 2 nats below
the average (m₀ = −2; session 13, seeds 500–503, cascade, temporal after 10 s: with m₀ = 0
it left the device unassigned at 12 % of the pairs at 2 people, against 0.7 % for
``hungarian``; 2 / 4 / 6 / 12 people 51.8 / 30.9 / 21.3 / 16.7 % → 58.5 / 34.7 / 22.7 / 16.9 %;
outsiders put on a person at 12 people 64.6 → 67.0 %).
An assigned answer's confidence is then Platt-scaled on the number of tracks J (session 15):
σ(1.39 + 0.49 logit P + (−0.81) ln J), fitted on the assigned pairs after 10 s of seeds
500–503 at 2, 6 and 12 people; T alone left it far below the accuracy in small crowds (held
out, 2 people: 0.46 where 74 % were right; after: 0.61, ECE 0.29 → 0.13).
A device re-links a new track at 0.8 of that confidence, not 0.99 (session 15): with T = 4 the
confidence reached 0.99 at 0.04 % of the cascade's anchors, so ``rgbw-serve`` never re-linked
a track. 0.8 was chosen among 0.6–0.99 on the tuning crowds 500–503 (cascade, 2 and 12 people:
it never fires there, the records are those of 0.99) and on sparse synthetic scenes
(tests/test_track_identity_localizer.py's, with the cascade's error profile at 2 people;
seeds 17–46: public IDF1 0.523 → 0.647, the id kept through leaving and re-entering in 10 of
30 scenes against 2); ``docs/tracking.md``."""


RGBW_COMPLETE_IDENTITY = dataclasses.replace(
    LOCALIZER_IDENTITY, confidence_calibration=(2.07, 0.91, -0.60)
)
"""``LOCALIZER_IDENTITY`` with rgbw-complete's own Platt map, fitted the same way on its
tuning pairs (seeds 500–503, 2, 6 and 12 people): it keeps more tracks per person than the
cascade (J 16.9 against 13.4 at 12 people) and is right more often at 2 (84 % of the assigned
answers against 72 %), so the cascade's map said 0.14 where 22 % were right (held-out seeds
1000–1009, 12 people; with this map 0.20, ECE 0.083 → 0.039; at 2 people 0.145 → 0.113)."""


RELINK_CONFIDENCE = CLEAN_IDENTITY.relink_confidence
"""0.99: with clean tracks a device passes a dead track's public id to a new track only this
sure (calibrated confidences; on seeds 500–503 with noisy truth, IDF1 0.974 at 0.99 against
0.970 at 0.8). ``LOCALIZER_IDENTITY`` takes 0.8; the pipeline passes the ``temporal``
parameters' ``relink_confidence``."""


class WFrame(Protocol):
    @property
    def devices(self) -> Sequence[WObservation]: ...


class WSource(Protocol):
    """What turns a frame's RSS into W observations (``radio.pipeline.WPipeline``)."""

    def process(self, frame: FrameBundle) -> WFrame: ...


@dataclass(frozen=True)
class FrameResult:
    """One frame of the identity pipeline.

    Attributes
    ----------
    t : UNIX ms
    tracks : the confirmed tracks
    fresh : devices with a new RSS sample at this frame (the anchor's devices)
    assigned : method → device → assignment
    records : method → the per-person records
    w_positions : device → its W-only position at this frame (the centre of mass of its
        rings, metres; devices with fewer than two clean rings have none)
    """

    t: int
    tracks: tuple[TrackState, ...]
    fresh: tuple[str, ...]
    assigned: Mapping[str, Mapping[str, DeviceAssignment]]
    records: Mapping[str, list[PersonRecord]]
    w_positions: Mapping[str, tuple[float, float]] = field(default_factory=dict)


class IdentityPipeline:
    """Online: detections and a frame's RSS in, tracks with devices out.

    Parameters
    ----------
    site : the site
    w : the W source (a ``WPipeline`` built with the site's radio model)
    methods : identity methods to run side by side on the same tracks
    tracker : the tracker (default :class:`Tracker` with its default roles)
    params : parameters of the ``temporal`` method
    """

    def __init__(
        self,
        site: Site,
        w: WSource,
        *,
        methods: Sequence[Method] = ("temporal",),
        tracker: Tracker | None = None,
        params: TemporalParams | None = None,
    ) -> None:
        for m in methods:
            if m not in METHODS:
                raise InputError(f"method: expected one of {', '.join(METHODS)}, got {m!r}")
        self.w = w
        self.methods = tuple(methods)
        self.tracker = tracker or Tracker()
        self.temporal = TemporalIdentity.for_site(site, params)
        self.anchor: dict[str, AnchorAssigner] = {
            m: AnchorAssigner("greedy" if m == "greedy" else "hungarian")
            for m in self.methods
            if m != "temporal"
        }
        forget = self.temporal.params.forget_ms
        self.relinker = {
            m: DeviceRelinker(
                min_confidence=self.temporal.params.relink_confidence, forget_ms=forget
            )
            for m in self.methods
        }
        self._last_sample: dict[str, int] = {}
        self._swept = 0

    def fresh_devices(self, frame: FrameBundle) -> tuple[str, ...]:
        """Devices with an RSS sample newer than any seen before (sorted). Devices silent
        for the identity model's ``forget_ms`` are forgotten here too."""
        fresh = set()
        for s in frame.rss:
            if s.t > self._last_sample.get(s.device, -(2**62)):
                fresh.add(s.device)
        for s in frame.rss:
            self._last_sample[s.device] = max(s.t, self._last_sample.get(s.device, s.t))
        if frame.t - self._swept >= 10_000:
            self._swept = frame.t
            horizon = frame.t - self.temporal.params.forget_ms
            self._last_sample = {d: t for d, t in self._last_sample.items() if t >= horizon}
        return tuple(sorted(fresh))

    def step(self, frame: FrameBundle, detections: np.ndarray) -> FrameResult:
        """Track, read W, assign devices; detections of shape (k, 2) in metres."""
        tracks = self.tracker.update(frame.t, detections)
        return self.assign(frame, tracks)

    def assign(self, frame: FrameBundle, tracks: list[TrackState]) -> FrameResult:
        """The identity part of :meth:`step`, for tracks already updated to ``frame.t``."""
        fresh = self.fresh_devices(frame)
        wf = self.w.process(frame)
        obs = list(wf.devices)
        assigned: dict[str, Mapping[str, DeviceAssignment]] = {}
        if "temporal" in self.methods:
            self.temporal.on_tracklets(self.tracker.events)
            fresh_set = set(fresh)
            self.temporal.observe(frame.t, [o for o in obs if o.device in fresh_set], tracks)
            assigned["temporal"] = self.temporal.assign(frame.t, tracks)
        for m, a in self.anchor.items():
            assigned[m] = a.assign(obs, tracks)
        records: dict[str, list[PersonRecord]] = {}
        for m in self.methods:
            self.relinker[m].step(tracks, assigned[m], t=frame.t)
            records[m] = person_records(tracks, assigned[m], self.relinker[m])
        w_xy = {o.device: o.position for o in obs if o.position is not None}
        return FrameResult(frame.t, tuple(tracks), fresh, assigned, records, w_xy)


# -- offline evaluation ---------------------------------------------------------------------------
def match_tracks(
    tracks: Sequence[TrackState], truth: TruthFrame, *, max_distance: float = 1.0
) -> dict[int, int]:
    """Track id → truth person id by minimum-distance matching within ``max_distance`` m."""
    if not tracks or len(truth.xy) == 0:
        return {}
    xy = np.array([s.xy for s in tracks])
    d = np.linalg.norm(xy[:, None, :] - truth.xy[None, :, :], axis=2)
    rows, cols = linear_sum_assignment(np.where(d <= max_distance, d, 1e9))
    return {
        tracks[int(i)].track: int(truth.person[int(j)])
        for i, j in zip(rows, cols, strict=True)
        if d[i, j] <= max_distance
    }


@dataclass
class IdentityRun:
    """An offline run: the anchors of every method and what the metrics need.

    Attributes
    ----------
    anchors : method → the anchor assignments (device → person id via the track matching)
    carrier : device → the person who carries it (from truth)
    first_heard : device → UNIX ms of its first RSS sample
    frames : per frame (t, truth, records by method) for the tracking metrics
    tracked : per frame, the truth people that some confirmed track is matched to (a device
        whose carrier is not among them cannot be assigned correctly at that frame)
    owners : per frame, (UNIX ms, truth person id → the track matched to them)
    w_only : per frame, the devices' W-only positions scored as an answer (``distance_m``
        from the carrier; ``assigned`` empty): the baseline of ``share_within``
    """

    anchors: dict[str, list[AnchorAssignment]] = field(default_factory=dict)
    carrier: dict[str, int] = field(default_factory=dict)
    first_heard: dict[str, int] = field(default_factory=dict)
    frames: list[tuple[TruthFrame, Mapping[str, list[PersonRecord]]]] = field(default_factory=list)
    tracked: list[frozenset[int]] = field(default_factory=list)
    owners: list[tuple[int, dict[int, int]]] = field(default_factory=list)
    w_only: list[AnchorAssignment] = field(default_factory=list)
    ms_per_frame: float = 0.0


def run_identity(
    frames: Iterator[tuple[FrameBundle, TruthFrame]],
    detect: Callable[[FrameBundle, TruthFrame], np.ndarray],
    pipeline: IdentityPipeline,
    *,
    keep_frames: bool = True,
) -> IdentityRun:
    """Run ``pipeline`` over paired (frame, truth) and collect the anchors of every method.

    ``detect(frame, truth)`` gives the detections (a localizer ignores ``truth``).
    """
    import time

    run = IdentityRun(anchors={m: [] for m in pipeline.methods})
    spent = 0.0
    n = 0
    for fb, tf in frames:
        for p, d in zip(tf.person, tf.device, strict=True):
            if d is not None:
                run.carrier.setdefault(d, int(p))
        det = detect(fb, tf)
        t0 = time.perf_counter()
        tracks = pipeline.tracker.update(fb.t, det)
        spent += time.perf_counter() - t0
        res = pipeline.assign(fb, tracks)
        for d in res.fresh:
            run.first_heard.setdefault(d, fb.t)
        owner = match_tracks(res.tracks, tf)
        run.tracked.append(frozenset(owner.values()))
        run.owners.append((fb.t, {p: k for k, p in owner.items()}))
        where = _carriers_in_view(res.fresh, tf)
        xy = {s.track: s.xy for s in res.tracks}
        for m in pipeline.methods:
            a = res.assigned[m]
            run.anchors[m].append(
                AnchorAssignment(
                    t=fb.t,
                    devices=res.fresh,
                    assigned={
                        dev: (None if x.track is None else owner.get(x.track))
                        for dev, x in a.items()
                    },
                    confidence={dev: x.confidence for dev, x in a.items()},
                    distance_m=_distances(
                        where, {d: xy.get(x.track) for d, x in a.items() if x.track is not None}
                    ),
                )
            )
        w_xy = {d: np.asarray(p, dtype=float) for d, p in res.w_positions.items()}
        run.w_only.append(AnchorAssignment(fb.t, res.fresh, {}, {}, _distances(where, w_xy)))
        if keep_frames:
            run.frames.append((tf, res.records))
        n += 1
    run.ms_per_frame = 1000.0 * spent / max(n, 1)
    return run


def _carriers_in_view(devices: Sequence[str], truth: TruthFrame) -> dict[str, np.ndarray]:
    """Device → its carrier's true position at this frame, for the ``devices`` whose carrier
    is in the truth (inside the ground area)."""
    keep = set(devices)
    return {d: xy for d, xy in zip(truth.device, truth.xy, strict=True) if d in keep}


def _distances(
    carriers: Mapping[str, np.ndarray], answers: Mapping[str, np.ndarray | None]
) -> dict[str, float]:
    """Device → metres from its answer to its carrier (inf: no answer), for the devices whose
    carrier is in view."""
    out = {}
    for d, xy in carriers.items():
        a = answers.get(d)
        out[d] = float("inf") if a is None else float(np.hypot(*(np.asarray(a) - xy)))
    return out


def recording_frames(recording: Recording) -> Iterator[tuple[FrameBundle, TruthFrame]]:
    """The recording's frames paired with truth (see ``evaluation.runner.paired_truth``)."""
    from rgbw_service.evaluation.runner import iter_frames, paired_truth

    return paired_truth(iter_frames(recording), recording)
