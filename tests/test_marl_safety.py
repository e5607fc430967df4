import numpy as np
import pytest
from test_marl_support import make_state

from socialdrive.marl.safety import SafetyConfig, predict_ego, prioritize, safe_mask, safety_scores
from socialdrive.traffic.state import FASTER, IDLE, LANE_LEFT, LANE_RIGHT, SLOWER

CFG = SafetyConfig(safe_th=1.5, n_steps=12, dt=0.25)


def test_free_road_every_action_scores_the_horizon():
    s = make_state([200, 600], [4, 4], [25, 25], [True, False])
    assert safety_scores(s, CFG)[0, 0].tolist() == [CFG.horizon] * 5


def test_stopped_vehicle_ahead_braking_and_changing_lane_are_safer():
    # ego at 25 m/s on lane 1, a stopped vehicle 30 m ahead on the same lane
    s = make_state([200, 230], [4, 4], [25, 0], [True, False])
    sc = safety_scores(s, CFG)[0, 0]
    assert sc[IDLE] < CFG.safe_th and sc[FASTER] <= sc[IDLE] <= sc[SLOWER]
    assert sc[LANE_LEFT] > sc[IDLE] and sc[LANE_RIGHT] > sc[IDLE]
    # the constant-speed time to close the 25 m bumper gap is 1 s; IDLE hits at about that time
    assert 0.75 <= sc[IDLE] <= 1.25


def test_vehicle_alongside_makes_the_lane_change_unsafe():
    s = make_state([200, 202], [4, 0], [25, 25], [True, False])  # neighbour beside, in lane 0
    sc = safety_scores(s, CFG)[0, 0]
    assert sc[LANE_LEFT] < CFG.safe_th
    assert sc[IDLE] == CFG.horizon and sc[LANE_RIGHT] == CFG.horizon


def test_ego_prediction_follows_meta_action_semantics():
    s = make_state([200], [0], [25], [True], target_speed=[25.0])
    x, y = predict_ego(s, [0], CFG)
    assert np.allclose(y[0, 0, LANE_LEFT], 0.0)  # no lane left of lane 0: keeps its lane
    assert y[0, 0, LANE_RIGHT, -1] > 3.5  # moves toward lane 1 (y = 4)
    np.testing.assert_allclose(x[0, 0, IDLE], 200 + 25 * CFG.dt * np.arange(1, 13))
    # FASTER targets 30 m/s: v(t) = 30 - 5 exp(-t/0.6), so it covers more than IDLE, SLOWER less
    assert x[0, 0, FASTER, -1] > x[0, 0, IDLE, -1] > x[0, 0, SLOWER, -1]
    t = CFG.horizon
    assert x[0, 0, FASTER, -1] == pytest.approx(200 + 30 * t - 5 * 0.6 * (1 - np.exp(-t / 0.6)))
    # a non-mission AV on the rightmost main lane cannot change into the merge lane
    s2 = make_state([200], [8], [25], [True])
    assert np.allclose(predict_ego(s2, [0], CFG)[1][0, 0, LANE_RIGHT], 8.0)


def test_ego_prediction_uses_the_configured_speed_grid():
    """With target speeds down to 0 m/s, SLOWER from 20 m/s targets 15 m/s (default grid: stays 20)."""
    s = make_state([200], [4], [20], [True], target_speed=[20.0])
    wide = SafetyConfig(safe_th=1.5, target_speeds=(0, 5, 10, 15, 20, 25, 30))
    t = wide.horizon
    assert predict_ego(s, [0], wide)[0][0, 0, SLOWER, -1] == pytest.approx(
        200 + 15 * t - (-5) * 0.6 * (1 - np.exp(-t / 0.6))
    )
    np.testing.assert_allclose(predict_ego(s, [0], CFG)[0][0, 0, SLOWER], predict_ego(s, [0], CFG)[0][0, 0, IDLE])


def test_threshold_zero_disables():
    scores = np.array([[0.25, 0.5, 0.25, 0.25, 0.25]])
    assert safe_mask(scores, 0.0).all()
    a, hit = prioritize(np.array([0]), np.zeros((1, 5)), scores, 0.0)
    assert a.tolist() == [0] and not hit.any()


def test_testing_is_greedy_among_safe_actions_and_none_safe_takes_the_highest_score():
    q = np.array([[5.0, 1.0, 4.0, 3.0, 0.0], [5.0, 1.0, 4.0, 3.0, 0.0], [5.0, 1.0, 4.0, 3.0, 0.0]])
    scores = np.array(
        [
            [0.5, 3.0, 1.0, 3.0, 3.0],  # 0 and 2 unsafe: best safe Q is action 3
            [3.0, 3.0, 3.0, 3.0, 3.0],  # proposal safe: kept
            [0.5, 0.75, 1.0, 0.25, 0.5],
        ]
    )  # none safe: highest score (action 2)
    a, hit = prioritize(np.array([0, 0, 0]), q, scores, 1.5)
    assert a.tolist() == [3, 0, 2] and hit.tolist() == [True, False, True]


def test_training_explores_only_among_safe_actions():
    rng = np.random.default_rng(0)
    scores = np.tile([0.5, 3.0, 0.5, 3.0, 3.0], (4000, 1))
    a, hit = prioritize(np.zeros(4000, dtype=int), np.zeros((4000, 5)), scores, 1.5, epsilon=1.0, rng=rng)
    assert hit.all() and set(a.tolist()) == {1, 3, 4}
    counts = np.bincount(a, minlength=5)[[1, 3, 4]]
    assert counts.min() > 1000  # uniform over the safe set


def test_config_validation():
    with pytest.raises(ValueError, match="safe_th"):
        SafetyConfig(safe_th=-1)
    with pytest.raises(ValueError, match="horizon"):
        SafetyConfig(safe_th=5.0, n_steps=4, dt=0.25)


def test_sequential_coordination_sees_the_other_avs_chosen_escape():
    """Two AVs in lane 1, the follower 12 m behind and 8 m/s faster: under the constant-velocity
    prediction both escape to the left lane and collide there; in sequential mode the follower
    plans against the leader's chosen LANE_LEFT and stays out of its way."""
    from socialdrive.marl.safety import prioritize_agents

    s = make_state([200, 188], [4, 4], [22, 30], [True, True], target_speed=[20.0, 30.0])
    q = np.zeros((1, 2, 5))
    q[0, :, LANE_LEFT] = 1.0  # both prefer the left lane
    proposed = np.array([[LANE_LEFT, IDLE]])
    act_none, _, sc_none = prioritize_agents(s, proposed, q, CFG, coordination="none")
    act_seq, _, sc_seq = prioritize_agents(s, proposed, q, CFG, coordination="sequential")
    assert act_none[0, 0] == act_seq[0, 0] == LANE_LEFT  # the first AV decides alike
    assert act_none[0, 1] == LANE_LEFT  # IDLE is unsafe; the escape looks free
    assert sc_seq[0, 1, LANE_LEFT] < sc_none[0, 1, LANE_LEFT]  # ... until the leader's plan is known
    assert act_seq[0, 1] != LANE_LEFT
    with pytest.raises(ValueError, match="coordination"):
        prioritize_agents(s, proposed, q, CFG, coordination="telepathy")
