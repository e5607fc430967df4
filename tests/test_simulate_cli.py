import json

import pytest
from helpers import SIMULATE_MERGE, run_cli

from socialdrive.cli import main
from socialdrive.traffic.trajectory import Trajectory

KEYS = ("episodes", "crash_rate", "mission_failure_rate", "distance_travelled_av", "distance_travelled_all")


def simulate(capsys, *extra):
    return run_cli(capsys, *SIMULATE_MERGE, "--episodes", "2", "--n-avs", "1", "--n-hvs", "4", "--seed", "3", *extra)


def test_json_object_keys_and_ranges(capsys):
    code, out, _ = simulate(capsys, "--json")
    assert code == 0
    lines = out.strip().splitlines()
    assert len(lines) == 1
    doc = json.loads(lines[0])
    for key in KEYS:
        assert key in doc
        if key != "episodes":
            assert len(doc[f"{key}_ci"]) == 2
    assert doc["episodes"] == 2
    for key in ("crash_rate", "mission_failure_rate"):
        assert 0.0 <= doc[f"{key}_ci"][0] <= doc[key] <= doc[f"{key}_ci"][1] <= 1.0
    assert doc["distance_travelled_all"] > 0


def test_same_seed_same_numbers(capsys):
    _, a, _ = simulate(capsys, "--json")
    _, b, _ = simulate(capsys, "--json")
    assert a == b


def test_table_output(capsys):
    code, out, _ = simulate(capsys)
    assert code == 0
    assert "C  (crash rate)" in out and "MF (mission failure)" in out and "DT AVs" in out


def test_table_output_of_the_mission_free_highway_says_no_mission(capsys):
    code = main(["simulate", "--scenario", "highway", "--behavior", "moderate", "--episodes", "2", "--n-hvs", "4"])
    out = capsys.readouterr().out
    assert code == 0 and out.count("n/a (no mission vehicle)") == 2 and "DT AVs" in out


def test_record_writes_one_trajectory_per_episode(capsys, tmp_path):
    code, _, _ = simulate(capsys, "--record", str(tmp_path / "rec"), "--json")
    assert code == 0
    files = sorted((tmp_path / "rec").glob("*.parquet"))
    assert [f.name for f in files] == ["episode_00000.parquet", "episode_00001.parquet"]
    t = Trajectory.load(files[0])
    assert t.n_vehicles == 5 and t.meta["scenario"] == "merge" and t.meta["episode"] == 0


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--scenario", "roundabout", "--behavior", "moderate"], "merge, exit"),
        (["--scenario", "merge", "--behavior", "reckless"], "aggressive, moderate, conservative"),
        (["--scenario", "merge", "--behavior", "moderate", "--episodes", "0"], "--episodes"),
        (["--scenario", "merge", "--behavior", "moderate", "--n-hvs", "500"], "do not fit"),
        (["--scenario", "merge", "--behavior", "moderate", "--backend", "carla"], "highway, fast"),
        (["--scenario", "merge", "--behavior", "moderate", "--presets", "/nonexistent.json"], "does not exist"),
    ],
)
def test_bad_input_exit_code_2_and_one_line(capsys, argv, needle):
    code = main(["simulate", *argv])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and needle in err and "Traceback" not in err
