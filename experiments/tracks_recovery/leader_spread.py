"""Check of the linearised leader propagation (calibration.idm_intervals): the spread of full re-fits.

    python experiments/tracks_recovery/leader_spread.py

The controlled case of ``interval_coverage.py`` (40 s at 10 Hz, leader speed derived from its
positions by a 1.1 s Savitzky-Golay derivative), the follower's noise held fixed (seed 7) and 25
independent draws of 0.1 m noise on the leader's positions, each fitted in full (global search).
Prints per preset and field (T0, d0, a_max, a_des; log-parameters) the standard deviation of the
25 estimates next to the median standard deviation the propagation attributes to the leader
(backed out of the upper side of each interval: ``sqrt(h^2 - h_given^2) / 1.96``).
"""

import numpy as np
from scipy.signal import savgol_filter

from socialdrive.calibration.idm_fit import FIT_FIELDS, FitConfig, fit_episode, simulate_gap
from socialdrive.calibration.synthetic import leader_speed
from socialdrive.traffic import presets

DT = 0.1
v_l = leader_speed(40.0, DT, np.random.default_rng(5))
x_l = 60.0 + np.concatenate(([0.0], np.cumsum(v_l[:-1]) * DT))
for name in ("aggressive", "conservative"):
    truth = presets.paper()[name]
    gap = simulate_gap(truth, x_l, v_l, x0=0.0, v0=v_l[0], dt=DT, length=5.0)
    x_f = x_l - gap - 5.0
    nf = x_f + np.random.default_rng(7).normal(0, 0.1, len(x_l))
    fv = savgol_filter(nf, 11, 2, deriv=1, delta=DT)
    est = []
    sdl = []
    for draw in range(25):
        nl = x_l + 0.1 * np.random.default_rng(2000 + draw).standard_normal(len(x_l))
        fit = fit_episode(
            nl, savgol_filter(nl, 11, 2, deriv=1, delta=DT), nf, DT, 5.0, follower_v=fv, config=FitConfig(fit_dt=DT)
        )
        est.append([np.log(fit[f]) for f in FIT_FIELDS[1:]])
        sdl.append(
            [
                np.sqrt(
                    max(
                        (np.log(fit[f + "_hi"]) - np.log(fit[f])) ** 2
                        - (np.log(fit[f + "_hi_given_leader"]) - np.log(fit[f])) ** 2,
                        0,
                    )
                )
                / 1.96
                for f in FIT_FIELDS[1:]
            ]
        )
    print(
        name,
        "empirical sd over leader draws",
        np.std(est, axis=0).round(4),
        "linearised sd (median)",
        np.median(sdl, axis=0).round(4),
    )
