"""The ``paper`` layout (the authors' public configuration), the lane-end deadlock fix, the speed
clamp, the mission outcome both ways and the scripted AV policies."""

import json
import math

import numpy as np
import pytest
from helpers import SIMULATE_MERGE, run_cli
from test_validate_backends import _compare_steps, _pair

from socialdrive.cli import main
from socialdrive.traffic import make_simulator
from socialdrive.traffic import presets as presets_mod
from socialdrive.traffic.av_policies import AV_POLICIES, guide_actions, policy_actions, run_episodes
from socialdrive.traffic.metrics import episode_metrics, summarize
from socialdrive.traffic.scenarios import (
    LANE_END_MARGIN,
    PAPER_AV_TARGET_SPEEDS,
    default_layout,
    initial_conditions,
    resolve_behavior,
    spread_to_equilibrium_gaps,
)
from socialdrive.traffic.state import IDLE, SLOWER
from socialdrive.traffic.trajectory import Trajectory


@pytest.mark.parametrize(
    "scenario,behavior,seed",
    [("merge", "aggressive", 0), ("merge", "moderate", 1), ("exit", "aggressive", 2), ("exit", "conservative", 3)],
)
def test_paper_layout_agrees_step_by_step(scenario, behavior, seed):
    """Both backends: the same trajectories, with random meta-actions, for the whole 18 s."""
    h, f = _pair(scenario, behavior, n_avs=4, n_hvs=12, seed=seed, layout="paper")
    assert f.max_steps == 18 and h.envs[0].config["duration"] == 18.0
    rng = np.random.default_rng(seed)
    _compare_steps(h, f, [rng.integers(0, 5, size=(1, 4)) for _ in range(18)])


def test_paper_road_and_start():
    lay = default_layout("merge", layout="paper")
    assert (lay.lanes, lay.ramp_start, lay.aux_start, lay.aux_end, lay.length) == (1, 0.0, 220.0, 330.0, 1430.0)
    ex = default_layout("exit", layout="paper")
    assert ex.lanes == 2 and ex.aux_end - ex.aux_start == 35.0
    assert default_layout("merge").lanes == 3 and default_layout("merge").layout == "dense"
    params = presets_mod.paper()
    for seed in range(5):
        rng = np.random.default_rng(seed)
        ic = initial_conditions(lay, 4, 12, rng)
        hv = resolve_behavior("aggressive", 12, rng)
        m = ic.mission_index
        assert ic.lane[m] == lay.aux_lane and abs(ic.x[m] - 92.0) <= 3.0 and abs(ic.speed[m] - 25.0) <= 2.0
        # before the spread: the authors' platoon, HVs at 0-91 m behind the AVs from about 102 m
        hvs = [i for i in range(4, 16) if i != m]
        assert ic.x[:4].min() > ic.x[hvs].max() and abs(ic.x[hvs].max() - 91.0) <= 2.0
        drivers = [params["moderate"]] * 4 + hv
        spread_to_equilibrium_gaps(lay, ic, drivers)
        assert abs(ic.x[0] - 102.0) <= 2.0  # the rearmost AV stays put
        order = [i for i in np.argsort(-ic.x) if i != m]
        for lead, follower in zip(order[:-1], order[1:]):
            p = drivers[follower]
            assert ic.x[lead] - ic.x[follower] >= 5.0 + p.min_gap + ic.speed[follower] * p.time_headway - 1e-9


def test_paper_layout_defaults_and_old_layout_untouched():
    sim = make_simulator("merge", "moderate", n_avs=2, n_hvs=4, backend="fast", layout="paper")
    assert sim.target_speeds.tolist() == list(PAPER_AV_TARGET_SPEEDS)
    assert sim.mission_params.time_headway == 0.5 and sim.mission_params.safe_braking == 2.0
    dense = make_simulator("merge", "moderate", n_avs=2, n_hvs=4, backend="fast")
    assert dense.target_speeds.tolist() == [20.0, 25.0, 30.0] and dense.duration == 20.0
    assert dense.mission_params == presets_mod.paper()["moderate"]
    with pytest.raises(ValueError, match="layout"):
        make_simulator("merge", "moderate", n_avs=1, n_hvs=2, backend="fast", layout="sparse")


@pytest.mark.parametrize("backend", ["highway", "fast"])
def test_no_vehicle_drives_backwards_and_the_speed_floor(backend):
    """Conservative traffic behind AVs braking to a stop: never a negative speed; with the
    authors' 10 m/s floor no vehicle that has not crashed goes below 10 m/s."""
    kw = dict(
        num_envs=1, n_avs=2, n_hvs=6, seed=4, duration=10, backend=backend, av_target_speeds=(0, 5, 10, 15, 20, 25, 30)
    )
    for floor, low in ((0.0, 0.0), (10.0, 10.0)):
        sim = make_simulator("merge", "conservative", speed_floor=floor, **kw)
        state = sim.reset()
        lowest = np.inf
        for _ in range(10):
            state, _ = sim.step(np.full((1, 2), SLOWER))
            alive = state.present & ~state.crashed
            lowest = min(lowest, state.speed[alive].min())
        assert lowest >= low - 1e-12
    if backend == "fast":
        assert lowest == pytest.approx(10.0)
    with pytest.raises(ValueError, match="speed_floor"):
        make_simulator("merge", "moderate", n_avs=1, n_hvs=2, backend=backend, speed_floor=-1)


@pytest.mark.parametrize("backend", ["highway", "fast"])
def test_a_merger_stopped_at_the_lane_end_still_gets_in(backend):
    """The deadlock: a merger that waits at the lane end (a platoon passing beside it) must get
    in once a gap opens, not stay at 0 m/s until the episode ends."""
    sim = make_simulator(
        "merge",
        "aggressive",
        num_envs=1,
        n_avs=0,
        n_hvs=12,
        seed=0,
        duration=30,
        backend=backend,
        layout="paper",
        speed_floor=0.0,
    )  # the physical rule: a boxed-in merger waits
    state = sim.reset()
    m = int(np.flatnonzero(state.is_mission)[0])
    lay = state.layout
    stopped = False
    for _ in range(30):
        state, info = sim.step(None)
        if info.episode_metrics[0] is not None:
            metrics = info.episode_metrics[0]
            break
        if state.speed[0, m] < 0.5 and state.lane[0, m] == lay.aux_lane:
            stopped = True
            # it stops at least LANE_END_MARGIN short of the lane end (room to steer out)
            assert lay.aux_end - 1.0 - (state.x[0, m] + 2.5) >= LANE_END_MARGIN
    assert stopped, "the scene no longer makes the merger wait at the lane end"
    assert metrics["mission_completed"] and not metrics["crashed"]


def _trajectory(frames, decision):
    n = frames
    return Trajectory(
        x=np.zeros((n, 1)),
        y=np.zeros((n, 1)),
        vx=np.zeros((n, 1)),
        vy=np.zeros((n, 1)),
        heading=np.zeros((n, 1)),
        lane=np.zeros((n, 1)),
        crashed=np.zeros((n, 1), bool),
        kind=np.array(["HV"]),
        is_mission=np.array([True]),
        dt=1.0,
        mission_status="success",
        meta={"mission_decision_time": decision},
    )


def test_mission_failure_by_the_authors_rule():
    """MF: no decision, or a decision within 3 s of the episode's end; completed is physical."""
    cases = {float("nan"): True, 2.0: False, 15.0: False, 15.5: True}
    for decision, failed in cases.items():
        m = episode_metrics(_trajectory(19, decision))  # 18 s
        assert m["mission_failed"] is failed and m["mission_completed"] is True
    s = summarize([episode_metrics(_trajectory(19, d)) for d in cases])
    assert s["mission_failure_rate"] == 0.5 and s["mission_completed_rate"] == 1.0
    assert len(s["mission_failure_rate_ci"]) == len(s["mission_completed_rate_ci"]) == 2


def test_scripted_policies():
    sim = make_simulator("merge", "aggressive", num_envs=3, n_avs=4, n_hvs=12, backend="fast", seed=0, layout="paper")
    state = sim.reset()
    assert policy_actions("idm", state) is None
    assert (policy_actions("idle", state) == IDLE).all()
    a = guide_actions(state)
    rear = np.argmin(state.x[:, :4], axis=1)
    assert (a[np.arange(3), rear] == SLOWER).all() and (a == IDLE).sum() == 9
    with pytest.raises(ValueError, match="av_policy"):
        policy_actions("brake", state)
    assert set(AV_POLICIES) == {"idle", "faster", "slower", "idm", "guide"}


def test_guide_opens_the_aggressive_merge():
    """The must-show shape on few episodes: aggressive HVs box the merger in unless the rearmost
    AV holds the platoon back."""
    out = {}
    for policy in ("idle", "guide"):
        sim = make_simulator(
            "merge", "aggressive", num_envs=20, n_avs=4, n_hvs=12, backend="fast", seed=1, layout="paper"
        )
        out[policy] = summarize(run_episodes(sim, 20, policy))
    assert out["idle"]["mission_failure_rate"] >= 0.8
    assert out["guide"]["mission_failure_rate"] <= 0.2 and out["guide"]["crash_rate"] <= 0.1


def _json(capsys, *argv) -> dict:
    """The JSON object a command prints (it must exit 0)."""
    code, out, err = run_cli(capsys, *argv)
    assert code == 0, err
    return json.loads(out)


def test_simulate_cli_layout_and_av_policy(capsys):
    out = _json(
        capsys,
        *SIMULATE_MERGE,
        "--layout",
        "paper",
        "--av-policy",
        "guide",
        "--episodes",
        "3",
        "--json",
    )
    for key in ("mission_failure_rate", "mission_completed_rate"):
        assert 0.0 <= out[key] <= 1.0 and len(out[f"{key}_ci"]) == 2
    assert out["layout"] == "paper" and out["av_policy"] == "guide" and out["n_hvs"] == 12
    assert (
        main(["simulate", "--scenario", "merge", "--behavior", "moderate", "--av-policy", "wild", "--episodes", "1"])
        == 2
    )
    assert "av_policy" in capsys.readouterr().err


def test_authors_presets_file_is_shipped():
    table = presets_mod.load("authors")
    assert table["aggressive"].max_accel == 9.0 and table["moderate"].time_headway == 1.5
    assert all(math.isclose(p.desired_speed, 25.0) for p in table.values())


def test_evaluate_scripted_av_policy(capsys):
    out = _json(
        capsys,
        "evaluate",
        "--av-policy",
        "guide",
        "--scenario",
        "merge",
        "--behavior",
        "aggressive",
        "--layout",
        "paper",
        "--episodes",
        "4",
        "--json",
    )
    assert out["layout"] == "paper" and out["av_policy"] == "guide" and out["episodes"] == 4
    assert out["mission_failure_rate"] == 0.0 and len(out["mission_completed_rate_ci"]) == 2
    assert main(["evaluate", "--episodes", "1"]) == 2
    assert "--av-policy" in capsys.readouterr().err


def test_train_config_layout_keeps_old_runs_dense():
    from socialdrive.marl.config import LATER_FIELDS, TrainConfig, from_dict, load_config

    old = {k: v for k, v in TrainConfig().to_dict().items() if k not in LATER_FIELDS}
    assert from_dict(old).scenario_options.layout == "dense" and "layout" not in TrainConfig().key_dict()
    cfg = load_config(overrides=["layout=paper"])
    assert cfg.scenario_options.layout == "paper" and cfg.scenario_options.av_target_speeds == PAPER_AV_TARGET_SPEEDS
    assert cfg.key_dict()["layout"] == "paper"
    with pytest.raises(ValueError, match="layout"):
        load_config(overrides=["layout=sparse"])


def test_end_on_crash_agrees_and_ends_at_the_first_crash():
    """``end_on_crash="any"``: the episode ends at the policy step of the first crash, on both
    backends (AVs braking in front of conservative traffic get rear-ended)."""
    for seed in range(6):
        h, f = _pair("merge", "conservative", n_avs=4, n_hvs=18, seed=seed, duration=20, end_on_crash="any")
        f.reset()
        first, ended = None, None
        for step in range(1, 21):
            state, info = f.step(np.full((1, 4), SLOWER))
            if first is None and (state.crashed.any() or info.terminated[0]):
                first = step
            if info.terminated[0] or info.truncated[0]:
                ended = step
                break
        if info.terminated[0] and info.episode_metrics[0]["crashed"]:
            assert ended == first
            _compare_steps(h, f, [np.full((1, 4), SLOWER)] * ended)
            return
    pytest.fail("no seed with a crash: the scene no longer tests end_on_crash")


@pytest.mark.parametrize("layout,n_hvs", [("dense", 18), ("paper", 12)])
def test_highway_scenario_has_no_mission_and_agrees(layout, n_hvs):
    import gymnasium as gym

    h, f = _pair("highway", "aggressive", n_avs=4, n_hvs=n_hvs, seed=3, layout=layout, duration=8)
    rng = np.random.default_rng(0)
    _compare_steps(h, f, [rng.integers(0, 5, size=(1, 4)) for _ in range(8)])
    state = f.reset()
    assert not state.is_mission.any() and (state.lane[0] < state.layout.aux_lane).all()
    env = gym.make("socialdrive/highway-v0", config={"n_avs": 2, "n_hvs": 5, "layout": layout})
    obs, _ = env.reset(seed=0)
    assert obs.shape == (2, 7, 7) and not obs[:, :, 6].any()  # no mission vehicle in the observation
    env.close()


def test_simulate_highway_has_no_mission_rates(capsys):
    assert main(["simulate", "--scenario", "highway", "--behavior", "moderate", "--episodes", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["mission_failure_rate"] is None and out["crash_rate"] is not None


def test_profiles_default_to_the_paper_layout_and_the_authors_reward(tmp_path):
    from socialdrive.marl.config import load_config, read_toml
    from socialdrive.marl.reward import AUTHORS_REWARD

    cfg = load_config(profile="standard")
    assert (
        cfg.scenario_options.layout,
        cfg.scenario_options.n_hvs,
        cfg.scenario_options.duration,
        cfg.termination,
    ) == ("paper", 12, 18.0, "authors")
    assert (
        cfg.reward.normalize
        and cfg.reward.mission_signal == "decision"
        and cfg.reward.omega_crash == AUTHORS_REWARD["omega_crash"]
    )
    # the overrides win over the preset (the sensitivity study varies phi)
    assert load_config(profile="standard", overrides=["phi=0.3"]).reward.phi == 0.3
    f = tmp_path / "c.toml"
    f.write_text('[reward]\nreward_preset = "authors"\nomega_crash = -30.0\n')
    values = read_toml(f)
    assert values["omega_crash"] == -30.0 and values["social_scope"] == "all"
    f.write_text('reward_preset = "kind"\n')
    with pytest.raises(ValueError, match="reward_preset"):
        read_toml(f)
