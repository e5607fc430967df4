import math

import numpy as np
import pytest

from socialdrive.traffic.metrics import bootstrap_ci, collided_kinds, episode_metrics, summarize, wilson_interval
from socialdrive.traffic.recording import Recorder
from socialdrive.traffic.scenarios import default_layout
from socialdrive.traffic.state import TrafficState
from socialdrive.traffic.trajectory import Trajectory


def hand_trajectory(**overrides):
    """Two vehicles over 3 frames 1 s apart: an AV at 10 m/s in lane 0 and the mission HV at
    5 m/s that changes from lane 1 to lane 0 and is crashed from frame 2 on, 3 m behind the AV."""
    x = np.array([[0.0, -10.0], [10.0, -5.0], [20.0, 0.0]])
    x[2, 1] = 17.0  # the HV moves 22 m along and 4 m across in the last second
    fields = dict(
        x=x,
        y=np.array([[0.0, 4.0], [0.0, 4.0], [0.0, 0.0]]),
        vx=np.array([[10.0, 5.0], [10.0, 5.0], [10.0, 5.0]]),
        vy=np.zeros((3, 2)),
        heading=np.zeros((3, 2)),
        lane=np.array([[0, 1], [0, 1], [0, 0]]),
        crashed=np.array([[False, False], [False, False], [False, True]]),
        kind=np.array(["AV", "HV"]),
        is_mission=np.array([False, True]),
        dt=1.0,
        mission_status="failed",
    )
    fields.update(overrides)
    return Trajectory(**fields)


def test_episode_metrics_on_hand_built_trajectory():
    m = episode_metrics(hand_trajectory())
    assert m["crashed"] is True and m["n_crashed"] == 1
    assert m["mission_failed"] is True and m["mission_success"] is False
    assert m["distance_travelled_av"] == pytest.approx(20.0)
    assert m["distance_travelled_all"] == pytest.approx((20.0 + 5.0 + math.hypot(22.0, 4.0)) / 2)
    assert m["mean_speed_av"] == pytest.approx(10.0)
    assert m["mean_speed_hv"] == pytest.approx(5.0)
    assert m["mean_speed_all"] == pytest.approx(7.5)
    assert m["lane_changes"] == 1
    # 2 vehicles x 2 intervals of 1 s = 4 vehicle-seconds = 1/15 vehicle-minute
    assert m["lane_changes_per_vehicle_minute"] == pytest.approx(15.0)
    assert m["collided_kinds"] == ["AV-M"]
    assert m["n_frames"] == 3 and m["duration"] == pytest.approx(2.0)


def test_absent_frames_and_no_avs():
    t = hand_trajectory(kind=np.array(["HV", "HV"]), mission_status="success", crashed=np.zeros((3, 2), dtype=bool))
    t.x[1, 1] = np.nan  # absent in the middle frame: no distance credited across the gap
    m = episode_metrics(t)
    assert math.isnan(m["distance_travelled_av"]) and math.isnan(m["mean_speed_av"])
    assert m["distance_travelled_all"] == pytest.approx((20.0 + 0.0) / 2)
    # Physically merged, but no recorded decision: a failure by the authors' rule.
    assert m["mission_success"] and m["mission_completed"] and m["mission_failed"] and not m["crashed"]
    assert m["collided_kinds"] == []
    # a lane change is only counted between present frames
    assert m["lane_changes"] == 0


def test_crash_with_lane_end_is_road():
    t = hand_trajectory(x=np.array([[0.0, 100.0], [10.0, 105.0], [20.0, 110.0]]))
    assert collided_kinds(t) == ["M-road"]


def test_wilson_interval_known_values():
    lo, hi = wilson_interval(5, 10)
    assert (round(lo, 4), round(hi, 4)) == (0.2366, 0.7634)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == 1.0
    assert all(math.isnan(v) for v in wilson_interval(0, 0))
    with pytest.raises(ValueError, match="successes"):
        wilson_interval(3, 2)


def test_bootstrap_ci_is_seeded_and_brackets_the_mean():
    values = np.random.default_rng(1).normal(10.0, 2.0, size=50)
    a, b = bootstrap_ci(values), bootstrap_ci(values)
    assert a == b
    assert a[0] < values.mean() < a[1]
    assert bootstrap_ci([3.0, 3.0]) == (3.0, 3.0)
    assert all(math.isnan(v) for v in bootstrap_ci([float("nan")]))


def test_summarize_keys_and_rates():
    ms = [
        episode_metrics(hand_trajectory()),
        episode_metrics(hand_trajectory(mission_status="success", crashed=np.zeros((3, 2), dtype=bool))),
    ]
    s = summarize(ms)
    for key in ("episodes", "crash_rate", "mission_failure_rate", "distance_travelled_av", "distance_travelled_all"):
        assert key in s
        if key != "episodes":
            assert len(s[f"{key}_ci"]) == 2
    assert s["episodes"] == 2 and s["crash_rate"] == 0.5 and s["mission_failure_rate"] == 1.0
    assert s["mission_completed_rate"] == 0.5 and len(s["mission_completed_rate_ci"]) == 2
    assert s["crash_rate_ci"][0] <= 0.5 <= s["crash_rate_ci"][1]
    assert s["distance_travelled_av"] == pytest.approx(20.0)


def _state(x, lane, present, crashed, mission_done):
    n = len(x)

    def f(v):
        return np.array([v], dtype=float)

    return TrafficState(
        x=f(x),
        y=f(np.array(lane) * 4.0),
        vx=np.full((1, n), 10.0),
        vy=np.zeros((1, n)),
        speed=np.full((1, n), 10.0),
        heading=np.zeros((1, n)),
        lane=np.array([lane]),
        target_lane=np.array([lane]),
        present=np.array([present]),
        crashed=np.array([crashed]),
        target_speed=np.full((1, n), np.nan),
        is_av=np.array([True, False]),
        is_mission=np.array([False, True]),
        time=np.zeros(1),
        mission_done=np.array([mission_done]),
        mission_time=np.full(1, np.nan),
        episode=np.array([7]),
        layout=default_layout("merge"),
    )


def test_recorder_builds_trajectory_and_status():
    rec = Recorder(dt=0.5, meta={"scenario": "merge"})
    rec.add(_state([0.0, 0.0], [0, 3], [True, True], [False, False], False))
    rec.add(_state([5.0, 5.0], [0, 2], [True, True], [False, False], False))
    rec.add(_state([10.0, 10.0], [0, 2], [False, True], [False, False], True))
    t = rec.build()
    assert t.x.shape == (3, 2) and t.dt == 0.5
    assert np.isnan(t.x[2, 0]) and t.lane[2, 0] == -1
    assert t.mission_status == "success" and t.meta["episode"] == 7
    assert list(t.kind) == ["AV", "HV"] and list(t.is_mission) == [False, True]
    assert episode_metrics(t)["lane_changes"] == 1
    rec2 = Recorder(dt=1.0)
    rec2.add(_state([0.0, 0.0], [0, 3], [True, True], [False, False], False))
    assert rec2.build(final=False).mission_status == "running"
    assert rec2.build(final=True).mission_status == "failed"
    with pytest.raises(ValueError, match="no frames"):
        Recorder(dt=1.0).build()
