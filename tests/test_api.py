"""The public API (``socialdrive.api``, exported by ``socialdrive``): a light import, one set of
defaults shared with the commands, the same numbers as the commands, options as gym.make
keywords, presets by name, a dict where a DriverParams is expected, and the shipped networks
found (and reproduced) by their study cell."""

import argparse
import inspect
import json
import subprocess
import sys

import gymnasium as gym
import pytest
from helpers import SIMULATE_MERGE, run_cli, run_python

import socialdrive as sd
from socialdrive import api
from socialdrive.traffic.defaults import DEFAULT_BACKEND, DEFAULT_LAYOUT, EVAL_SEED, RUN_SEED

#: The outcome rates and means compared key by key: summarize's against simulate's, and (with more
#: keys) a shipped cell's against its results row.
SUMMARY_KEYS = (
    "crash_rate",
    "mission_failure_rate",
    "mission_completed_rate",
    "distance_travelled_av",
    "distance_travelled_all",
    "mean_speed_all",
)

LIGHT_IMPORT = """
import sys
import socialdrive
names = dir(socialdrive)
heavy = sorted(m for m in ("torch", "socialdrive.api", "socialdrive.marl", "pandas") if m in sys.modules)
print(heavy)
print(all(n in names for n in socialdrive.__all__), "simulate" in names, "reference_network" in names)
sim = socialdrive.make_simulator("merge", "moderate", n_avs=1, duration=1)
print(type(sim).__name__, "torch" in sys.modules)
try:
    socialdrive.simulat
except AttributeError as exc:
    print(exc)
"""


def test_import_is_light_and_lists_the_exports(tmp_path):
    stdout = run_python(LIGHT_IMPORT, tmp_path)
    assert stdout.splitlines() == [
        "[]",
        "True True True",
        "FastSimulator False",
        "module 'socialdrive' has no attribute 'simulat'",
    ], stdout


def test_every_export_resolves_and_is_documented():
    for name in sd.__all__:
        value = getattr(sd, name)
        if callable(value) and not isinstance(value, type):
            doc = inspect.getdoc(value) or ""
            assert len(doc.splitlines()) >= 3 and ">>>" in doc, name  # what it does, and an example
    assert set(api.__all__) <= set(sd.__all__) and {"simulate", "evaluate", "train"} <= set(dir(sd))


def _defaults(func) -> dict:
    return {k: p.default for k, p in inspect.signature(func).parameters.items() if p.default is not p.empty}


def _command_defaults(name: str, *argv) -> argparse.Namespace:
    import importlib

    parser = argparse.ArgumentParser()
    importlib.import_module(f"socialdrive.commands.{name}").add_arguments(parser)
    return parser.parse_args(list(argv))


def test_one_set_of_defaults_for_the_api_the_commands_and_the_library():
    from socialdrive.marl.evaluate import evaluate as marl_evaluate
    from socialdrive.reports.profiles import PROFILES, load_grid
    from socialdrive.reports.simulate import evaluate_scripted
    from socialdrive.reports.simulate import simulate as reports_simulate
    from socialdrive.traffic import backends, registration
    from socialdrive.traffic.av_policies import evaluate_policy

    assert (DEFAULT_BACKEND, DEFAULT_LAYOUT, RUN_SEED, EVAL_SEED) == ("fast", "paper", 0, 10000)
    cmd = _command_defaults("simulate", "--scenario", "merge", "--behavior", "moderate")
    assert (cmd.backend, cmd.layout, cmd.seed) == (DEFAULT_BACKEND, DEFAULT_LAYOUT, RUN_SEED)
    assert _command_defaults("evaluate").seed == EVAL_SEED
    for func in (api.simulate, api.run_episodes, reports_simulate):
        d = _defaults(func)
        assert (d["backend"], d["layout"], d["seed"]) == (DEFAULT_BACKEND, DEFAULT_LAYOUT, RUN_SEED), func
    for func in (api.make_simulator, backends.make_simulator, evaluate_policy):
        assert _defaults(func)["backend"] == DEFAULT_BACKEND, func
    assert _defaults(api.make_simulator)["layout"] == _defaults(api.make_env)["layout"] == DEFAULT_LAYOUT
    assert registration.GYM_DEFAULTS["layout"] == DEFAULT_LAYOUT
    for func in (api.evaluate, marl_evaluate, evaluate_scripted):
        assert _defaults(func)["seed"] == EVAL_SEED, func
    # the studies evaluate on the same seed, so evaluate's default reproduces their cells
    assert {p: load_grid("safety", p)["eval_seed"] for p in PROFILES} == {p: EVAL_SEED for p in PROFILES}


def test_simulate_gives_the_commands_numbers(capsys):
    code, out, _ = run_cli(
        capsys,
        *SIMULATE_MERGE,
        "--episodes",
        "6",
        "--av-policy",
        "guide",
        "--json",
    )
    assert code == 0
    s = sd.simulate("merge", "aggressive", episodes=6, av_policy="guide")
    assert json.loads(json.dumps(s)) == json.loads(out)
    assert (s["layout"], s["backend"], s["n_hvs"], s["seed"]) == ("paper", "fast", 12, 0)
    # the same episodes one by one: summarize gives simulate's numbers
    summary = sd.summarize(sd.run_episodes("merge", "aggressive", episodes=6, av_policy="guide"))
    for key in SUMMARY_KEYS:
        assert summary[key] == s[key], key


def test_make_simulator_and_make_env_start_the_commands_episodes():
    from socialdrive.reports.simulate import episode_simulator

    sim = sd.make_simulator("merge", "aggressive", num_envs=2)
    ref = episode_simulator("merge", "aggressive", 2, layout=DEFAULT_LAYOUT)
    a, b = sim.reset(), ref.reset()
    assert type(sim).__name__ == "FastSimulator" and a.x.shape == (2, 16)  # 4 AVs + 12 HVs (paper)
    assert (a.x == b.x).all() and (a.speed == b.speed).all()
    env = sd.make_env("merge", "aggressive", n_avs=2, duration=2)
    assert type(env).__name__ == "FastScenarioEnv" and env.layout.kind.name == sim.layout.kind.name
    with pytest.raises(ValueError, match="does not render"):
        sd.make_env("merge", backend="fast", render_mode="rgb_array")


def test_gym_make_takes_scenario_options_as_keywords():
    env = gym.make("socialdrive/merge-v0", n_avs=2, traffic="mixed", duration=3)
    cfg = env.unwrapped.config
    assert (cfg["n_avs"], cfg["traffic"], cfg["duration"], cfg["layout"]) == (2, "mixed", 3, "paper")
    obs, info = env.reset(seed=0)
    assert env.unwrapped.traffic_state().n_avs == 2
    env.close()
    # keywords over config=, as highway-env's configure order
    env = gym.make("socialdrive/exit-v0", config={"n_avs": 3, "duration": 2}, n_avs=1)
    assert env.unwrapped.config["n_avs"] == 1 and env.unwrapped.config["duration"] == 2
    env.close()
    with pytest.raises(ValueError, match="bogus"):
        gym.make("socialdrive/merge-v0", bogus=1)


def test_presets_by_name():
    from socialdrive.traffic import presets

    assert sd.load_presets("paper") == presets.paper() == presets.load("paper")
    assert sd.load_presets("authors") == presets.authors()
    assert sd.load_presets("paper")["aggressive"].time_headway == 0.5
    with pytest.raises(ValueError, match="does not exist; give a presets JSON file or a shipped name: paper, authors"):
        sd.load_presets("papers")
    # a presets name works where a presets file is taken
    named = sd.simulate("merge", "moderate", episodes=2, presets="paper")
    assert named["crash_rate"] == sd.simulate("merge", "moderate", episodes=2)["crash_rate"]


def test_a_dict_where_driver_params_are_expected():
    from socialdrive.calibration.classify import classify_params
    from socialdrive.traffic import presets

    as_dict = classify_params({"time_headway": 0.5}, "merge", seeds=1)
    as_params = classify_params(presets.paper()["moderate"].replace(time_headway=0.5), "merge", seeds=1)
    assert as_dict == as_params and as_dict["longitudinal"] == "aggressive"
    assert sd.classify_driver('{"time_headway": 0.5}', "merge", seeds=1) == as_dict
    with pytest.raises(ValueError, match="unknown driver parameter.*headway; accepted: politeness"):
        classify_params({"headway": 0.5}, "merge")
    with pytest.raises(TypeError, match="params must be a DriverParams or a dict of its fields"):
        classify_params([0.5], "merge")


def test_the_shipped_networks_by_their_cell():
    import pandas as pd

    net = sd.reference_network("comparison", "ours aggressive")
    assert (net.path / "model.pt").is_file() and net.path.parent.name == "runs"
    assert (net.config["scenario"], net.config["behavior"], net.config["safe_th"]) == ("merge", "aggressive", 1.5)
    assert net.settings == {
        "scenario": "merge",
        "behavior": "aggressive",
        "episodes": 500,
        "seed": EVAL_SEED,
        "safe_th": 1.5,
        "backend": "fast",
    }
    index = sd.reference_networks().set_index("key")
    assert index.index.is_unique and set(index.index) == {
        p.name for p in net.path.parent.iterdir() if (p / "config.json").is_file()
    }
    row = index.loc[net.key]
    assert (row["label"], row["scenario"], row["behavior"]) == ("comparison: ours aggressive", "merge", "aggressive")
    # every results row names its network in the index
    results = pd.concat(pd.read_parquet(p) for p in (net.path.parent.parent / "results").glob("*.parquet"))
    for study, cell, ckpt in zip(results["study"], results["cell"], results["checkpoint"]):
        assert f"{study}: {cell}" in index.loc[ckpt.split("/")[-1], "cells"]
    # a network trained only to start a transfer says so
    t2 = results[(results.study == "transfer") & (results.cell == "T2")].iloc[0]
    assert "transfer: T2" in index.loc[t2["init_from"], "label"]
    with pytest.raises(ValueError, match="unknown study 'comparisons'; accepted: adaptation, comparison"):
        sd.reference_network("comparisons", "ours aggressive")
    with pytest.raises(ValueError, match="unknown comparison cell 'ours, aggressive'; accepted: conv2d_dqn aggressive"):
        sd.reference_network("comparison", "ours, aggressive")
    # a cell trained with three seeds: one network per seed, seed 0 unless another is asked for
    seeds = {k: sd.reference_network("comparison", "ours aggressive", train_seed=k) for k in (0, 1, 2)}
    assert seeds[0].key == net.key and len({n.key for n in seeds.values()}) == 3
    assert [n.config["seed"] for n in seeds.values()] == [0, 1, 2]
    with pytest.raises(ValueError, match="has no network of train_seed=7; accepted: 0, 1, 2"):
        sd.reference_network("comparison", "ours aggressive", train_seed=7)
    with pytest.raises(ValueError, match="unknown reference profile 'huge'; accepted: standard"):
        sd.reference_networks("huge")


def test_a_sensitivity_cell_is_reproduced_through_the_api():
    """Its own presets file (level 0.5) and 2 AVs, both read from the results row; the numbers are
    the shipped ones exactly (rates are counts; the means summed in the same order). About 5 s."""
    net = sd.reference_network("sensitivity", "1d n_avs=2 level=0.5 AV_E")
    assert net.settings["n_avs"] == 2 and net.settings["presets"].endswith("level_0.5.json")
    out = net.evaluate()
    for key in ("episodes", *SUMMARY_KEYS, "mean_speed_hv", "interventions_per_episode"):
        assert out[key] == net.reference[key], key


def test_evaluate_needs_a_run_or_a_policy():
    with pytest.raises(ValueError, match="needs a run folder .* or av_policy"):
        sd.evaluate()
    s = sd.evaluate(av_policy="idle", scenario="merge", behavior="moderate", episodes=2)
    assert (s["seed"], s["backend"], s["layout"]) == (EVAL_SEED, "fast", "paper")


@pytest.mark.slow
def test_the_api_tour_runs_from_another_folder(tmp_path):
    """examples/api_tour.py, run from outside the checkout: the shipped network's cell comes out
    equal (about 30 s)."""
    from pathlib import Path

    tour = Path(__file__).resolve().parent.parent / "examples" / "api_tour.py"
    out = subprocess.run([sys.executable, str(tour)], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.count("   equal") == 4 and "DIFFERENT" not in out.stdout, out.stdout
    assert "-> aggressive" in out.stdout and out.stderr == "", out.stderr[-2000:]
