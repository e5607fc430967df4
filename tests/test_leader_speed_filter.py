"""The leader's speed re-derived from its positions in the IDM fit (FitConfig.leader_speed_filter)."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import scripted_leader_case

from socialdrive.calibration.idm_fit import (
    FIT_FIELDS,
    LEADER_SPEED_FILTERS,
    FitConfig,
    derivative_filter,
    fit_episode,
)

DT = 0.1
WINDOW = 1.1  # [s]: 11 frames, the tracker's window of experiments/tracks_recovery/interval_coverage.py


def test_fit_config_validates_the_leader_speed_filter():
    assert FitConfig().leader_speed_filter == "recorded"  # the default keeps the recorded speed
    with pytest.raises(ValueError, match=r"leader_speed_filter='savgol3' must be one of recorded, savgol2, savgol4"):
        FitConfig(leader_speed_filter="savgol3")
    with pytest.raises(ValueError, match=r"leader_speed_window=0.0 s must be > 0 to re-derive"):
        FitConfig(leader_speed_filter="savgol4", leader_speed_window=0.0)
    assert LEADER_SPEED_FILTERS == ("recorded", "savgol2", "savgol4")


def test_order_4_derivative_is_exact_on_smooth_stretches_and_rounds_off_a_kink_less():
    t = np.arange(0, 30, DT)
    v = np.interp(t, [0, 10, 20, 30], [20.0, 10.0, 10.0, 16.0])  # brake at 1 m/s^2, hold, speed up
    x = np.concatenate(([0.0], np.cumsum(0.5 * (v[:-1] + v[1:])) * DT))  # trapezoid: exact for this v
    err = {k: np.abs(derivative_filter(x, DT, WINDOW, k) - v) for k in (2, 4)}
    smooth = np.abs(((t + 1.0) % 10.0) - 1.0) > 0.6  # more than half a window from a kink (and the ends)
    smooth[:6] = smooth[-6:] = False
    for k in (2, 4):
        assert err[k][smooth].max() < 1e-9, k  # both are exact where the acceleration is constant
    assert err[2].max() > 0.05  # order 2 rounds the kink off: about window x jump / 11
    assert err[4].max() < 0.5 * err[2].max()


@pytest.fixture(scope="module")
def derived_case():
    """The controlled case of interval_coverage.py, derived mode: the moderate preset behind the 40-s
    scripted leader (trapezoidal positions), 0.1 m noise on both vehicles' positions (draw 0)."""
    truth, _, nl, nf = scripted_leader_case("moderate", draw=0, trapezoid=True, dt=DT)
    fv = derivative_filter(nf, DT, WINDOW, 2)

    def fit(leader_v, **changes):
        cfg = FitConfig(fit_dt=DT, leader_speed_window=WINDOW, maxiter=25).replace(**changes)
        return fit_episode(nl, leader_v, nf, DT, 5.0, follower_v=fv, config=cfg)

    return truth, nl, fit


def test_re_derived_speed_replaces_the_recorded_one_and_its_noise_is_propagated_through_the_same_filter(
    derived_case,
):
    truth, nl, fit = derived_case
    keys = [f"{f}{s}" for f in FIT_FIELDS for s in ("", "_lo", "_hi", "_lo_given_leader", "_hi_given_leader")]
    # order 2 re-derived from the positions == the same order-2 derivative given as the recorded speed,
    # estimates and intervals alike: the recorded speed passed in is not used
    re2 = fit(np.zeros(len(nl)), leader_speed_filter="savgol2")
    rec2 = fit(derivative_filter(nl, DT, WINDOW, 2))
    assert [re2[k] for k in keys] == [rec2[k] for k in keys]
    # order 4: the same estimates and profile intervals as its derivative given as the recorded speed,
    # but the leader's noise is propagated through the order-4 filter, not the order-2 one the
    # recorded speed is taken to come from (the follower's dynamics average most of the extra
    # high-frequency speed noise out: the widened intervals differ, by little)
    re4 = fit(np.full(len(nl), 99.0), leader_speed_filter="savgol4")
    rec4 = fit(derivative_filter(nl, DT, WINDOW, 4))
    for f in FIT_FIELDS:
        for s in ("", "_lo_given_leader", "_hi_given_leader"):
            assert re4[f + s] == rec4[f + s], f + s
        assert re4[f"{f}_hi"] - re4[f"{f}_lo"] > re4[f"{f}_hi_given_leader"] - re4[f"{f}_lo_given_leader"], f
    assert any(re4[f"{f}_hi"] != rec4[f"{f}_hi"] for f in FIT_FIELDS)
    # and the re-derived fit recovers the driver, its intervals holding the truth
    for f in ("time_headway", "min_gap", "max_accel"):
        assert re4[f"{f}_identified"], re4["not_identified"]
        assert re4[f"{f}_lo"] <= getattr(truth, f) <= re4[f"{f}_hi"], f
