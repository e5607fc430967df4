"""Per-driver IDM fit, identifiability statements, episodes and MOBIL from tracks."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from socialdrive.calibration import idm_fit
from socialdrive.calibration.tracks import TracksConfig, add_leaders, fit_mobil, following_episodes, vehicle_table
from socialdrive.traffic import DriverParams
from socialdrive.traffic.drivers import equilibrium_gap, idm_acceleration

DT = 0.1


def leader(duration=40.0, seed=0):
    t = np.arange(0.0, duration, DT)
    v = 18 + 7 * np.sin(t / 4.0)
    brake = (t > 15) & (t < 25)  # a slow-down to 2 m/s and back
    v[brake] = np.interp(t[brake], [15, 19, 21, 25], [18 + 7 * np.sin(15 / 4.0), 2.0, 2.0, 15.0])
    return t, 50.0 + np.cumsum(v) * DT, v


def test_simulate_gap_is_the_idm_of_traffic_drivers():
    p = DriverParams()
    _, x_l, v_l = leader(5.0)
    gap = idm_fit.simulate_gap(p, x_l, v_l, x0=0.0, v0=18.0, dt=DT, length=5.0)
    a0 = float(idm_acceleration(p, 18.0, x_l[0] - 5.0, 18.0 - v_l[0]))
    v1 = 18.0 + a0 * DT
    assert gap[1] == pytest.approx(x_l[1] - 0.5 * (18.0 + v1) * DT - 5.0)
    assert idm_fit.rmspe(gap, gap) == 0.0


@pytest.mark.parametrize(
    "truth",
    [
        DriverParams(time_headway=0.6, min_gap=1.0, max_accel=4.0, comfort_decel=6.0, desired_speed=28.0),
        DriverParams(time_headway=2.0, min_gap=4.0, max_accel=1.2, comfort_decel=2.0, desired_speed=28.0),
    ],
)
def test_fit_recovers_a_known_driver_under_noise_and_its_intervals_hold_the_truth(truth):
    rng = np.random.default_rng(1)
    _, x_l, v_l = leader()
    gap = idm_fit.simulate_gap(truth, x_l, v_l, x0=0.0, v0=v_l[0], dt=DT, length=5.0)
    x_f = x_l - gap - 5.0
    fit = idm_fit.fit_episode(
        x_l + rng.normal(0, 0.1, len(x_l)),
        v_l,
        x_f + rng.normal(0, 0.1, len(x_l)),
        DT,
        5.0,
        follower_v=np.gradient(x_f, DT),
        config=idm_fit.FitConfig(maxiter=60),
    )
    for name in ("time_headway", "min_gap", "max_accel"):
        assert fit[f"{name}_identified"], fit["not_identified"]
        # 6 %: below the worst median error of an identified field in the recovery experiment's README
        # (6.6 %, the aggressive drivers' a_max; 0.6-4.6 % for T0 and d0); measured here: at most 1.9 %
        assert fit[name] == pytest.approx(getattr(truth, name), rel=0.06), name
        assert fit[f"{name}_lo"] <= getattr(truth, name) <= fit[f"{name}_hi"], name
        assert fit[f"{name}_lo"] < fit[name] < fit[f"{name}_hi"]
    assert fit["rmspe"] < 0.05
    assert fit["n_eff"] > 0.5 * fit["steps"]  # white measurement noise: nearly every step counts
    # T0 and d0 trade against each other: their correlation is strongly negative.
    assert fit["corr_time_headway__min_gap"] < -0.5
    assert set(idm_fit.correlation_columns()) <= set(fit)


def test_steady_following_identifies_neither_desired_speed_nor_braking_nor_both_gap_terms():
    truth = DriverParams(time_headway=1.5, min_gap=2.0, max_accel=2.0, comfort_decel=3.0, desired_speed=35.0)
    t = np.arange(0.0, 30.0, DT)
    v_l = np.full(len(t), 12.0)  # a steady leader far below the desired speed, the follower in equilibrium
    x_l = 80.0 + v_l * t
    gap = idm_fit.simulate_gap(
        truth, x_l, v_l, x0=80.0 - 5.0 - float(equilibrium_gap(truth, 12.0)), v0=12.0, dt=DT, length=5.0
    )
    noise = np.random.default_rng(0).normal(0, 0.1, len(t))
    fit = idm_fit.fit_episode(x_l, v_l, x_l - gap - 5.0 + noise, DT, 5.0, v0=12.0, config=idm_fit.FitConfig(maxiter=30))
    assert not fit["desired_speed_identified"]
    assert not fit["comfort_decel_identified"]
    # One gap, one speed: only d0 + v T0 is seen, not both terms.
    assert not (fit["time_headway_identified"] and fit["min_gap_identified"])
    assert fit["comfort_decel_status"] in ("wide", "at bound") and "comfort_decel: " in fit["not_identified"]
    # The interval of a field the data cannot pin down spans most of its range.
    lo, hi = idm_fit.FitConfig().bounds["comfort_decel"]
    assert np.log(fit["comfort_decel_hi"] / fit["comfort_decel_lo"]) > 0.25 * np.log(hi / lo)
    assert fit["desired_speed_status"] != "identified"


def test_desired_speed_needs_free_flow_and_the_prior_keeps_corner_solutions_out():
    """A congested episode (a stop-and-go leader, 2-14 m/s) with a driver of v0 30 m/s: without a
    prior the desired speed is whatever trades best against T0 / a_max; it is never identified
    ("congested"), and the literature prior brings it to the published range."""
    truth = DriverParams(time_headway=1.2, min_gap=2.0, max_accel=1.5, comfort_decel=2.0, desired_speed=30.0)
    t = np.arange(0.0, 50.0, DT)
    v_l = 8.0 + 6.0 * np.sin(t / 5.0)
    x_l = 30.0 + np.cumsum(v_l) * DT
    gap = idm_fit.simulate_gap(truth, x_l, v_l, x0=0.0, v0=v_l[0], dt=DT, length=5.0)
    noise = np.random.default_rng(3).normal(0, 0.1, (2, len(t)))
    args = (x_l + noise[0], v_l, x_l - gap - 5.0 + noise[1], DT, 5.0)
    none = idm_fit.fit_episode(*args, v0=v_l[0], config=idm_fit.FitConfig(maxiter=30))
    lit = idm_fit.fit_episode(*args, v0=v_l[0], config=idm_fit.FitConfig(maxiter=30), prior=idm_fit.literature_prior())
    for fit in (none, lit):
        assert fit["free_flow_seconds"] < 5.0
        assert not fit["desired_speed_identified"]
        assert fit["desired_speed_status"] in ("congested", "wide", "at bound")
    assert 22.0 <= lit["desired_speed"] <= 40.0
    assert lit["prior"] == "literature" and none["prior"] == "none"
    assert lit["time_headway"] == pytest.approx(1.2, rel=0.2) and lit["time_headway_identified"]
    # the estimate without prior is kept beside the one with it
    assert lit["desired_speed_noprior"] == pytest.approx(none["desired_speed"], rel=1e-6)


def test_effective_samples_gap_speed_fit_and_priors():
    rng = np.random.default_rng(0)
    assert idm_fit.effective_samples(rng.normal(size=4000)) == pytest.approx(4000, rel=0.1)
    ar = np.zeros(4000)
    e = rng.normal(size=4000)
    for i in range(1, 4000):
        ar[i] = 0.95 * ar[i - 1] + e[i]
    assert idm_fit.effective_samples(ar) == pytest.approx(4000 * 0.05 / 1.95, rel=0.5)
    v = np.linspace(2.0, 15.0, 50)
    direct = idm_fit.gap_speed_fit(2.5 + 1.3 * v + rng.normal(0, 0.05, 50), v)
    assert direct["T"] == pytest.approx(1.3, abs=0.02) and direct["s0"] == pytest.approx(2.5, abs=0.2)
    lit = idm_fit.literature_prior()
    assert np.exp(lit.mu["time_headway"]) == pytest.approx(np.sqrt(0.8 * 1.8))
    pop = idm_fit.population_prior({"time_headway": np.array([1.0, 1.1, 1.2, 1.3, 1.4, 9.0])})
    assert np.exp(pop.mu["time_headway"]) == pytest.approx(1.25, rel=0.01)  # the median: robust to 9 s
    assert pop.source["time_headway"] == "population: 6 identified drivers"
    assert pop.mu["min_gap"] == lit.mu["min_gap"] and pop.source["min_gap"].startswith("literature")


def test_fit_config_validates_bounds():
    with pytest.raises(ValueError, match="bounds must give exactly"):
        idm_fit.FitConfig(bounds={"time_headway": (0.1, 3.0)})
    with pytest.raises(ValueError, match=r"bounds\['min_gap'\]"):
        idm_fit.FitConfig(bounds={**idm_fit.FitConfig().bounds, "min_gap": (5.0, 1.0)})


def _constant_speed_tracks(n_frames, cars, lane_change):
    """Tracks at 10 Hz of 4-m vehicles driving along +x at constant speeds: ``cars`` holds
    (vehicle, x at frame 0, speed, lane); ``lane_change`` (vehicle, frame, lane) moves one of them
    to another lane from that frame on. Returns (the tracks, their vehicle table)."""
    frames = np.arange(n_frames)
    rows = []
    for vehicle, x0, v, lane in cars:
        lanes = np.full(n_frames, lane)
        if vehicle == lane_change[0]:
            lanes[lane_change[1] :] = lane_change[2]
        rows.append(
            pd.DataFrame(
                {
                    "frame": frames,
                    "vehicle": vehicle,
                    "x": x0 + v * frames * DT,
                    "y": 0.0,
                    "vx": v,
                    "vy": 0.0,
                    "lane": lanes,
                }
            )
        )
    header = {"n_vehicles": len(cars), "meta": {"length": [4.0] * len(cars), "direction": ["+x"] * len(cars)}}
    return pd.concat(rows, ignore_index=True), vehicle_table(header)


def test_leaders_and_episodes_follow_lanes_directions_and_gaps():
    # 15 s at 10 Hz, all at 20 m/s; 2 cuts in between 0 and 1 at 10 s
    cars = ((0, 0.0, 20.0, 1), (1, 30.0, 20.0, 1), (2, 10.0, 20.0, 2), (3, 200.0, 20.0, 1))
    df, vehicles = _constant_speed_tracks(150, cars, lane_change=(2, 100, 1))
    d = add_leaders(df, vehicles)
    first = d[(d["frame"] == 0) & (d["vehicle"] == 0)].iloc[0]
    assert first["leader"] == 1 and first["gap"] == pytest.approx(26.0)
    eps = following_episodes(d, DT, TracksConfig(min_episode=4.0, max_gap=80.0))
    got = {(int(r.vehicle), int(r.leader)): (int(r.first_frame), int(r.last_frame)) for r in eps.itertuples()}
    # 0 behind 1 until 2 cuts in; then 0 behind 2 (5 s); 2 behind 1 from the cut-in; 1's leader 3 is too far.
    assert got == {(0, 1): (0, 99), (0, 2): (100, 149), (2, 1): (100, 149)}
    assert eps["duration"].tolist() == pytest.approx([9.9, 4.9, 4.9])


def test_mobil_is_not_identifiable_without_lane_changes_and_recovered_with_them():
    empty = pd.DataFrame(
        {
            "vehicle": [1] * 5,
            "frame": range(5),
            "accepted": [False] * 5,
            "gain_ego": 0.5,
            "gain_others": -0.1,
            "a_new_follower": 0.0,
        }
    )
    out = fit_mobil(empty)
    assert not out["identified"] and out["reason"].startswith("not identifiable from this recording: 0 lane changes")
    rng = np.random.default_rng(0)
    ge, go = rng.uniform(-1, 2, 400), rng.uniform(-2, 1, 400)
    accepted = ge + 0.5 * go > 0.3  # a driver with politeness 0.5 and threshold 0.3 m/s^2
    inst = pd.DataFrame(
        {
            "vehicle": 1,
            "frame": range(400),
            "accepted": accepted,
            "gain_ego": ge,
            "gain_others": go,
            "a_new_follower": 0.0,
        }
    )
    fit = fit_mobil(inst)
    assert fit["identified"] and fit["accuracy"] > 0.97
    assert fit["politeness"] == pytest.approx(0.5, abs=0.1)
    assert fit["lane_change_threshold"] == pytest.approx(0.3, abs=0.1)


def test_lane_change_instances_see_the_gain_of_leaving_a_slow_leader():
    from socialdrive.calibration.tracks import lane_change_instances

    # vehicle 0 (25 m/s) closes on slow vehicle 1 (15 m/s) in lane 1 and moves to the free lane 2 at 2 s.
    cars = ((0, 0.0, 25.0, 1), (1, 45.0, 15.0, 1), (2, -100.0, 22.0, 2), (3, 150.0, 25.0, 2))
    df, vehicles = _constant_speed_tracks(100, cars, lane_change=(0, 20, 2))
    inst = lane_change_instances(add_leaders(df, vehicles), vehicles, DT, {}, TracksConfig())
    accepted = inst[inst["accepted"]]
    assert accepted[["vehicle", "frame"]].values.tolist() == [[0, 10]]  # decided 1 s before the lane id changes
    assert accepted["gain_ego"].iloc[0] > 1.0  # leaving a leader 20 m ahead closing at 10 m/s
    stays = inst[~inst["accepted"].astype(bool)]
    assert not ((stays["vehicle"] == 0) & (stays["frame"] <= 70)).any()  # none within 5 s of its change
    assert len(stays) > 0 and set(stays["vehicle"]) <= {0, 2}


def test_a_driver_recorded_in_ngsim_feet_is_fitted_in_metres(tmp_path):
    """A simulated platoon written as NGSIM rows (feet, front bumper, 10 Hz) -> import -> fit."""
    from socialdrive.calibration.synthetic import simulate_platoons
    from socialdrive.calibration.tracks import fit_drivers
    from socialdrive.traffic.tracks import FEET, import_tracks, read_tracks

    truth = DriverParams(time_headway=1.5, min_gap=3.0, max_accel=2.0, comfort_decel=3.0)
    rec = simulate_platoons(
        {"x": truth}, n_platoons=1, platoon_size=1, duration=40.0, frame_rate=10.0, noise=0.0, lanes=1, seed=2
    )
    tracks = rec["tracks"].merge(rec["tracks_meta"][["id", "drivingDirection"]], on="id")
    sign = np.where(tracks["drivingDirection"] == 1, -1.0, 1.0)  # highD direction 1 drives towards -x
    centre_x, centre_y = sign * (tracks["x"] + tracks["width"] / 2), sign * (tracks["y"] + tracks["height"] / 2)
    rows = pd.DataFrame(
        {
            "Vehicle_ID": tracks["id"],
            "Frame_ID": tracks["frame"],
            "Local_X": centre_y / FEET,
            "Local_Y": (centre_x + tracks["width"] / 2) / FEET,
            "v_Length": tracks["width"] / FEET,
            "v_Width": tracks["height"] / FEET,
            "v_Vel": 0.0,
            "Lane_ID": tracks["laneId"],
        }
    )
    path = tmp_path / "ngsim.csv"
    rows.to_csv(path, index=False)
    import_tracks(path, "ngsim", tmp_path / "t.parquet", progress=False)
    df, header = read_tracks(tmp_path / "t.parquet")
    vehicles = vehicle_table(header)
    assert vehicles["length"].tolist() == pytest.approx(rec["tracks_meta"]["width"].tolist(), abs=1e-3)
    d = add_leaders(df, vehicles)
    config = TracksConfig(fit=idm_fit.FitConfig(maxiter=30))
    episodes = following_episodes(d, header["dt"], config)
    assert len(episodes) == 1 and episodes["duration"].iloc[0] == pytest.approx(39.9)
    _, drivers = fit_drivers(d, episodes, vehicles, header["dt"], config, progress=False)
    assert drivers["time_headway"].iloc[0] == pytest.approx(1.5, rel=0.15)
    # (no interval check: noise-free positions, smoothed by the importer, leave only the smoothing's
    # tiny bias, against which any interval from the residuals is narrow)
    assert drivers["rmspe"].iloc[0] < 0.05
    assert drivers.attrs["prior"]["name"] == "literature"
