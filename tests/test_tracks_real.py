"""The IDM fit on real recordings: NGSIM I-80 leader-follower pairs in stop-and-go traffic
(tests/data/README.md), not constructed tracks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from socialdrive.calibration.idm_fit import FIT_FIELDS, FitConfig, fit_episode, literature_prior

DATA = Path(__file__).parent / "data"
PAIRS = ("1003-996", "1014-1003", "1073-1057")


def episode(pairs, pair_id):
    g = pairs[pairs["pair_id"] == pair_id].sort_values("frame_id")
    assert (np.diff(g["frame_id"]) == 1).all()
    lf, ll = float(g["v_length"].iloc[0]), float(g["preceding_length"].iloc[0])
    # local_y is the front bumper: the centres lie half a length behind
    return (
        g["preceding_local_y"].to_numpy() - ll / 2,
        g["preceding_vel"].to_numpy(),
        g["local_y"].to_numpy() - lf / 2,
        0.1,
        (lf + ll) / 2,
    ), g


@pytest.fixture(scope="module")
def fits():
    pairs = pd.read_parquet(DATA / "ngsim_i80_pairs.parquet")
    out = {}
    for pid in PAIRS:
        args, g = episode(pairs, pid)
        out[pid] = {
            prior: fit_episode(
                *args,
                follower_v=g["v_vel"].to_numpy(),
                config=FitConfig(),
                prior=literature_prior() if prior == "literature" else None,
            )
            for prior in ("none", "literature")
        }
        out[pid]["gap_per_speed"] = float(
            np.median(((g["preceding_local_y"] - g["local_y"] - g["preceding_length"]) / g["v_vel"])[g["v_vel"] > 1.0])
        )
    return out


def test_the_excerpt_is_what_its_readme_says():
    pairs = pd.read_parquet(DATA / "ngsim_i80_pairs.parquet")
    assert len(pairs) == 68339 and pairs["pair_id"].nunique() == 142
    assert set(pairs["lane_id"]) == {1, 2, 3}
    assert 1.9 < pairs["v_vel"].min() < 2.0 and 21.9 < pairs["v_vel"].max() < 22.0
    assert (DATA / "ngsim_i80_pairs.parquet").stat().st_size < 1_000_000


def test_without_prior_real_congested_drivers_give_corner_solutions(fits):
    at_bound = sum(fits[p]["none"][f"{f}_status"] == "at bound" for p in PAIRS for f in FIT_FIELDS)
    assert at_bound >= 6  # of 15: desired speeds at 10 or 50 m/s, d0 at 0.1 m, ...
    for p in PAIRS:
        fit = fits[p]["none"]
        assert fit["rmspe"] < 0.2
        assert fit["n_eff"] < 0.2 * fit["steps"]  # model error: residuals persist for seconds


def test_the_literature_prior_keeps_corner_solutions_out_and_identifies_the_time_headway(fits):
    for p in PAIRS:
        fit = fits[p]["literature"]
        assert fit["time_headway_identified"], fit["not_identified"]
        assert 0.8 <= fit["time_headway"] <= 2.6
        assert fit["time_headway_lo"] < fit["time_headway"] < fit["time_headway_hi"]
        # congested data (speeds <= 16 m/s, no free flow): the desired speed is never identified
        assert not fit["desired_speed_identified"] and fit["free_flow_seconds"] < 5.0
        assert 22.0 <= fit["desired_speed"] <= 40.0
        for f in ("time_headway", "min_gap"):
            assert fit[f"{f}_status"] != "at bound", (p, f)
        # the prior costs little spacing error
        assert fit["rmspe"] <= 1.35 * fits[p]["none"]["rmspe"]
        # T0 of the same order as the measured gap / speed of this driver
        assert 0.5 * fits[p]["gap_per_speed"] <= fit["time_headway"] <= 2.0 * fits[p]["gap_per_speed"]
