"""``rgbw/<site>/radio/<device>``: each heard device's W-only position, from its rings alone,
once per new RSS sample (docs/protocol.md, docs/radio.md "The W-only position")."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import msgpack
import numpy as np
import pytest

from rgbw_service.errors import PayloadError
from rgbw_service.radio.position_radius import DEFAULT_RADIUS_M
from rgbw_service.recording.reader import Recording
from rgbw_service.serve.engine import LocalizerEngine, TrackingEngine, build_engine
from rgbw_service.serve.service import Service
from rgbw_service.site.default import default_site
from rgbw_service.stream.frames import FrameBundle
from rgbw_service.transport.publisher import MemoryPublisher
from rgbw_service.wire import codec, keys
from rgbw_service.wire.codec import PersonOut, RadioOut, RssSample

T = 1_750_000_000_000
GOLDEN = Path(__file__).parent / "data" / "golden_scene"
R = RadioOut("phone", 1.25, -0.5, 2.2, 3)


def test_keys() -> None:
    assert keys.radio("lab", "aa:bb") == "rgbw/lab/radio/aa:bb"
    assert keys.state_radio("lab") == "rgbw/lab/state/radio/*"
    assert keys.is_output("rgbw/lab/radio/aa:bb") and not keys.is_output("rgbw/lab/rss/aa:bb")
    assert keys.outputs_all("lab") == (
        "rgbw/lab/occupancy",
        "rgbw/lab/identity/*",
        "rgbw/lab/radio/*",
    )
    with pytest.raises(PayloadError, match="device: expected a key-expression chunk"):
        keys.radio("lab", "a/b")


def test_round_trip_and_layout() -> None:
    m = codec.radio_payload(T, T + 7, R)
    assert m == {
        "t": T, "published": T + 7, "device": "phone", "x": 1.25, "y": -0.5, "error_m": 2.2,
        "rings": 3,
    }  # fmt: skip
    assert codec.decode_radio(codec.pack(m)) == (T, T + 7, R)


@pytest.mark.parametrize(
    ("field", "value", "error"),
    [
        ("device", "a/b", r"^radio\.device: expected a key-expression chunk"),
        ("device", None, r"^radio\.device: expected a key-expression chunk"),
        ("x", "1.5", r"^radio\.x: expected a number, got str"),
        ("error_m", True, r"^radio\.error_m: expected a number, got bool"),
        ("rings", 1, r"^radio\.rings: expected an integer ≥ 2, got 1"),
        ("rings", 2.0, r"^radio\.rings: expected an integer, got float"),
        ("t", -1, r"^t: expected an integer ≥ 0"),
    ],
)
def test_a_bad_field_is_refused_by_name(field: str, value: Any, error: str) -> None:
    m = {**codec.radio_payload(T, T, R), field: value}
    with pytest.raises(PayloadError, match=error):
        codec.decode_radio(codec.pack(m))
    del m[field]
    with pytest.raises(PayloadError, match="field required"):
        codec.decode_radio(codec.pack(m))


def _frames(site: Any) -> tuple[Any, np.ndarray]:
    cam = site.camera(None)
    mask = np.zeros((cam.height, cam.width), dtype=bool)
    mask[40:80, 20:30] = True
    return cam, mask


def test_the_engine_gives_one_position_per_new_sample() -> None:
    site = Recording(GOLDEN / "recording").site
    engine = build_engine(site, method="ring-only", model=GOLDEN / "model.json")
    assert isinstance(engine, TrackingEngine)
    cam, mask = _frames(site)
    assert engine.radio_positions() == []  # before the first frame
    sample = RssSample(T - 10, "p", dict.fromkeys(site.antenna_ids, -60.0))
    engine.process(FrameBundle(T, cam.id, mask, (sample,)))
    [r] = engine.radio_positions()
    [dw] = engine.w.last.devices  # the very W the identity pipeline read
    assert dw.position is not None
    assert (r.device, r.x, r.y) == ("p", dw.position[0], dw.position[1])
    assert (r.error_m, r.rings) == (DEFAULT_RADIUS_M, len(dw.rings)) and r.rings >= 2
    # the same sample still in the next frame's window: not new, no second position
    engine.process(FrameBundle(T + 66, cam.id, mask, (sample,)))
    assert engine.w.last.devices and engine.radio_positions() == []
    newer = RssSample(T + 50, "p", dict.fromkeys(site.antenna_ids, -61.0))
    engine.process(FrameBundle(T + 133, cam.id, mask, (sample, newer)))
    assert [x.device for x in engine.radio_positions()] == ["p"]


def test_an_engine_without_tracking_publishes_no_radio() -> None:
    site = Recording(GOLDEN / "recording").site
    engine = build_engine(site, method="ring-only", model=GOLDEN / "model.json", identity=None)
    assert isinstance(engine, LocalizerEngine) and not hasattr(engine, "radio_positions")


class _Radio:
    """An engine that hears a device at every frame, assigned to nobody."""

    def __init__(self) -> None:
        self.k = 0

    def process(self, frame: FrameBundle) -> list[PersonOut]:
        self.k += 1
        return [PersonOut(1.0, 1.0, track=1)]

    def radio_positions(self) -> list[RadioOut]:
        return [RadioOut(f"mac-{self.k}", 2.0, 3.0, 2.2, 4)]


def test_the_service_publishes_radio_keeps_its_state_and_forgets_it() -> None:
    site = default_site()
    cam = site.camera(None)
    mask = np.zeros((cam.height, cam.width), dtype=bool)
    now = [0]
    pub = MemoryPublisher()
    svc = Service(site, _Radio(), pub, identity_ttl_ms=30_000, clock_ms=lambda: now[0])
    for k in range(60):  # a new address every second, as phones that change theirs
        now[0] = T + 1000 * k + 20
        svc.slot.put(FrameBundle(T + 1000 * k, cam.id, mask, ()))
        assert svc.compute_step(timeout=0)
    radio = [(k, msgpack.unpackb(v)) for k, v in pub.sent if "/radio/" in k]
    assert len(radio) == 60 == svc.snapshot()["counters"]["radio_published"]
    key, m = radio[-1]
    assert key == keys.radio(site.site, "mac-60") and m["device"] == "mac-60"
    occ = [msgpack.unpackb(v) for k, v in pub.sent if k == keys.occupancy(site.site)][-1]
    assert (m["t"], m["published"]) == (occ["t"], occ["published"])
    # no device assigned, so no identity payload, but its position still goes out
    assert not [k for k, _ in pub.sent if "/identity/" in k]
    kept = {k.rsplit("/", 1)[1] for k, _ in svc.state_radio("*")}
    assert "mac-60" in kept and "mac-1" not in kept and len(kept) <= 31
    assert len(svc._state_radio) <= 31 + 10  # swept every 10 s of frame time
    assert [k for k, _ in svc.state_radio("mac-60")] == [keys.state_radio(site.site, "mac-60")]


def test_no_radio_publishes_none_and_keeps_no_state() -> None:
    """``rgbw-serve --no-radio``: where many phones are heard and nobody reads their W-only
    positions, the daemon does not send one payload per RSS sample."""
    from rgbw_service.cli.main import build_parser
    from rgbw_service.cli.serve import build_service

    base = ["serve", "--site", str(GOLDEN / "recording"), "--model", str(GOLDEN / "model.json")]
    base += ["--method", "ring-only", "--no-warm-up", "--no-self-calibration"]
    assert build_service(build_parser().parse_args(base), MemoryPublisher()).radio
    pub = MemoryPublisher()
    svc = build_service(build_parser().parse_args([*base, "--no-radio"]), pub)
    assert not svc.radio
    site, engine = svc.site, svc.engine
    cam, mask = _frames(site)
    sample = RssSample(T - 10, "p", dict.fromkeys(site.antenna_ids, -60.0))
    svc.slot.put(FrameBundle(T, cam.id, mask, (sample,)))
    assert svc.compute_step(timeout=0)
    assert isinstance(engine, TrackingEngine) and engine.radio_positions()  # it had one
    assert not [k for k, _ in pub.sent if "/radio/" in k] and svc.state_radio() == []
    assert [k for k, _ in pub.sent] == [keys.occupancy(site.site)]
