"""socialdrive.centrality.lateral: lane changes, cut-ins, the lateral degree and lane-aware closeness, each
against a case computed by hand."""

import doctest
import math

import numpy as np
import pytest

import socialdrive.centrality.lateral as lateral
from socialdrive.centrality import closeness_centrality


def on_road(x, lanes, lane_width=4.0):
    """positions (T, N, 2) from x (T, N) and lanes (T, N); NaN x: absent."""
    x = np.asarray(x, float)
    lanes = np.asarray(lanes, float)
    return np.stack([x, np.where(np.isnan(x), np.nan, lanes * lane_width)], axis=-1)


def test_docstring_examples():
    assert doctest.testmod(lateral).failed == 0


def test_lane_changes_sign_and_absence():
    # vehicle 0: 1 -> 0 (left) -> 2 (two lanes right, one change); vehicle 1 is absent at frame 1
    # and reappears in another lane: not a change (no consecutive presence).
    x = np.array([[0.0, 10.0], [1.0, np.nan], [2.0, 12.0], [3.0, 13.0]])
    lanes = np.array([[1, 1], [0, -1], [2, 2], [2, 2]])
    out = lateral.lane_changes(lanes, on_road(x, lanes))
    assert out[:, 0].tolist() == [0.0, -1.0, 2.0, 0.0]
    assert out[:, 1].tolist() == [0.0, 0.0, 0.0, 0.0]


def test_lane_change_rate_by_hand():
    # 4 consecutive-present intervals of 0.5 s = 2 s = 1/30 min; changes at frames 1 (right) and 3 (left).
    x = np.zeros((5, 1))
    lanes = np.array([[0], [1], [1], [0], [0]])
    pos = on_road(x, lanes)
    assert lateral.lane_change_rate(lanes, pos, 0.5)[0] == pytest.approx(2 * 30.0)
    assert lateral.lane_change_rate(lanes, pos, 0.5, side="left")[0] == pytest.approx(30.0)
    assert lateral.lane_change_rate(lanes, pos, 0.5, side="right")[0] == pytest.approx(30.0)
    # never present at two consecutive frames: NaN
    lone = on_road(np.array([[0.0], [np.nan], [0.0]]), np.zeros((3, 1)))
    assert math.isnan(lateral.lane_change_rate(np.zeros((3, 1)), lone, 1.0)[0])


def _cut_in_case():
    """Vehicle 0 (25 m/s) moves from lane 1 into lane 0 at frame 1, between vehicle 1 (18 m
    behind it then, 20 m/s, brakes 3 m/s^2 for one second) and vehicle 2 (40 m ahead); vehicle 3
    is further back in lane 0 and vehicle 4 stays in lane 1."""
    dt = 1.0
    x = np.array(
        [
            [0.0, -20.0, 40.0, -60.0, 10.0],
            [25.0, 2.0, 65.0, -40.0, 35.0],
            [50.0, 22.0, 90.0, -20.0, 60.0],
            [75.0, 39.0, 115.0, 0.0, 85.0],
        ]
    )
    v = np.array(
        [
            [25.0, 20.0, 25.0, 20.0, 25.0],
            [25.0, 20.0, 25.0, 20.0, 25.0],
            [25.0, 17.0, 25.0, 20.0, 25.0],
            [25.0, 17.0, 25.0, 20.0, 25.0],
        ]
    )
    lanes = np.array([[1, 0, 0, 0, 1], [0, 0, 0, 0, 1], [0, 0, 0, 0, 1], [0, 0, 0, 0, 1]])
    return on_road(x, lanes), v, lanes, dt


def test_cut_ins_gaps_and_imposed_braking_by_hand():
    pos, v, lanes, dt = _cut_in_case()
    ev = lateral.cut_ins(pos, v, lanes, dt, length=5.0, horizon=2.0)
    assert ev["frame"].tolist() == [1] and ev["vehicle"].tolist() == [0] and ev["side"].tolist() == [-1]
    assert ev["follower"].tolist() == [1]
    assert ev["rear_gap"][0] == pytest.approx(25.0 - 2.0 - 5.0)  # 18 m
    assert ev["rear_time_gap"][0] == pytest.approx(18.0 / 20.0)  # 0.9 s
    assert ev["front_gap"][0] == pytest.approx(65.0 - 25.0 - 5.0)  # 35 m
    # follower's dv/dt by central differences: frame 1: (17 - 20) / 2 = -1.5, frame 2: (17 - 20) / 2
    # = -1.5, frame 3 (backward): 0. Largest braking in frames 1..3: 1.5 m/s^2.
    assert ev["imposed_braking"][0] == pytest.approx(1.5)
    # a horizon of 0 looks at the change's own frame only
    assert lateral.cut_ins(pos, v, lanes, dt, horizon=0.0)["imposed_braking"][0] == pytest.approx(1.5)


def test_cut_in_without_follower_or_with_a_stopped_one():
    x = np.array([[0.0, 30.0], [10.0, 30.0]])
    lanes = np.array([[1, 0], [0, 0]])
    v = np.array([[10.0, 0.0], [10.0, 0.0]])
    ev = lateral.cut_ins(on_road(x, lanes), v, lanes, 1.0)
    # vehicle 1 (stopped) is ahead: no follower; gap ahead 30 - 10 - 5 = 15 m
    assert ev["follower"].tolist() == [-1] and np.isinf(ev["rear_gap"][0]) and ev["imposed_braking"][0] == 0.0
    assert ev["front_gap"][0] == pytest.approx(15.0)
    x2 = np.array([[20.0, 0.0], [30.0, 0.0]])
    ev2 = lateral.cut_ins(on_road(x2, lanes), v, lanes, 1.0)
    assert ev2["follower"].tolist() == [1] and ev2["rear_gap"][0] == pytest.approx(25.0)
    assert np.isinf(ev2["rear_time_gap"][0])  # a stopped follower: infinite time gap


def test_no_lane_change_no_events():
    x = np.cumsum(np.ones((5, 3)), axis=0) + np.array([0.0, 20.0, 40.0])
    lanes = np.zeros((5, 3))
    ev = lateral.cut_ins(on_road(x, lanes), np.ones((5, 3)), lanes, 0.2)
    assert all(len(a) == 0 for a in ev.values())
    assert (lateral.cut_in_degree(on_road(x, lanes), np.ones((5, 3)), lanes, 2.0) == 0).all()


def test_cut_in_degree_by_hand():
    pos, v, lanes, dt = _cut_in_case()
    # behind vehicle 0 in lane 0 at frame 1: vehicle 1 (gap 18 m / 20 m/s = 0.9 s) and vehicle 3
    # (25 + 40 - 5 = 60 m / 20 m/s = 3 s).
    assert lateral.cut_in_degree(pos, v, lanes, 1.0)[:, 0].tolist() == [0.0, 1.0, 1.0, 1.0]
    assert lateral.cut_in_degree(pos, v, lanes, 0.9)[:, 0].tolist() == [0.0, 0.0, 0.0, 0.0]  # strictly below
    assert lateral.cut_in_degree(pos, v, lanes, 3.5)[:, 0].tolist() == [0.0, 2.0, 2.0, 2.0]
    assert lateral.cut_in_degree(pos, v, lanes, 3.5, side="right")[:, 0].tolist() == [0.0, 0.0, 0.0, 0.0]
    assert lateral.cut_in_degree(pos, v, lanes, 3.5, side="left")[:, 0].tolist() == [0.0, 2.0, 2.0, 2.0]
    # nobody else changes lane: their counts stay 0
    assert (lateral.cut_in_degree(pos, v, lanes, 3.5)[:, 1:] == 0).all()


def test_cut_in_degree_is_nan_where_absent_and_keeps_its_count():
    x = np.array([[30.0, 10.0], [55.0, 35.0], [np.nan, 55.0], [100.0, 75.0]])
    lanes = np.array([[1, 0], [0, 0], [0, 0], [0, 0]])
    v = np.full((4, 2), 20.0)
    out = lateral.cut_in_degree(on_road(x, lanes), v, lanes, 2.0)[:, 0]
    assert out[1] == 1.0 and math.isnan(out[2]) and out[3] == 1.0


def test_lane_closeness_by_hand_and_against_euclidean():
    # Frame 0: A (x 0, lane 0), B (x 20, lane 1), C (x 40, lane 0); lane cost 30 m, complete graph.
    # d(A,B) = sqrt(400 + 900), d(A,C) = 40, d(B,C) = sqrt(400 + 900).
    x = np.array([[0.0, 20.0, 40.0], [0.0, 20.0, 40.0]])
    lanes = np.array([[0, 1, 0], [0, 0, 0]])  # frame 1: B has moved into lane 0
    pos = on_road(x, lanes)
    c = lateral.lane_closeness_centrality(pos, lanes, lane_cost=30.0)
    dab = math.sqrt(400 + 900)
    assert c[0, 0] == pytest.approx(2 / (dab + 40.0))
    assert c[0, 1] == pytest.approx(2 / (2 * dab))
    assert c[1, 1] == pytest.approx(2 / 40.0)  # same lane: d = |dx|
    # Euclidean closeness (4 m a lane) moves much less at B's lane change than the lane-aware one.
    e = closeness_centrality(pos)
    assert abs(e[1, 1] - e[0, 1]) < 0.1 * abs(c[1, 1] - c[0, 1])
    # radius graph: with a radius of 25 m only same-lane neighbours within 25 m are adjacent
    r = lateral.lane_closeness_centrality(pos, lanes, lane_cost=30.0, radius=25.0)
    assert r[0].tolist() == [0.0, 0.0, 0.0]
    assert r[1, 1] == pytest.approx(1.0 / 20.0)  # reaches A and C at 20 m each: (2 / 40) * (2 / 2)


def test_lateral_estimates_by_hand():
    pos, v, lanes, dt = _cut_in_case()
    est = lateral.lateral_estimates(pos, v, lanes, dt, radius=None, lane_cost=15.0, max_time_gap=1.0, horizon=2.0)
    minutes = 3 * dt / 60.0
    row = est.loc[0]
    assert row["minutes"] == pytest.approx(minutes)
    assert row["lane_changes_per_min"] == pytest.approx(1 / minutes)
    assert row["left_per_min"] == pytest.approx(1 / minutes) and row["right_per_min"] == 0.0
    assert row["tight_cut_ins_per_min"] == pytest.approx(1 / minutes)
    assert row["imposed_braking_per_min"] == pytest.approx(1.5 / minutes)
    assert row["tight_cut_ins_per_change"] == pytest.approx(1.0)
    assert row["imposed_braking_per_change"] == pytest.approx(1.5)
    assert row["sle_lane_mean"] > 0
    assert math.isnan(est.loc[1, "imposed_braking_per_change"])  # never changed lane
    assert est.loc[1, "lane_changes_per_min"] == 0.0


@pytest.mark.parametrize(
    "call,match",
    [
        (lambda p, v, l: lateral.lane_changes(l[:, :1], p), r"lanes must have shape \(T, N\)"),
        (lambda p, v, l: lateral.lane_changes(np.where(l == 0, np.nan, l), p), "lanes must be finite"),
        (lambda p, v, l: lateral.lane_change_rate(l, p, 1.0, side="up"), "side must be one of left, right"),
        (lambda p, v, l: lateral.lane_change_rate(l, p, 0.0), "dt must be"),
        (lambda p, v, l: lateral.cut_ins(p, v, l, 1.0, length=-1.0), "length must be a finite number >= 0"),
        (lambda p, v, l: lateral.cut_ins(p, v, l, 1.0, horizon=float("nan")), "horizon must be"),
        (lambda p, v, l: lateral.cut_in_degree(p, v, l, 0.0), "max_time_gap must be a finite number > 0"),
        (lambda p, v, l: lateral.cut_in_degree(p, v[:, :2], l, 1.0), "speeds must have shape"),
        (
            lambda p, v, l: lateral.lane_closeness_centrality(p, l, lane_cost="wide"),
            "lane_cost must be a finite number > 0",
        ),
        (
            lambda p, v, l: lateral.lane_closeness_centrality(p[..., 0], l, 15.0),
            r"positions must have shape \(T, N, 2\)",
        ),
    ],
)
def test_bad_input_names_the_parameter(call, match):
    pos, v, lanes, _ = _cut_in_case()
    with pytest.raises(ValueError, match=match):
        call(pos, v, lanes)


def test_same_input_same_numbers():
    rng = np.random.default_rng(3)
    x = np.cumsum(rng.uniform(15, 30, (40, 8)), axis=0) * 0.2
    lanes = rng.integers(0, 3, (40, 8))
    lanes = np.maximum.accumulate(lanes, axis=0) % 3  # some changes
    v = rng.uniform(15, 30, (40, 8))
    pos = on_road(x, lanes)
    a = lateral.lateral_estimates(pos, v, lanes, 0.2, 15.0, 15.0)
    b = lateral.lateral_estimates(pos.copy(), v.copy(), lanes.copy(), 0.2, 15.0, 15.0)
    assert a.equals(b)
