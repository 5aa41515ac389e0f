"""``rgbw record`` writes only what readers accept: one bad publisher cannot make the rest of a
recording unreadable (``serve/record.py``, ``recording.reader.check_input``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rgbw_service.recording import Recording
from rgbw_service.serve.record import Recorder
from rgbw_service.site.default import default_site
from rgbw_service.wire import FgFrame, RssSample, encode, keys
from rgbw_service.wire.codec import pack


def test_the_recorder_leaves_out_what_a_reader_would_refuse(tmp_path: Path) -> None:
    site = default_site()
    good_f = FgFrame(t=1_000, camera="cam0", mask=np.zeros((120, 160), dtype=bool))
    good_s = RssSample(t=1_010, device="aa:bb", rss={"A1": -60.0})
    tiny = FgFrame(t=1_020, camera="cam0", mask=np.zeros((1, 1), dtype=bool))  # not 160×120
    rec = Recorder(tmp_path / "r", site, reorder_ms=0)
    rec.add(keys.fg("lab", "cam0"), encode(good_f))
    rec.add(keys.fg("lab", "cam0"), encode(tiny))
    rec.add(keys.rss("lab", "other"), encode(good_s))  # the key names another device
    rec.add(keys.rss("lab", "aa:bb"), pack({"t": 1_015, "device": "aa:bb"}))  # no rss field
    rec.add(keys.rss("lab", "aa:bb"), pack({"t": -5, "device": "aa:bb", "rss": {"A1": -60}}))
    rec.add(keys.rss("lab", "aa:bb"), encode(good_s))
    rec.add(keys.occupancy("lab"), pack({"t": 1_030, "published": 1_031, "people": []}))
    rec.close()
    assert rec.counters["invalid"] == 4 and rec.counters["written"] == 3
    r = Recording(tmp_path / "r")
    got = [m for _, _, m in r.messages()]  # readable to the end
    assert [type(m).__name__ for m in got] == ["FgFrame", "RssSample"]
    assert got[1] == good_s and np.array_equal(got[0].mask, good_f.mask)
    assert [k for _, k, _ in r.iter_raw()][-1] == keys.occupancy("lab")
