"""ScenarioOptions: one definition of the scenario options, validated once, round-tripped."""

import pytest

from socialdrive.traffic import ScenarioOptions, presets
from socialdrive.traffic.scenarios import RoadLayout


def test_defaults_and_layout_resolution():
    opts = ScenarioOptions()
    assert (opts.scenario, opts.layout, opts.n_avs, opts.n_hvs) == ("merge", "dense", 4, 18)
    assert opts.road.lanes == 3 and opts.resolved_duration == 20.0
    paper = opts.replace(layout="paper", n_hvs=11)
    assert paper.road.lanes == 1 and paper.resolved_duration == 18.0
    assert paper.resolved_av_target_speeds == (10.0, 22.5, 35.0)
    assert opts.replace(scenario="highway").resolved_mission == "none"
    # every RoadLayout field but scenario is an option, None by default
    road = set(RoadLayout.__dataclass_fields__) - {"scenario"}
    assert road <= set(ScenarioOptions.names())
    assert all(getattr(opts, k) is None for k in road - {"layout"})


def test_round_trip_and_normalisation():
    moderate = presets.paper()["moderate"]
    opts = ScenarioOptions(
        n_avs=2.0, n_hvs=3, behavior=[moderate] * 3, spawn_speed=[20, 22], av_target_speeds=[10, 20, 30], duration=5
    )
    assert opts.n_avs == 2 and isinstance(opts.n_avs, int)
    assert opts.behavior == (moderate,) * 3 and opts.spawn_speed == (20, 22)
    assert opts.av_target_speeds == (10.0, 20.0, 30.0) and opts.duration == 5.0
    assert ScenarioOptions.from_dict(opts.to_dict()) == opts
    assert opts.replace(n_avs=1).n_avs == 1 and opts.n_avs == 2  # frozen: replace copies
    with pytest.raises(AttributeError):
        opts.n_avs = 3


@pytest.mark.parametrize(
    "bad, match",
    [
        (dict(n_avs=-1), "n_avs=-1"),
        (dict(n_hvs=2.5), "n_hvs=2.5"),
        (dict(scenario="ramp"), "accepted: merge, exit, highway"),
        (dict(layout="sparse"), "accepted: dense, paper"),
        (dict(mission="bus"), "accepted: HV, AV, none"),
        (dict(end_on_crash="never"), "accepted: all_avs, av, any"),
        (dict(policy_frequency=2), "multiple of policy_frequency=2"),
        (dict(simulation_frequency=0), "simulation_frequency=0"),
        (dict(duration=-1), "duration=-1"),
        (dict(av_target_speeds=[30, 20]), "av_target_speeds"),
        (dict(speed_floor=50), "speed_floor=50"),
        (dict(lanes=9), "lanes=9"),
        (dict(behavior="reckless"), "unknown behavior 'reckless'"),
        (dict(mission_behavior="reckless"), "unknown mission_behavior"),
        (dict(presets={"x": 1}), "presets must map"),
        (dict(n_hvs=200), "do not fit"),
    ],
)
def test_validation_names_the_field(bad, match):
    with pytest.raises(ValueError, match=match):
        ScenarioOptions(**bad)


def test_from_dict_unknown_key():
    with pytest.raises(ValueError, match="unknown scenario option.*lane; accepted: scenario, layout"):
        ScenarioOptions.from_dict({"lane": 2})
    with pytest.raises(ValueError, match="lane"):
        ScenarioOptions().replace(lane=2)


def test_both_backends_take_the_options():
    import numpy as np

    from socialdrive.traffic import make_env, make_simulator
    from socialdrive.traffic.fast import FastSimulator
    from socialdrive.traffic.highway import ScenarioEnv

    opts = ScenarioOptions(scenario="exit", n_avs=1, n_hvs=3, duration=2, lanes=2)
    a = FastSimulator.from_options(opts, num_envs=2, seed=3)
    b = make_simulator(**opts.to_dict(), num_envs=2, backend="fast", seed=3)  # None road options: the layout's
    assert a.options == b.options == opts and a.layout == b.layout and a.layout.lanes == 2
    np.testing.assert_array_equal(a.reset().x, b.reset().x)
    env = make_env(**opts.to_dict())
    assert env.options == opts and env.layout == a.layout and env.config["duration"] == 2.0
    # the highway env's defaults are the options' defaults (but the scenario, fixed by the class)
    defaults = ScenarioEnv.default_config()
    assert {k: defaults[k] for k in ScenarioOptions.names() if k != "scenario"} == {
        k: v for k, v in ScenarioOptions().to_dict().items() if k != "scenario"
    }
    with pytest.raises(ValueError, match="unknown scenario option.*lane"):
        make_simulator("merge", "moderate", backend="fast", lane=2)
    with pytest.raises(ValueError, match="unknown merge option.*lane"):
        make_simulator("merge", "moderate", backend="highway", lane=2)
