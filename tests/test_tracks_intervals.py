"""The leader's measurement error propagated into the IDM fit's intervals (calibration.idm_intervals)."""

from __future__ import annotations

import pytest
from helpers import scripted_leader_case
from scipy.signal import savgol_filter

from socialdrive.calibration.idm_fit import FIT_FIELDS, FitConfig, estimate_leader_noise, fit_episode

DT = 0.1


@pytest.fixture(scope="module")
def noisy_leader_case():
    """The controlled case of experiments/tracks_recovery/interval_coverage.py: the aggressive preset
    behind a 40-s scripted leader at 10 Hz, 0.1 m noise on both vehicles' positions (draw 1), the
    leader's true speed."""
    truth, v_l, nl, nf = scripted_leader_case("aggressive", draw=1, trapezoid=False, dt=DT)
    fv = savgol_filter(nf, 11, 2, deriv=1, delta=DT)

    def fit(**changes):
        cfg = FitConfig(fit_dt=DT, leader_speed_window=0.0).replace(**changes)
        return fit_episode(nl, v_l, nf, DT, 5.0, follower_v=fv, config=cfg)

    return truth, nl, fit


def test_leader_noise_is_estimated_from_the_positions(noisy_leader_case):
    _, nl, _ = noisy_leader_case
    assert estimate_leader_noise(nl) == pytest.approx(0.1, rel=0.15)


def test_intervals_with_the_leader_propagated_hold_the_truth_where_the_conditional_ones_did_not(noisy_leader_case):
    truth, _, fit = noisy_leader_case
    new, old = fit(), fit(leader_draws=0)
    d0 = truth.min_gap
    # conditional on the recorded leader the min_gap interval misses the truth ...
    assert old["min_gap_hi"] < d0 and old["min_gap_identified"]
    assert old["min_gap_hi"] == pytest.approx(new["min_gap_hi_given_leader"])
    # ... with the leader's 0.1 m propagated it holds it, and is still identified
    assert new["min_gap_lo"] <= d0 <= new["min_gap_hi"] and new["min_gap_identified"]
    assert new["time_headway_lo"] <= truth.time_headway <= new["time_headway_hi"]
    assert new["leader_noise"] == pytest.approx(0.1, rel=0.15)
    for f in FIT_FIELDS:
        assert new[f] == old[f]  # only the intervals change
        assert new[f"{f}_lo"] <= old[f"{f}_lo"] and new[f"{f}_hi"] >= old[f"{f}_hi"]


def test_propagation_is_deterministic_and_absent_for_an_exact_leader(noisy_leader_case):
    _, _, fit = noisy_leader_case
    a, b = fit(seed=3), fit(seed=3)
    assert all(a[f"{f}_lo"] == b[f"{f}_lo"] and a[f"{f}_hi"] == b[f"{f}_hi"] for f in FIT_FIELDS)
    exact = fit(leader_noise=0.0)
    assert all(exact[f"{f}_lo"] == exact[f"{f}_lo_given_leader"] for f in FIT_FIELDS)
    with pytest.raises(ValueError, match="leader_noise"):
        FitConfig(leader_noise=-0.1)
