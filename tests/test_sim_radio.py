"""The radio is calibrated to the paper's Fig. 2a/2b, and the check would catch an easy radio."""

from __future__ import annotations

import numpy as np
import pytest

from rgbw_service.sim import Fig2Stats, SimConfig, fig2_statistics, generate
from rgbw_service.sim.ids import idfa_like, mac_like
from rgbw_service.sim.radio import RadioChannel
from rgbw_service.site.default import default_site

SITE = default_site()


def fig2_violations(s: Fig2Stats, *, trend: bool = False, mean: float = -1.2) -> list[str]:
    """What keeps these statistics from being the paper's (§3.1, Fig. 2a/2b).

    ``trend`` also asks for the median error to fall by more than a metre from the nearest to
    the farthest third (Fig. 2b), which needs the whole range of distances: the calibration
    walk has it, the crowd (all of it 4–8 m from every corner antenna) does not.
    """
    bad = []
    if not mean - 0.6 <= s.mean <= mean + 0.6:
        bad.append(f"mean error {s.mean:+.2f} m is not about {mean:+.1f} m")
    if not 1.5 <= s.std <= 4.0:
        bad.append(f"sd {s.std:.2f} m is not a spread of several metres")
    if s.iqr < 1.5:
        bad.append(f"IQR {s.iqr:.2f} m too narrow")
    if trend and not s.far_median < s.near_median - 1.0:
        bad.append("the error does not grow more negative with distance")
    if not s.far_iqr > 1.25 * s.near_iqr:
        bad.append("the error does not widen with distance")
    if s.share_gt_1_5m < 0.4:
        bad.append(f"only {s.share_gt_1_5m:.0%} of radii are off by > 1.5 m")
    if not 0.05 <= s.share_10db <= 0.35:
        bad.append(f"{s.share_10db:.1%} of readings are > 10 dB off the law")
    return bad


def _stats(config: SimConfig) -> Fig2Stats:
    return fig2_statistics(SITE, generate(config))


@pytest.mark.parametrize("preset", ["indoor", "outdoor"])
def test_closed_form_radius_has_the_paper_statistics(preset: str) -> None:
    s = _stats(SimConfig(preset=preset, seconds=60.0, fps=5.0, seed=0))
    assert s.n > 5000
    assert fig2_violations(s) == [], s.table()


@pytest.mark.parametrize("preset", ["indoor", "outdoor"])
def test_calibration_walk_shows_the_skew_growing_with_distance(preset: str) -> None:
    s = _stats(SimConfig(preset=preset, seconds=120.0, fps=5.0, seed=0, calibration=True))
    assert s.n > 1000
    assert fig2_violations(s, trend=True, mean=-1.4) == [], s.table()


def test_indoor_is_noisier_than_outdoor() -> None:
    indoor = _stats(SimConfig(preset="indoor", seconds=40.0, fps=5.0, seed=1))
    outdoor = _stats(SimConfig(preset="outdoor", seconds=40.0, fps=5.0, seed=1))
    assert indoor.share_10db > outdoor.share_10db


def test_an_easy_radio_fails_the_check() -> None:
    """Guards the guard: a nearly clean channel with the nominal law must not pass."""
    base = SimConfig(seconds=40.0, fps=5.0, seed=0)
    easy = base.radio.model_copy(
        update={
            "rss0_bias": 0.0,
            "beta_true": 3.5,
            "beta_spread": 0.0,
            "rss0_spread": 0.0,
            "shadow_sd": 1.0,
            "burst_rate": 0.0,
            "body_db": 0.0,
            "person_db": 0.0,
            "phone_sd": 0.0,
            "aniso_db": 0.0,
            "rician_k_db": 20.0,
        }
    )
    s = _stats(base.model_copy(update={"radio": easy}))
    assert len(fig2_violations(s)) >= 3, s.table()
    walk = base.model_copy(update={"radio": easy, "calibration": True, "seconds": 120.0})
    assert len(fig2_violations(_stats(walk), trend=True, mean=-1.4)) >= 3


def test_true_law_differs_from_the_nominal_one() -> None:
    ch = RadioChannel(SITE, SimConfig().radio, np.random.default_rng(0))
    nominal_rss0 = np.array([a.rss0 for a in SITE.antennas])
    nominal_beta = np.array([a.beta for a in SITE.antennas])
    assert np.all(np.abs(ch.beta - nominal_beta) > 0.5)
    assert np.all(ch.rss0 != nominal_rss0)
    assert len(set(np.round(ch.beta, 6))) == len(SITE.antennas), "antennas differ"


def test_device_id_formats() -> None:
    rng = np.random.default_rng(0)
    macs = {mac_like(rng) for _ in range(200)}
    assert len(macs) == 200
    assert all(int(m[:2], 16) & 0b11 == 0b10 for m in macs), "locally administered unicast"
    idfa = idfa_like(rng)
    assert len(idfa) == 36 and idfa[14] == "4"
