"""A person who carries two devices (a phone and a watch): the identity model may assign both
to one track, and the daemon publishes both, on the occupancy's ``devices`` and on each
device's identity key (before, only the more probable one went out)."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import Any

import msgpack
import numpy as np
import pytest

from rgbw_service.errors import PayloadError
from rgbw_service.recording.reader import Recording
from rgbw_service.serve.engine import TrackingEngine, build_engine
from rgbw_service.serve.service import Service
from rgbw_service.site.default import default_site
from rgbw_service.stream.frames import FrameBundle
from rgbw_service.track.identity.base import DeviceAssignment
from rgbw_service.track.output import PersonRecord, person_records
from rgbw_service.track.tracker import TrackState
from rgbw_service.transport.publisher import MemoryPublisher
from rgbw_service.wire import codec, keys
from rgbw_service.wire.codec import PersonOut

T = 1_750_000_000_000
GOLDEN = Path(__file__).parent / "data" / "golden_scene"
BOTH = PersonOut(
    1.0, 2.0, track=4, device="phone", confidence=0.9, error_m=0.8, device_confidence=0.7,
    more_devices=(("watch", 0.4),),
)  # fmt: skip


def _track(tid: int, x: float) -> TrackState:
    return TrackState(
        t=T, track=tid, tracklet=tid, xy=np.array([x, 1.0]), velocity=np.zeros(2),
        cov=np.eye(2) * 0.04, detected=True, confidence=0.9, error_m=0.8,
    )  # fmt: skip


def test_records_keep_every_device_with_its_posterior_most_probable_first() -> None:
    assigned = {
        "watch": DeviceAssignment(track=1, confidence=0.4),
        "phone": DeviceAssignment(track=1, confidence=0.7),
        "other": DeviceAssignment(track=2, confidence=0.6),
        "nowhere": DeviceAssignment(track=None, confidence=0.9),
    }
    a, b = person_records([_track(1, 1.0), _track(2, 3.0)], assigned)
    assert (a.device, a.devices, a.device_confidences) == ("phone", ("phone", "watch"), (0.7, 0.4))
    assert (b.device, b.devices, b.device_confidences) == ("other", ("other",), (0.6,))


def test_the_engine_passes_the_second_device_on() -> None:
    site = Recording(GOLDEN / "recording").site
    engine = build_engine(site, method="ring-only", model=GOLDEN / "model.json")
    assert isinstance(engine, TrackingEngine)
    rec = PersonRecord(
        t=T, x=1.0, y=2.0, track=4, device="phone", devices=("phone", "watch"),
        confidence=0.9, device_confidence=0.7, error_m=0.8, device_confidences=(0.7, 0.4),
    )  # fmt: skip
    engine.pipeline.step = lambda frame, det: SimpleNamespace(records={"temporal": [rec]}, fresh=())  # type: ignore[method-assign]
    cam = site.camera(None)
    [out] = engine.process(FrameBundle(T, cam.id, np.zeros((cam.height, cam.width), bool), ()))
    assert out == BOTH


def test_the_service_publishes_each_device_on_its_own_key() -> None:
    class NoEngine:
        def process(self, frame: FrameBundle) -> list[PersonOut]:
            return []

    site = default_site()
    cam = site.camera(None)
    pub = MemoryPublisher()
    svc = Service(site, NoEngine(), pub, clock_ms=lambda: T + 20)
    svc.publish(FrameBundle(T, cam.id, np.zeros((cam.height, cam.width), bool), ()), [BOTH])
    sent = {k: msgpack.unpackb(v) for k, v in pub.sent}
    occ = sent[keys.occupancy(site.site)]
    [person] = occ["people"]
    assert person["device"] == "phone" and person["device_confidence"] == 0.7
    assert person["devices"] == [
        {"device": "phone", "confidence": 0.7},
        {"device": "watch", "confidence": 0.4},
    ]
    phone, watch = sent[keys.identity(site.site, "phone")], sent[keys.identity(site.site, "watch")]
    assert (phone["device"], phone["device_confidence"]) == ("phone", 0.7)
    assert (watch["device"], watch["device_confidence"]) == ("watch", 0.4)
    same = ("t", "published", "x", "y", "track", "confidence", "error_m", "devices")
    assert {k: phone[k] for k in same} == {k: watch[k] for k in same}
    assert phone["devices"] == person["devices"]
    # the late joiner's state answers for both, and the counter counts both payloads
    assert {k for k, _ in svc.state_identity("*")} == {
        keys.state_identity(site.site, "phone"),
        keys.state_identity(site.site, "watch"),
    }
    assert svc.snapshot()["counters"]["identity_published"] == 2
    # decoding the watch's payload puts the watch at top level, the phone among the others
    [data] = [v for k, v in pub.sent if k == keys.identity(site.site, "watch")]
    _, _, back = codec.decode_identity(data)
    assert (back.device, back.device_confidence) == ("watch", 0.4)
    assert back.more_devices == (("phone", 0.7),)


def test_round_trips_with_two_devices() -> None:
    occ = codec.pack(codec.occupancy_payload(T, T + 5, [BOTH]))
    assert codec.decode_occupancy(occ) == (T, T + 5, [BOTH])
    assert codec.decode_identity(codec.pack(codec.identity_payload(T, T + 5, BOTH)))[2] == BOTH
    with pytest.raises(PayloadError, match=r"^device: expected one of the person's devices"):
        codec.identity_payload(T, T + 5, BOTH, "stranger")
    with pytest.raises(PayloadError, match=r"^device: more_devices need a first device"):
        PersonOut(1.0, 2.0, more_devices=(("watch", 0.4),)).as_map()


def _occ(devices: Any) -> bytes:
    person = {"x": 1.0, "y": 2.0, "track": 1, "device": "phone", "devices": devices}
    return codec.pack({"t": T, "published": T, "people": [person]})


@pytest.mark.parametrize(
    ("devices", "error"),
    [
        ({"device": "phone"}, r"people\.0\.devices: expected an array, got dict"),
        (["phone"], r"people\.0\.devices\.0: expected a map, got str"),
        ([{"device": "a/b", "confidence": 0.5}], r"people\.0\.devices\.0\.device: expected a key"),
        ([{"confidence": 0.5}], r"people\.0\.devices\.0\.device: expected a key"),
        (
            [{"device": "phone", "confidence": 0.5}, {"device": "watch", "confidence": "high"}],
            r"people\.0\.devices\.1\.confidence: expected a number, got str",
        ),
        (
            [{"device": "phone", "confidence": 0.5}, {"device": "watch"}],
            r"people\.0\.devices\.1\.confidence: field required",
        ),
        (
            [{"device": "phone", "confidence": 0.5}, {"device": "phone", "confidence": 0.5}],
            r"people\.0\.devices\.1\.device: 'phone' is listed twice",
        ),
        (
            [{"device": "watch", "confidence": 0.5}],
            r"people\.0\.devices: expected the device 'phone' among them, got \['watch'\]",
        ),
    ],
)
def test_a_bad_devices_list_is_refused_naming_the_entry(devices: Any, error: str) -> None:
    with pytest.raises(PayloadError, match=f"^{error}"):
        codec.decode_occupancy(_occ(devices))


def test_payloads_without_devices_still_decode() -> None:
    """Older daemons send no ``devices``: the person's one device is all there is."""
    person = {"x": 1.0, "y": 2.0, "track": 1, "device": "phone", "device_confidence": 0.5}
    [p] = codec.decode_occupancy(codec.pack({"t": T, "published": T, "people": [person]}))[2]
    assert p.devices == (("phone", 0.5),) and p.more_devices == ()
