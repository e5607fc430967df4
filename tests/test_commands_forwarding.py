"""The commands hand their flags to the library unchanged: each library call is replaced by a
recorder, and what it got is compared with the flags given (``_common.flags`` forwards them by
name; a flag stored under another name stays an explicit keyword). Nothing is simulated."""

import argparse
import json

import pytest

from socialdrive.cli import main
from socialdrive.commands._common import flags
from socialdrive.reports.jobs import EvalJob, run_job


class Recorder:
    """Stands in for a library function: keeps each call's arguments and returns ``result``."""

    def __init__(self, result):
        self.result = result
        self.calls: list[tuple[tuple, dict]] = []

    def __call__(self, *args, **kwargs):
        self.calls.append((args, kwargs))
        return self.result

    @property
    def only(self) -> tuple[tuple, dict]:
        assert len(self.calls) == 1
        return self.calls[0]


def record(monkeypatch, target: str, result=None) -> Recorder:
    recorder = Recorder({} if result is None else result)
    monkeypatch.setattr(target, recorder)
    return recorder


def test_flags_are_the_named_values_by_name_in_order():
    args = argparse.Namespace(seed=3, episodes=10, record=None, unused="x")
    assert list(flags(args, "episodes", "seed", "record").items()) == [("episodes", 10), ("seed", 3), ("record", None)]
    assert flags(args) == {}


def test_a_flag_the_command_does_not_have_is_an_error_not_none():
    with pytest.raises(AttributeError):
        flags(argparse.Namespace(seed=3), "sed")


def test_simulate_forwards_its_flags(monkeypatch, capsys):
    fake = record(monkeypatch, "socialdrive.reports.simulate.simulate")
    argv = ["simulate", "--scenario", "exit", "--behavior", "mixed", "--episodes", "7", "--seed", "5"]
    argv += ["--n-avs", "2", "--av-policy", "guide", "--backend", "highway", "--presets", "p.json"]
    argv += ["--mission", "AV", "--record", "rec", "--episodes-out", "e.csv", "--layout", "paper", "--n-hvs", "6"]
    assert main(argv + ["--json"]) == 0
    args, kwargs = fake.only
    assert args == ("exit", "mixed")
    run = dict(episodes=7, seed=5, n_avs=2, av_policy="guide", backend="highway", presets="p.json", mission="AV")
    assert kwargs == {**run, "record": "rec", "render": None, "episodes_out": "e.csv", "layout": "paper", "n_hvs": "6"}


def test_render_forwards_its_flags(monkeypatch, capsys):
    fake = record(monkeypatch, "socialdrive.marl.evaluate.render_gif", "x.gif")
    argv = ["render", "--checkpoint", "run", "--out", "x.gif", "--scenario", "merge", "--behavior", "moderate"]
    argv += ["--presets", "p.json", "--safe-th", "1.5", "--seed", "2", "--episode", "4", "--fps", "10"]
    assert main(argv + ["--layout", "paper", "--speed-floor", "0"]) == 0
    args, kwargs = fake.only
    assert args == ("run", "x.gif")
    given = dict(scenario="merge", behavior="moderate", safe_th=1.5, seed=2, episode=4, fps=10.0, presets="p.json")
    assert kwargs == {**given, "layout": "paper", "scenario_changes": {"speed_floor": 0.0}}


def test_show_observation_forwards_its_flags(monkeypatch, capsys):
    fake = record(monkeypatch, "socialdrive.reports.observation.show_observation", "o.png")
    argv = ["show-observation", "--scenario", "exit", "--behavior", "moderate", "--agent", "1", "--steps", "2"]
    assert main(argv + ["--seed", "9", "--backend", "fast", "--set", "frames=3", "--out", "o.png"]) == 0
    args, kwargs = fake.only
    assert args == ("o.png",)
    given = dict(scenario="exit", behavior="moderate", agent=1, steps=2, seed=9, backend="fast", overrides=["frames=3"])
    assert kwargs == given


EVALUATE_ARGV = ["evaluate", "--scenario", "exit", "--behavior", "mixed", "--presets", "p.json", "--episodes", "3"]
EVALUATE_ARGV += ["--seed", "4", "--backend", "fast", "--num-envs", "2", "--episodes-out", "e.csv", "--n-avs", "1"]
EVALUATE_ARGV += ["--layout", "paper", "--gap-scale", "1,2", "--json"]
#: what both kinds of evaluation get of EVALUATE_ARGV
EVALUATE_SETTINGS = dict(scenario="exit", behavior="mixed", presets="p.json", episodes=3, seed=4, backend="fast")
EVALUATE_SETTINGS |= dict(num_envs=2, episodes_out="e.csv", n_avs=1, n_hvs=None, layout="paper")


def test_evaluate_forwards_its_flags_to_the_trained_run(monkeypatch, capsys):
    fake = record(monkeypatch, "socialdrive.marl.evaluate.evaluate")
    argv = ["--checkpoint", "run", "--safe-th", "0", "--safety-coordination", "sequential", "--progress"]
    assert main(EVALUATE_ARGV + argv + ["--device", "cpu", "--n-hvs", "5"]) == 0
    args, kwargs = fake.only
    assert args == ("run",)
    own = dict(safe_th=0.0, progress=True, coordination="sequential", device="cpu")
    # --n-hvs is a shared flag: marl's evaluate gets it once, not again among the scenario changes
    assert kwargs == {**EVALUATE_SETTINGS, **own, "n_hvs": "5", "scenario_changes": {"gap_scale": "1,2"}}


def test_evaluate_forwards_its_flags_to_scripted_avs(monkeypatch, capsys):
    fake = record(monkeypatch, "socialdrive.reports.simulate.evaluate_scripted")
    assert main(EVALUATE_ARGV + ["--av-policy", "idm"]) == 0
    args, kwargs = fake.only
    assert args == ("idm",)
    assert kwargs == {**EVALUATE_SETTINGS, "checkpoint": None, "gap_scale": "1,2"}


def test_evaluate_scripted_avs_among_a_given_number_of_hvs(capsys):
    """``--n-hvs`` with ``--av-policy``: it used to reach evaluate_scripted twice (a TypeError)."""
    argv = ["evaluate", "--av-policy", "idm", "--scenario", "merge", "--behavior", "aggressive", "--episodes", "2"]
    assert main(argv + ["--n-hvs", "5", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert (s["episodes"], str(s["n_hvs"])) == (2, "5")  # as given (a count or LO-HI), like simulate


def test_import_tracks_forwards_its_flags(monkeypatch, capsys):
    fake = record(monkeypatch, "socialdrive.traffic.tracks.import_tracks")
    argv = ["import-tracks", "t.csv", "--out", "t.parquet", "--location", "i-80", "--location", "us-101"]
    assert main(argv + ["--period", "2", "--partial", "drop", "--no-progress", "--json"]) == 0
    args, kwargs = fake.only
    assert args == ("t.csv", None, "t.parquet")
    assert kwargs == {"progress": False, "location": ["i-80", "us-101"], "period": [2], "partial": "drop"}


def test_calibrate_sweep_forwards_its_flags(monkeypatch, capsys, tmp_path):
    from socialdrive.commands.calibrate import SWEEP_JSON_KEYS

    fake = record(monkeypatch, "socialdrive.calibration.sweep.run_sweep", dict.fromkeys(SWEEP_JSON_KEYS))
    argv = ["calibrate", "--scenario", "exit", "--statistic", "max", "--aggregate", "median", "--backend", "fast"]
    argv += ["--samples", "6", "--seeds", "2", "--sampler", "random", "--seed", "8", "--workers", "3", "--chunk", "4"]
    assert main(argv + ["--out", str(tmp_path), "--no-progress", "--json"]) == 0
    (config, out), kwargs = fake.only
    assert out == str(tmp_path)
    assert (config.samples, config.seeds, config.sampler, config.seed) == (6, 2, "random", 8)
    p = config.protocol
    assert (p.scenario, p.statistic, p.aggregate, p.backend) == ("exit", "max", "median", "fast")
    assert kwargs.pop("ray_options").retries == 0
    assert kwargs == dict(workers=3, executor="local", chunk=4, progress=False)


def test_calibrate_from_tracks_forwards_its_flags(monkeypatch, capsys, tmp_path):
    from socialdrive.commands.calibrate import TRACKS_JSON_KEYS

    fake = record(monkeypatch, "socialdrive.calibration.tracks.calibrate_from_tracks", dict.fromkeys(TRACKS_JSON_KEYS))
    argv = ["calibrate", "--from-tracks", "t.parquet", "--out", str(tmp_path), "--seeds", "2", "--resamples", "5"]
    assert main(argv + ["--radius", "20", "--duration", "12", "--policy-frequency", "3", "--json"]) == 0
    (path, out), kwargs = fake.only
    config = kwargs.pop("config")
    assert (path, out) == ("t.parquet", str(tmp_path))
    assert (config.radius, config.window, config.sle_frequency) == (20.0, 12.0, 3.0)
    assert (config.seeds, config.resamples) == (2, 5)
    assert kwargs == {"presets_path": None, "scenario": "merge", "progress": True}


def test_an_eval_job_forwards_its_fields(monkeypatch):
    fake = record(monkeypatch, "socialdrive.marl.evaluate.evaluate", {"episodes": 3})
    fields = dict(scenario="exit", behavior="mixed", episodes=3, seed=4, safe_th=0.5, presets="p.json")
    fields |= dict(episodes_out="e.parquet")
    job = EvalJob(run_dir="runs/a", result_path="", options={"n_hvs": 5, "layout": "paper"}, **fields)
    assert run_job(job) == {"episodes": 3}
    args, kwargs = fake.only
    # the run folder first, the counts of the options by name, the rest of them as the scenario's changes
    assert args == ("runs/a",)
    assert kwargs == {**fields, "n_hvs": 5, "scenario_changes": {"layout": "paper"}}
