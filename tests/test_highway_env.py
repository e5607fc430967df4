import gymnasium as gym
import numpy as np
import pytest

from socialdrive import traffic
from socialdrive.traffic import DriverParams, make_env, make_simulator
from socialdrive.traffic.metrics import episode_metrics
from socialdrive.traffic.presets import paper
from socialdrive.traffic.scenarios import default_layout, initial_conditions, resolve_behavior
from socialdrive.traffic.state import IDLE, episode_rng


def run_episode(env, seed=0, episode=0, actions=None):
    env.reset(seed=seed, options={"episode": episode})
    done, info = False, None
    while not done:
        _, _, terminated, truncated, info = env.step(actions)
        done = terminated or truncated
    return info


@pytest.mark.parametrize("scenario", ["merge", "exit"])
def test_vehicle_counts_and_start(scenario):
    env = make_env(scenario, "moderate", n_avs=2, n_hvs=5, seed=0, duration=1)
    obs, info = env.reset(seed=3)
    state = env.traffic_state()
    assert len(env.vehicles) == 7 == len(env.road.vehicles) and len(env.controlled_vehicles) == 2
    assert state.x.shape == (1, 7) and state.is_av.tolist() == [True, True] + [False] * 5
    assert obs.shape == (2, 7, 7) and env.observation_space.contains(obs)
    assert state.is_mission.tolist() == [False, False, True] + [False] * 4  # the mission HV is vehicle n_avs
    lay = env.layout
    mission_x, mission_lane = lay.mission_start
    assert state.lane[0, 2] == mission_lane and state.x[0, 2] == pytest.approx(mission_x)
    # HVs are parameterised per instance: aggressive acc_max 7 raises highway-env's 6 m/s^2 clip
    env = make_env(scenario, "aggressive", n_avs=0, n_hvs=3, seed=0, duration=1)
    env.reset(seed=0)
    assert [v.ACC_MAX for v in env.vehicles] == [6.0, 7.0, 7.0]
    assert env.vehicles[1].params == paper()["aggressive"]
    # the mission driver is moderate by default; mission_behavior=None keeps its own draw
    assert env.mission_vehicle is env.vehicles[0] and env.vehicles[0].params == paper()["moderate"]
    env = make_env(scenario, "aggressive", n_avs=0, n_hvs=3, seed=0, duration=1, mission_behavior=None)
    env.reset(seed=0)
    assert env.mission_vehicle.params == paper()["aggressive"]


def test_episode_start_is_initial_conditions_of_the_episode_rng():
    """The contract both backends share: episode k of seed S starts from
    initial_conditions(..., episode_rng(S, k)) then resolve_behavior on the same generator."""
    env = make_env("exit", "mixed", n_avs=2, n_hvs=6, duration=1)
    _, info = env.reset(seed=11, options={"episode": 4})
    rng = episode_rng(11, 4)
    ic = initial_conditions(default_layout("exit"), 2, 6, rng)
    params = resolve_behavior("mixed", 6, rng)
    params[0] = paper()["moderate"]  # the mission HV (vehicle n_avs) drives the mission_behavior preset
    np.testing.assert_allclose(env.traffic_state().x[0], ic.x)
    np.testing.assert_array_equal(env.traffic_state().lane[0], ic.lane)
    np.testing.assert_allclose(env.traffic_state().speed[0], ic.speed)
    assert env.hv_params == params


def test_same_seed_same_trajectory():
    env = make_env("merge", "mixed", n_avs=2, n_hvs=8, duration=5)
    run_episode(env, seed=5, episode=1)
    a = env.trajectory()
    run_episode(env, seed=5, episode=1)
    b = env.trajectory()
    for name in ("x", "y", "vx", "vy", "lane", "crashed"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    run_episode(env, seed=5, episode=2)
    assert not np.array_equal(env.trajectory().x, a.x, equal_nan=True)


def test_reset_without_seed_takes_the_next_episode():
    env = make_env("merge", "moderate", n_avs=1, n_hvs=3, seed=9, duration=1)
    env.reset()
    assert env.episode == 0 and env.run_seed == 9
    env.reset(seed=9)
    assert env.episode == 0
    env.reset()
    assert env.episode == 1 and env.run_seed == 9


@pytest.mark.parametrize("scenario", ["merge", "exit"])
def test_mission_succeeds_on_a_free_road(scenario):
    env = make_env(scenario, "conservative", n_avs=0, n_hvs=1, seed=0)
    info = run_episode(env)
    assert info["mission_status"] == "success"
    state = env.traffic_state()
    lay = env.layout
    t = env.trajectory()
    assert t.mission_status == "success" and state.mission_done[0]
    assert episode_metrics(t)["mission_success"]
    # the vehicle is where success says: merge on a main lane past aux_end; exit on the aux lane
    assert (t.x[-1, 0] > lay.aux_end) or np.isnan(t.x[-1, 0])
    assert state.mission_time[0] <= env.config["duration"]


def test_merge_succeeds_in_conservative_traffic():
    env = make_env("merge", "conservative", n_avs=0, n_hvs=6)
    info = run_episode(env, seed=0, episode=0)
    assert info["mission_status"] == "success"
    assert not info["crashed"]


def test_mission_fails_at_the_episode_end():
    env = make_env("merge", "conservative", n_avs=0, n_hvs=1, duration=3)
    info = run_episode(env)
    assert info["mission_status"] == "running"  # still on the ramp when time runs out
    assert env.trajectory().mission_status == "failed"
    assert episode_metrics(env.trajectory())["mission_failed"]


def test_mission_av_crash_fails_and_terminates():
    """A mission AV holding IDLE on the merge lane never merges and hits the lane end."""
    env = make_env("merge", "moderate", n_avs=1, n_hvs=0, mission="AV")
    info = run_episode(env, actions=(IDLE,))
    assert env.episode_terminated and not env.episode_truncated
    assert info["mission_status"] == "failed" and info["agents_terminated"] == (True,)
    assert info["agents_rewards"] == (env.config["collision_reward"],)
    m = episode_metrics(env.trajectory())
    assert m["mission_failed"] and m["crashed"] and m["collided_kinds"] == ["M-road"]


def test_per_agent_rewards_and_terminations():
    env = make_env("exit", "moderate", n_avs=3, n_hvs=4, duration=4)
    env.reset(seed=2)
    _, reward, terminated, truncated, info = env.step((IDLE, IDLE, IDLE))
    assert len(info["agents_rewards"]) == 3 and info["agents_terminated"] == (False, False, False)
    assert reward == pytest.approx(np.mean(info["agents_rewards"]))
    env.controlled_vehicles[1].crashed = True  # one AV crashes: only that agent is done
    _, _, terminated, truncated, info = env.step((IDLE, IDLE, IDLE))
    assert not terminated and not truncated
    assert info["agents_terminated"] == (False, True, False)
    assert info["agents_rewards"][1] == env.config["collision_reward"]
    assert info["agents_rewards"][0] >= 0
    assert env.traffic_state().crashed[0, 1] and env.traffic_state().speed[0, 1] < env.traffic_state().speed[0, 0]


def test_only_the_mission_vehicle_uses_the_auxiliary_lane():
    env = make_env("merge", "aggressive", n_avs=2, n_hvs=10)
    for episode in range(2):
        run_episode(env, seed=1, episode=episode)
        t = env.trajectory()
        aux = env.layout.aux_lane
        others = ~t.is_mission
        assert not (t.lane[:, others] == aux).any()


def test_gymnasium_registration():
    env = gym.make("socialdrive/exit-v0", config={"n_avs": 1, "n_hvs": 2, "duration": 1}).unwrapped
    _, info = env.reset(seed=0)
    assert env.traffic_state().x.shape == (1, 3) and env.scenario == "exit"


def test_batched_highway_simulator_matches_single_runs():
    kwargs = dict(n_avs=1, n_hvs=4, seed=3, duration=2, backend="highway")  # make_simulator defaults to fast
    sim = make_simulator("merge", "moderate", num_envs=2, record=True, **kwargs)
    state = sim.reset()
    assert state.x.shape == (2, 5) and state.episode.tolist() == [0, 1]
    state, info = sim.step(None)
    state, info = sim.step(None)  # both slots end after 2 s and take episodes 2 and 3
    assert info.truncated.tolist() == [True, True] and state.episode.tolist() == [2, 3]
    assert all(m is not None for m in info.episode_metrics) and len(info.trajectories) == 2
    single = make_simulator("merge", "moderate", num_envs=1, **kwargs)
    single.reset()
    single.step(None)
    _, first = single.step(None)
    single.step(None)
    _, second = single.step(None)
    assert first.episode_metrics[0] == info.episode_metrics[0]
    assert second.episode_metrics[0] == info.episode_metrics[1]
    with pytest.raises(ValueError, match="shape"):
        sim.step(np.zeros((1, 1), dtype=int))


def test_bad_input_is_a_clear_error():
    with pytest.raises(ValueError, match="accepted: merge, exit"):
        make_env("roundabout", "moderate")
    with pytest.raises(ValueError, match="accepted: aggressive, moderate, conservative, mixed"):
        make_env("merge", "reckless")
    with pytest.raises(ValueError, match="time_headway"):
        make_env("merge", DriverParams(time_headway=-1.0))
    with pytest.raises(ValueError, match="do not fit"):
        make_env("merge", "moderate", n_avs=4, n_hvs=200)
    with pytest.raises(ValueError, match="bogus"):
        make_env("merge", "moderate", bogus=1)
    with pytest.raises(ValueError, match="lanes"):
        make_env("exit", "moderate", lanes=0)
    with pytest.raises(ValueError, match="policy_frequency"):
        make_env("merge", "moderate", simulation_frequency=15, policy_frequency=4)
    with pytest.raises(ValueError, match="one DriverParams per HV"):
        make_env("merge", [paper()["moderate"]] * 2, n_hvs=3)
    env = make_env("merge", "moderate", n_avs=2, n_hvs=2, duration=1)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="one meta-action per AV"):
        env.step((1,))
    with pytest.raises(ValueError, match="meta-action index"):
        env.step((1, 7))
    with pytest.raises(ValueError, match="accepted: highway, fast"):
        traffic.make_simulator("merge", "moderate", backend="carla")
    with pytest.raises(ValueError, match="num_envs"):
        traffic.make_simulator("merge", "moderate", num_envs=0)


def test_render_gif(tmp_path):
    from socialdrive.traffic.highway import render_episode

    env = make_env("merge", "moderate", n_avs=1, n_hvs=3, duration=1, render_mode="rgb_array")
    path = render_episode(env, tmp_path / "episode.gif", seed=0, fps=5)
    import imageio.v2 as imageio

    frames = imageio.mimread(path)
    assert len(frames) >= 4 and frames[0].ndim == 3
    assert np.asarray(frames[0]).std() > 0  # something was drawn
    env.close()


def test_mobil_judges_the_follower_with_the_drivers_own_parameters():
    """An aggressive driver behind a slow leader cuts in 10 m ahead of a conservative follower:
    by its own standards the follower brakes ~9 m/s^2 (< b_safe = 12, accepted), although the
    conservative follower itself would brake far harder (highway-env's convention)."""
    from socialdrive.traffic.drivers import idm_acceleration
    from socialdrive.traffic.highway.road import build_road
    from socialdrive.traffic.highway.vehicles import DriverVehicle

    p = paper()
    road = build_road(default_layout("exit"))
    ego = DriverVehicle(road, [200.0, 4.0], p["aggressive"], speed=25.0)
    leader = DriverVehicle(road, [215.0, 4.0], p["moderate"], speed=15.0)
    follower = DriverVehicle(road, [185.0, 0.0], p["conservative"], speed=25.0)
    road.vehicles.extend([ego, leader, follower])
    assert road.neighbour_vehicles(ego, ("a", "b", 0)) == (None, follower)
    assert ego.mobil(("a", "b", 0))
    gap = 200.0 - 185.0 - 5.0
    assert float(idm_acceleration(p["aggressive"], 25.0, gap, 0.0)) > -12.0
    assert float(idm_acceleration(p["conservative"], 25.0, gap, 0.0)) < -12.0
