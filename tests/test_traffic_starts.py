"""The start rules (scenario option ``traffic``), the paper layout's failure physics and the
per-episode outcomes: platoon (the authors' start), mixed, driver heterogeneity, the egoists'
termination, the exit rules, both backends step by step, and the commands' flags."""

import json

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
from helpers import SIMULATE_MERGE, run_cli
from test_validate_backends import _compare_steps, _pair

from socialdrive.traffic import make_simulator
from socialdrive.traffic import presets as presets_mod
from socialdrive.traffic.option_checks import check_hv_count
from socialdrive.traffic.options import ScenarioOptions
from socialdrive.traffic.params import FIELD_RANGES
from socialdrive.traffic.presets import AV_DRIVER_PARAMS
from socialdrive.traffic.scenarios import VEHICLE_LENGTH
from socialdrive.traffic.starts import GAP_SCALE, MIXED_SPEED_JITTER, episode_start, equilibrium_gap, spread_drivers


def _starts(episodes=40, **options):
    opts = ScenarioOptions(scenario=options.pop("scenario", "merge"), layout="paper", **options)
    return opts, [episode_start(opts, np.random.default_rng(np.random.SeedSequence([3, k]))) for k in range(episodes)]


def _line(start):
    """The platoon lane's vehicles, front to back."""
    c = start.conditions
    members = np.flatnonzero(c.present & ~c.is_mission)
    return members[np.argsort(-c.x[members])]


def test_platoon_keeps_each_vehicles_offset_and_every_safe_gap():
    opts, starts = _starts(behavior="aggressive", n_hvs=12)
    hv = presets_mod.paper()["aggressive"]
    relative, rearmost_av = [], []
    for s in starts:
        c = s.conditions
        line = _line(s)
        # the AVs ahead of the HVs, the rearmost AV where the authors put it: max(last HV + 14.1, 102) + offset
        assert set(line[:4]) == {0, 1, 2, 3} and 100.0 - 1e-9 <= c.x[0] <= 10 * (100 / 11 + 1) + 14.1 + 1
        rearmost_av.append(c.x[0])
        for lead, follow in zip(line[:-1], line[1:]):
            p = AV_DRIVER_PARAMS if follow < 4 else hv
            assert c.x[lead] - c.x[follow] >= VEHICLE_LENGTH + equilibrium_gap(p, c.speed[follow]) - 1e-9
        m = c.mission_index
        assert abs(c.x[m] - 92.0) <= 3.0 and abs(c.speed[m] - 25.0) <= 2.0
        hvs = line[4:]
        relative.append(c.x[hvs] - c.x[hvs[0]])
    assert 101.0 <= np.mean(rearmost_av) <= 106.0 and np.std(rearmost_av) > 0.3
    # the per-vehicle jitter survives: the HVs' relative positions vary between episodes
    assert np.std(np.array(relative), axis=0)[1:].min() > 0.3


def test_platoon_exit_is_the_authors_start_as_drawn():
    _, starts = _starts(scenario="exit", behavior="aggressive", n_hvs=12)
    for s in starts:
        c = s.conditions
        hvs = [i for i in range(4, 16) if i != c.mission_index]
        assert np.allclose(np.sort(c.x[hvs]), np.arange(11) * 80.0 / 11)
        assert np.allclose(c.x[:4], [90.0, 120.0, 150.0, 180.0]) or np.allclose(np.diff(c.x[:4]), 12.5)
        assert c.lane[c.mission_index] == 0 and 68.0 <= c.x[c.mission_index] <= 69.0


def test_mixed_draws_counts_orders_gaps_and_speeds():
    opts, starts = _starts(behavior="aggressive", n_hvs="8-14", traffic="mixed")
    hv = presets_mod.paper()["aggressive"]
    counts, av_ranks = set(), []
    for s in starts:
        c = s.conditions
        assert 8 <= s.n_hvs <= 14 and c.present[: 4 + s.n_hvs].all() and not c.present[4 + s.n_hvs :].any()
        counts.add(s.n_hvs)
        line = _line(s)
        assert line[0] >= 4, "an HV leads the line: the AVs cannot drive off ahead"
        av_ranks += [int(np.flatnonzero(line == a)[0]) for a in range(4)]
        for lead, follow in zip(line[:-1], line[1:]):
            p = AV_DRIVER_PARAMS if follow < 4 else hv
            gap = c.x[lead] - c.x[follow] - VEHICLE_LENGTH
            eq = equilibrium_gap(p, c.speed[follow])
            assert GAP_SCALE[0] * eq - 1e-9 <= gap <= GAP_SCALE[1] * eq + 1e-9
        assert (np.abs(c.speed[line] - 25.0) <= MIXED_SPEED_JITTER).all()
    assert len(counts) >= 5
    assert min(av_ranks) >= 1 and max(av_ranks) >= 10, "the AVs are spread through the line"


def test_mixed_keeps_a_long_conservative_line_on_the_road():
    """14 conservative HVs and 4 AVs make a line longer than the road ahead of the merger: drawn
    level with its rear it would reach past the road's end, so its front is held at the end."""
    opts, starts = _starts(behavior="conservative", n_hvs="8-14", traffic="mixed", episodes=60)
    m_x, long_lines = [], 0
    for s in starts:
        c = s.conditions
        line = _line(s)
        assert c.x[line[0]] <= opts.road.length and c.x[line[-1]] >= -1000.0
        m_x.append(c.x[c.mission_index])
        long_lines += bool(np.isclose(c.x[line[0]], opts.road.length))
        assert c.x[line[-1]] <= c.x[c.mission_index] <= c.x[line[0]], "the merger stays level with the line"
    assert long_lines >= 1, "the case the rule is for occurs"


def test_driver_spread_and_a_presets_files_spread():
    p = presets_mod.paper()["moderate"]
    rng = np.random.default_rng(0)
    same = spread_drivers([p] * 3, ["moderate"] * 3, rng, 0.0)
    assert same == [p] * 3
    out = spread_drivers([p] * 50, ["moderate"] * 50, np.random.default_rng(1), 0.2)
    th = np.array([d.time_headway for d in out])
    assert 0.12 < th.std() / p.time_headway < 0.28 and len(set(th)) == 50
    for d in out:
        for f, (lo, hi, inclusive) in FIELD_RANGES.items():
            v = getattr(d, f)
            assert (v >= lo if inclusive else v > lo) and v <= hi
    # the file's absolute sd wins over the relative one, field by field
    out = spread_drivers([p] * 200, ["moderate"] * 200, np.random.default_rng(2), 0.0, {"moderate": {"min_gap": 0.5}})
    assert all(d.time_headway == p.time_headway for d in out)
    assert 0.4 < np.std([d.min_gap for d in out]) < 0.6
    # through the options: the mission driver keeps its parameters, the HVs spread
    opts, starts = _starts(behavior="moderate", n_hvs=12, driver_spread=0.1)
    s = starts[0]
    m = s.conditions.mission_index - 4
    assert s.hv_params[m] == opts.mission_params()
    assert len({d.time_headway for i, d in enumerate(s.hv_params) if i != m}) == 11


def test_hv_count_and_option_errors():
    assert check_hv_count("8-14") == "8-14" and check_hv_count("7-7") == 7 and check_hv_count(12) == 12
    for bad in ("14-8", "a-b", -1, "1.5", True):
        with pytest.raises(ValueError, match="n_hvs"):
            check_hv_count(bad)
    with pytest.raises(ValueError, match="needs traffic='mixed'"):
        ScenarioOptions(layout="paper", n_hvs="8-14")
    with pytest.raises(
        ValueError, match="unknown traffic 'mixd'; accepted on layout 'paper': equilibrium, platoon, mixed"
    ):
        ScenarioOptions(layout="paper", traffic="mixd")
    with pytest.raises(ValueError, match="does not apply to layout 'dense'; accepted: slots"):
        ScenarioOptions(layout="dense", traffic="mixed")
    with pytest.raises(ValueError, match="driver_spread"):
        ScenarioOptions(driver_spread=2)
    with pytest.raises(ValueError, match="gap_scale"):
        ScenarioOptions(layout="paper", traffic="mixed", gap_scale=(0.2, 1.0))


def test_layout_defaults_floor_and_start():
    paper, dense = ScenarioOptions(layout="paper", n_hvs=12), ScenarioOptions()
    assert (paper.resolved_speed_floor, paper.resolved_traffic) == (10.0, "platoon")
    assert (dense.resolved_speed_floor, dense.resolved_traffic) == (0.0, "slots")
    assert ScenarioOptions(scenario="exit", layout="paper", n_hvs=12).resolved_exit_rule == "swerve_at_ramp"
    assert ScenarioOptions(scenario="exit", layout="paper", traffic="mixed").resolved_exit_rule == "lane_change"


@pytest.mark.parametrize(
    "scenario,traffic,n_hvs,behavior,seed",
    [
        ("merge", "mixed", "8-14", "mixed", 0),
        ("merge", "platoon", 12, "aggressive", 1),
        ("exit", "mixed", "8-14", "moderate", 2),
        ("exit", "platoon", 12, "aggressive", 3),
    ],
)
def test_backends_agree_step_by_step_on_the_new_starts(scenario, traffic, n_hvs, behavior, seed):
    h, f = _pair(
        scenario,
        behavior,
        n_avs=4,
        n_hvs=n_hvs,
        seed=seed,
        layout="paper",
        traffic=traffic,
        driver_spread=0.1,
        presets=presets_mod.authors() if traffic == "platoon" else None,
    )
    rng = np.random.default_rng(seed)
    _compare_steps(h, f, [rng.integers(0, 5, size=(1, 4)) for _ in range(18)])


def _episode(scenario, backend="fast", seed=7, actions=((1, 1, 1, 1),), **options):
    """One aggressive paper-layout episode (4 AVs, 12 HVs), at most 18 policy steps of the same
    ``actions`` (default: every AV idle): ``(steps, metrics, trajectory)`` of it when it ended
    (trajectory None unless ``record=True``)."""
    sim = make_simulator(
        scenario, "aggressive", num_envs=1, n_avs=4, n_hvs=12, seed=seed, backend=backend, layout="paper", **options
    )
    sim.reset()
    for t in range(18):
        _, info = sim.step(np.array(actions))
        if info.episode_metrics[0] is not None:
            return t + 1, info.episode_metrics[0], (info.trajectories[0] if info.trajectories else None)
    raise AssertionError("the episode did not end within 18 steps")


@pytest.mark.parametrize("backend", ["highway", "fast"])
def test_the_authors_floor_makes_a_boxed_in_merger_crash(backend):
    """Aggressive HVs, idle AVs ahead: with the 10 m/s floor the merger hits the lane end (a crash
    that ends the episode); with floor 0 it waits there (no crash, the mission failed)."""
    out = {floor: _episode("merge", backend, speed_floor=floor)[1] for floor in (10.0, 0.0)}
    assert out[10.0]["crashed"] and any("M" in k for k in out[10.0]["collided_kinds"]) and out[10.0]["duration"] < 18
    assert not out[0.0]["crashed"] and out[0.0]["mission_failed"] and out[0.0]["duration"] == 18


@pytest.mark.parametrize("backend", ["highway", "fast"])
def test_egoist_training_does_not_end_on_the_mergers_crash(backend):
    ends = {rule: _episode("merge", backend, end_on_crash=rule) for rule in ("av", "av_only")}
    assert ends["av"][0] < 18 and ends["av_only"][0] == 18
    assert any("M" in k for k in ends["av_only"][1]["collided_kinds"])  # the merger crashed; the episode went on


def test_swerve_at_ramp_counts_as_the_decision_and_crosses_the_right_lane():
    """The authors' exit rule: the exiting vehicle, boxed in on the left lane, heads for the ramp at
    aux_end from the left lane; the physical rule never gets it there."""
    res = {
        rule: _episode("exit", seed=0, presets=presets_mod.authors(), exit_rule=rule, record=True)[1:]
        for rule in ("swerve_at_ramp", "lane_change")
    }
    m, traj = res["swerve_at_ramp"]
    assert m["mission_decision_time"] is not None
    mission = int(np.flatnonzero(traj.is_mission)[0])
    x_at = traj.x[:, mission]
    decided = int(np.ceil(m["mission_decision_time"] / traj.dt))
    assert x_at[decided] >= 165.0 - 2.5 - 30.0  # decided at the ramp's start, not before
    assert res["lane_change"][0]["mission_decision_time"] is None


def test_train_config_takes_every_new_option_and_old_runs_keep_theirs(tmp_path):
    from socialdrive.marl.config import from_dict, load_config

    cfg = load_config(
        "standard", overrides=["traffic=mixed", "n_hvs=8-14", "speed_floor=0", "driver_spread=0.1", "gap_scale=0.9,1.5"]
    )
    opts = cfg.scenario_options
    assert (opts.traffic, opts.n_hvs, opts.speed_floor, opts.driver_spread, opts.gap_scale) == (
        "mixed",
        "8-14",
        0.0,
        0.1,
        (0.9, 1.5),
    )
    flat = load_config("standard").to_dict()
    assert (flat["traffic"], flat["speed_floor"], flat["exit_rule"]) == ("platoon", 10.0, "swerve_at_ramp")
    assert load_config("standard", overrides=["mode=AV_E"]).scenario_options.end_on_crash == "av_only"
    old = {
        k: v for k, v in flat.items() if k not in ("traffic", "speed_floor", "driver_spread", "gap_scale", "exit_rule")
    }
    was = from_dict(old)
    assert (was.scenario_options.resolved_traffic, was.scenario_options.resolved_speed_floor) == ("equilibrium", 0.0)
    assert not {"traffic", "speed_floor", "driver_spread", "gap_scale", "exit_rule"} & set(was.key_dict())
    with pytest.raises(ValueError, match="n_hvs"):
        load_config("standard", overrides=["n_hvs=14-8"])


def _simulate_episodes_out(capsys, out, *flags):
    """``simulate`` on merge with ``flags``, its episodes written to ``out``: (exit code, summary)."""
    code, stdout, _ = run_cli(capsys, *SIMULATE_MERGE, *flags, "--episodes-out", out, "--json")
    return code, json.loads(stdout)


def test_simulate_episodes_out_and_distinct_outcomes(capsys, tmp_path):
    out = tmp_path / "eps.csv"
    flags = ("--av-policy", "idm", "--episodes", "30", "--traffic", "mixed", "--speed-floor", "0", "--seed", "2")
    code, s = _simulate_episodes_out(capsys, out, *flags)
    assert code == 0 and (s["layout"], s["traffic"], s["speed_floor"], s["n_hvs"]) == ("paper", "mixed", 0.0, "8-14")
    df = pd.read_csv(out)
    assert list(df["episode"]) == list(range(30)) and set(df["seed"]) == {2}
    assert df["n_hvs"].between(8, 14).all() and df["n_hvs"].nunique() > 2
    assert abs(df["mission_failed"].mean() - s["mission_failure_rate"]) < 1e-12
    keys = {(bool(r.crashed), bool(r.mission_failed), round(r.distance_travelled_av, 1)) for r in df.itertuples()}
    assert s["distinct_outcomes"] == len(keys) > 15
    pq = tmp_path / "eps.parquet"
    code, s = _simulate_episodes_out(capsys, pq, "--episodes", "5")
    assert code == 0 and len(pd.read_parquet(pq)) == 5 and s["traffic"] == "platoon"


@pytest.mark.parametrize(
    "flags,needle",
    [
        (["--traffic", "mixd"], "unknown traffic 'mixd'"),
        (["--n-hvs", "8-14"], "needs traffic='mixed'"),
        (["--episodes-out", "eps.txt"], "must name a .parquet or .csv file"),
        (["--layout", "dense", "--traffic", "mixed"], "does not apply to layout 'dense'"),
        (["--exit-rule", "jump"], "unknown exit_rule 'jump'"),
        (["--driver-spread", "3"], "driver_spread"),
    ],
)
def test_simulate_bad_scenario_flags(capsys, tmp_path, flags, needle):
    code, out, err = run_cli(
        capsys,
        *SIMULATE_MERGE,
        "--episodes",
        "2",
        *[str(tmp_path / f) if f.endswith(".txt") else f for f in flags],
    )
    assert code == 2 and needle in err and "Traceback" not in err and out == ""
    assert not list(tmp_path.iterdir())


def test_gym_ids_default_to_the_commands_layout_and_take_keywords():
    env = gym.make("socialdrive/merge-v0")
    assert env.unwrapped.layout.layout == "paper" and env.unwrapped.n_hvs == 12
    env = gym.make("socialdrive/merge-v0", n_avs=2, traffic="mixed")
    env.reset(seed=0)
    assert env.unwrapped.n_avs == 2 and env.unwrapped.options.resolved_traffic == "mixed"
    assert gym.make("socialdrive/exit-v0", config={"layout": "dense"}).unwrapped.n_hvs == 18


def test_a_new_scenario_is_one_class_in_the_registry():
    """ARCHITECTURE.md's example: a merge whose mission counts 50 m past the lane end, registered
    in traffic.kinds, runs on both backends with the same outcome and no other change."""
    from socialdrive.traffic.kinds import SCENARIO_TYPES, Merge

    class LateMerge(Merge):
        name = "late_merge"

        def reached(self, x, on_aux, L):
            return (np.asarray(x) > L.aux_end + 50.0) & ~np.asarray(on_aux)

    SCENARIO_TYPES["late_merge"] = LateMerge()
    try:
        out = {}
        for backend in ("highway", "fast"):
            for scenario in ("merge", "late_merge"):
                # the rearmost AV (av_0) brakes, the others idle: the merger gets in
                _, metrics, traj = _episode(
                    scenario, backend, seed=2, actions=[[4, 1, 1, 1]], record=True, speed_floor=0.0
                )
                m = int(np.flatnonzero(traj.is_mission)[0])
                done = np.flatnonzero(traj.x[:, m] > 330.0)
                out[backend, scenario] = (metrics["mission_completed"], traj.x[-1, m])
        assert out["highway", "late_merge"] == out["fast", "late_merge"]
        assert out["fast", "merge"][0] and out["fast", "late_merge"][0] == (out["fast", "late_merge"][1] > 380.0)
        assert len(done)
    finally:
        del SCENARIO_TYPES["late_merge"]
