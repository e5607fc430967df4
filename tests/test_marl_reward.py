import math

import numpy as np
import pytest
from test_marl_support import make_state

from socialdrive.marl.reward import SVOConfig, mission_accomplished, svo_reward, vehicle_utility
from socialdrive.marl.velocity_map import VelocityMapConfig

# ego AV (index 0) at 25 m/s; another AV 20 m ahead at 30 m/s; an HV 10 m ahead at 20 m/s.
X, Y, V, AV = [200, 220, 210], [4, 4, 0], [25, 30, 20], [True, True, False]


def _reward(cfg, **kw):
    s = make_state(X, Y, V, AV, **kw)
    return svo_reward(s, s, cfg), s


def test_egoistic_only_when_phi_is_zero():
    cfg = SVOConfig(phi=0.0)
    r, s = _reward(cfg)
    u = vehicle_utility(s, s, cfg)
    assert r["coop"][0, 0] == 0 and r["symp"][0, 0] == 0
    assert r["total"][0, 0] == pytest.approx(u[0, 0]) == pytest.approx(0.5)  # (25-20)/(30-20)


def test_cooperation_only_and_sympathy_only():
    coop, _ = _reward(SVOConfig(phi=math.pi / 2, theta=math.pi / 2))
    # ego term cos(pi/2) = 0; cooperation: the other AV, W_av * 1.0 / 20 m
    assert coop["total"][0, 0] == pytest.approx(10.0 * 1.0 / 20.0, abs=1e-12)
    assert coop["symp"][0, 0] == pytest.approx(0.0, abs=1e-12)
    symp, _ = _reward(SVOConfig(phi=math.pi / 2, theta=0.0))
    # the HV at (210, 0): distance sqrt(10^2 + 4^2), speed 20 -> x_speed 0: utility 0 ...
    assert symp["coop"][0, 0] == pytest.approx(0.0, abs=1e-12)
    assert symp["total"][0, 0] == pytest.approx(0.0, abs=1e-12)
    # ... and a faster HV counts through the sympathy term only
    s = make_state(X, Y, [25, 30, 25], AV)
    r = svo_reward(s, s, SVOConfig(phi=math.pi / 2, theta=0.0))
    assert r["total"][0, 0] == pytest.approx(10.0 * 0.5 / math.hypot(10, 4))
    assert r["total"][0, 0] == pytest.approx(r["symp"][0, 0])


def test_mixed_angles_decompose_as_equation_sympcoop():
    cfg = SVOConfig(phi=0.6, theta=0.3)
    s = make_state(X, Y, [25, 30, 28], AV)
    r = svo_reward(s, s, cfg)
    expect = (
        math.cos(0.6) * r["r_i"] + math.sin(0.3) * math.sin(0.6) * r["R_av"] + math.cos(0.3) * math.sin(0.6) * r["R_hv"]
    )
    np.testing.assert_allclose(r["total"], expect)


@pytest.mark.parametrize("lam", [1.0, 2.0])
def test_distance_weighting(lam):
    cfg = SVOConfig(phi=math.pi / 2, theta=math.pi / 2, lam=lam)
    near = make_state([200, 210], [4, 4], [25, 30], [True, True])
    far = make_state([200, 220], [4, 4], [25, 30], [True, True])
    r_near = svo_reward(near, near, cfg)["coop"][0, 0]
    r_far = svo_reward(far, far, cfg)["coop"][0, 0]
    assert r_near / r_far == pytest.approx(2.0**lam)
    # W scales linearly
    assert svo_reward(far, far, SVOConfig(phi=math.pi / 2, theta=math.pi / 2, lam=lam, w_av=20.0))["coop"][
        0, 0
    ] == pytest.approx(2 * r_far)


def test_vehicles_outside_the_perception_range_do_not_count():
    cfg = SVOConfig(phi=math.pi / 2, theta=math.pi / 2)
    s = make_state([200, 500], [4, 4], [25, 30], [True, True])
    assert svo_reward(s, s, cfg, VelocityMapConfig())["coop"][0, 0] == 0.0
    assert svo_reward(s, s, cfg, VelocityMapConfig(extent=(600.0, 24.0)))["coop"][0, 0] > 0.0


def test_mission_reward_only_inside_the_window():
    cfg = SVOConfig(phi=math.pi / 2, theta=0.0, mission_window=1.0, mission_weight=100.0, mu=1.0)
    args = ([200, 230], [8, 8], [20, 20], [True, False])  # mission HV 30 m ahead, both slow (utility 0)
    recent = make_state(*args, is_mission=[False, True], time=10.0, mission_done=True, mission_time=9.5)
    old = make_state(*args, is_mission=[False, True], time=10.0, mission_done=True, mission_time=8.0)
    none = make_state(*args, is_mission=[False, True], time=10.0, mission_done=False)
    assert mission_accomplished(recent, 1.0)[0].tolist() == [False, True]
    assert svo_reward(recent, recent, cfg)["symp"][0, 0] == pytest.approx(100.0 / 30.0)
    assert svo_reward(old, old, cfg)["symp"][0, 0] == 0.0
    assert svo_reward(none, none, cfg)["symp"][0, 0] == 0.0
    # mu weights the mission distance separately from lambda
    assert svo_reward(recent, recent, SVOConfig(phi=math.pi / 2, theta=0.0, mu=2.0))["symp"][0, 0] == pytest.approx(
        100.0 / 900.0
    )


def test_crash_counts_on_the_step_it_happens():
    cfg = SVOConfig(phi=0.0, omega_crash=-5.0)
    before = make_state([200, 300], [4, 4], [20, 20], [True, False])
    after = make_state([200, 300], [4, 4], [20, 20], [True, False], crashed=[True, False])
    assert svo_reward(before, after, cfg)["total"][0, 0] == pytest.approx(-5.0)
    assert svo_reward(after, after, cfg)["total"][0, 0] == pytest.approx(0.0)  # already crashed


def test_per_agent_phi_saa_mode():
    s = make_state([200, 220, 210], [4, 4, 0], [25, 30, 28], [True, True, False])
    r = svo_reward(s, s, SVOConfig(phi=math.pi / 4), phi=np.array([math.pi / 4, 0.0]))
    assert r["coop"][0, 1] == 0.0 and r["symp"][0, 1] == 0.0 and r["coop"][0, 0] > 0


def test_config_validation():
    with pytest.raises(ValueError, match="phi"):
        SVOConfig(phi=2.0)
    with pytest.raises(ValueError, match="speed_range"):
        SVOConfig(speed_range=(30.0, 20.0))


def test_social_speed_offset_turns_others_speed_into_a_deficit():
    """Offset 1: a perceived vehicle at v_max adds nothing, a slowed one costs W (x - 1) / d; the
    ego's own term keeps the level x."""
    cfg = SVOConfig(phi=math.pi / 2, theta=math.pi / 2, social_speed_offset=1.0)
    r, _ = _reward(cfg)
    assert r["total"][0, 0] == pytest.approx(0.0, abs=1e-12)  # the other AV drives at 30 m/s
    s = make_state(X, Y, [25, 22, 20], AV)
    r = svo_reward(s, s, cfg)
    assert r["coop"][0, 0] == pytest.approx(10.0 * (0.2 - 1.0) / 20.0)
    ego = svo_reward(s, s, SVOConfig(phi=0.0, social_speed_offset=1.0))
    assert ego["total"][0, 0] == pytest.approx(0.5)
    with pytest.raises(ValueError, match="social_speed_offset"):
        SVOConfig(social_speed_offset=2.0)


def _authors_state(crashed=None, decision=np.nan, time=5.0):
    # 2 AVs and 2 HVs (the second the merger) on the paper merge: one main lane (y = 0), the ramp y = 4
    from dataclasses import replace

    from socialdrive.traffic.scenarios import default_layout

    s = make_state(
        [200, 230, 180, 190],
        [0, 0, 0, 4],
        [25, 35, 15, 30],
        [True, True, False, False],
        is_mission=[False, False, False, True],
        crashed=crashed,
        time=time,
    )
    return replace(s, layout=default_layout("merge", layout="paper"), mission_decision_time=np.array([decision]))


def _authors_formula(x_own, lane, mean_all, mission, crash, altruist=True):
    """The authors' merging reward (their crash weight raised to 15) mapped onto [0, 1]."""
    raw = x_own + 0.3 * lane + (4.0 * mean_all + 5.0 * mission if altruist else 0.0) - 15.0 * crash
    low, high = -15.0, 1.0 + 0.3 + (4.0 + 5.0 if altruist else 0.0)
    return (raw - low) / (high - low)


def test_authors_reward_in_the_chapter_terms():
    from socialdrive.marl.reward import AUTHORS_REWARD

    cfg = SVOConfig(**AUTHORS_REWARD)
    x = lambda v: (v - 15.0) / 20.0  # noqa: E731
    mean_all = np.mean([x(25), x(35), x(15), x(30)])
    s = _authors_state()
    r = svo_reward(s, s, cfg)["total"][0]
    assert r[0] == pytest.approx(_authors_formula(x(25), 1, mean_all, 0, 0))
    assert r[1] == pytest.approx(_authors_formula(1.0, 1, mean_all, 0, 0))
    # 5 for the 3 policy steps from the decision on (decision at 4.2 s: steps ending 5, 6, 7 s)
    for t, paid in ((4.0, 0), (5.0, 1), (7.0, 1), (8.0, 0)):
        s = _authors_state(decision=4.2, time=t)
        assert svo_reward(s, s, cfg)["total"][0, 0] == pytest.approx(_authors_formula(x(25), 1, mean_all, paid, 0))
    # an egoist: no cooperative or mission term
    s = _authors_state(decision=4.2)
    ego = svo_reward(s, s, SVOConfig(**{**AUTHORS_REWARD, "phi": 0.0}))["total"][0, 0]
    assert ego == pytest.approx(_authors_formula(x(25), 1, 0, 0, 0, altruist=False))
    # a crash: the worst reward; it costs at least the mission bonus an agent can collect
    prev = _authors_state()
    s = _authors_state(crashed=[True, False, False, False])
    crash = svo_reward(prev, s, cfg)["total"][0, 0]
    assert crash == pytest.approx(_authors_formula(x(25), 1, mean_all, 0, 1)) and crash < r[0]
    cos_phi, sin_phi = math.cos(cfg.phi), math.sin(cfg.phi)
    assert cos_phi * -cfg.omega_crash >= 3 * sin_phi * math.cos(cfg.theta) * cfg.mission_weight - 1e-9


def test_normalize_needs_a_bounded_reward():
    with pytest.raises(ValueError, match="bounded"):
        SVOConfig(normalize=True)


def test_authors_termination():
    from socialdrive.marl.config import TrainConfig
    from socialdrive.marl.env import end_on_crash

    assert end_on_crash(TrainConfig()) == "all_avs"
    assert end_on_crash(TrainConfig(termination="authors", mode="AV_S")) == "any"
    # the egoists' training episode ends on an AV's crash only, not on the merger's (their code)
    assert end_on_crash(TrainConfig(termination="authors", mode="AV_E")) == "av_only"
    assert end_on_crash(TrainConfig(termination="authors", mode="AV_E"), testing=True) == "any"
