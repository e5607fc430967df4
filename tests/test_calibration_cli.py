"""`socialdrive calibrate` / `socialdrive classify`: outputs and one-line errors for bad input."""

import json

import pytest
from helpers import run_cli

from socialdrive.traffic import presets

SHORT = ["--duration", "6", "--no-progress"]


#: flags -> what the one error line must say
BAD_CALIBRATE = {
    "--range time_headway=3:1": "low=3 > high=1",
    "--range politeness=0:2": "politeness",
    "--range speed=1:2": "unknown driver parameter 'speed'",
    "--fix time_headway=-1": "time_headway",
    "--samples 0": "--samples 0 must be a positive integer",
    "--samples -5": "must be a positive integer",
    "--seeds 0": "seeds=0",
    "--probes 40": "n_probes=40",
    "--lanes 0": "lanes=0 must be an integer >= 1",
    "--lanes 7": "lanes=7 is outside its accepted range 1..6",
    "--n-hvs 80": "80 vehicles do not fit",
    "--lane-cost -1": "lane_cost=-1.0 must be a number > 0 m",
    "--cut-in-time-gap 0": "cut_in_time_gap=0.0 must be a number > 0 s",
}


@pytest.mark.parametrize("flags,match", BAD_CALIBRATE.items())
def test_calibrate_bad_input_is_one_error_line(capsys, tmp_path, flags, match):
    code, out, err = run_cli(
        capsys, "calibrate", "--scenario", "merge", "--out", tmp_path / "o", *SHORT, *flags.split()
    )
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and match in err, err
    assert not (tmp_path / "o").exists()


def test_calibrate_refuses_a_foreign_directory(capsys, tmp_path):
    (tmp_path / "o").mkdir()
    (tmp_path / "o" / "config.json").write_text(json.dumps({"format": "socialdrive/calibration-sweep", "samples": 1}))
    code, _, err = run_cli(
        capsys, "calibrate", "--scenario", "merge", "--samples", "3", "--out", str(tmp_path / "o"), *SHORT
    )
    assert code == 2 and "different configuration" in err and len(err.strip().splitlines()) == 1


def _classify(capsys, *extra):
    return run_cli(capsys, "classify", "--scenario", "merge", "--seeds", "1", "--json", *extra)


def test_classify_prints_both_axes_and_their_combination(capsys):
    code, out, err = _classify(capsys, "--params", json.dumps({"time_headway": 0.5, "max_accel": 6.0}))
    assert code == 0, err
    doc = json.loads(out)
    assert set(doc) == {
        "lateral",
        "longitudinal",
        "behavior",
        "score_lateral",
        "score_longitudinal",
        "score",
        "lane_changes_per_probe_minute",
        "sle_l",
        "sle_o",
        "lateral_figures",
    }
    # A 0.5 s headway and 6 m/s² acceleration (the moderate preset's 1 s and 3 m/s² otherwise):
    # an aggressive longitudinal driver, and aggressive as a whole. (Its lateral class is
    # aggressive too although its MOBIL fields are moderate's: on the shipped classifier a short
    # headway alone raises the lateral figures; not asserted, the axis is not the point here.)
    assert doc["longitudinal"] == "aggressive" and doc["score_longitudinal"] > 0.5, doc
    assert doc["behavior"] == "aggressive", doc
    assert set(doc["lateral_figures"]) == {"lane_change_rate", "cut_in_rate", "imposed_braking"}
    # the printed figures are the ones classified: the shipped classifier scores them to the
    # printed scores (a figure printed from another probe or seed would not)
    from socialdrive.calibration.classify import load_classifier, shipped_presets

    clf, _ = load_classifier(shipped_presets("merge"), "merge")
    figures = {"sle_l": doc["sle_l"], "sle_o": doc["sle_o"], **doc["lateral_figures"]}
    scores = clf.scores(figures)
    assert scores["longitudinal"] == pytest.approx(doc["score_longitudinal"], rel=1e-9)
    assert scores["lateral"] == pytest.approx(doc["score_lateral"], rel=1e-9)
    assert doc["sle_l"] > 0 and doc["sle_o"] > 0 and doc["lane_changes_per_probe_minute"] > 0  # probes interact
    # the single label is the class of the mean of the two band-unit scores
    assert doc["score"] == pytest.approx((doc["score_lateral"] + doc["score_longitudinal"]) / 2)
    expected = "aggressive" if doc["score"] > 0.5 else "conservative" if doc["score"] < -0.5 else "moderate"
    assert doc["behavior"] == expected
    # same seed, same numbers
    code, again, _ = _classify(capsys, "--params", json.dumps({"time_headway": 0.5, "max_accel": 6.0}))
    assert json.loads(again) == doc
    # no field given: the moderate preset, moderate on both axes
    code, text, _ = run_cli(capsys, "classify", "--scenario", "merge", "--seeds", "1", "--params", "{}")
    assert code == 0 and text.startswith("(lateral, longitudinal) = (moderate, moderate) -> moderate"), text


@pytest.mark.parametrize(
    "params,match",
    [
        ('{"time_headway": 0.0}', "time_headway"),
        ('{"headway": 1.0}', "unknown driver parameter"),
        ('{"time_headway": ', "not valid JSON"),
        ("[1, 2]", "must be a JSON object"),
    ],
)
def test_classify_bad_params(capsys, params, match):
    code, out, err = _classify(capsys, "--params", params)
    assert code == 2 and out == "" and match in err and len(err.strip().splitlines()) == 1


def test_classify_bad_presets_files(capsys, tmp_path):
    corrupt = tmp_path / "corrupt.json"
    corrupt.write_text('{"schema": "socialdrive/presets", "version": 1, "presets": {')
    foreign = tmp_path / "foreign.json"
    foreign.write_text(json.dumps({"name": "something else"}))
    bare = tmp_path / "bare.json"
    presets.save(presets.paper(), bare)  # presets without a classifier
    wrong_kind = tmp_path / "kind.json"
    presets.save(presets.paper(), wrong_kind, classifier={"kind": "other"})
    for path, match in (
        (corrupt, "not valid JSON"),
        (foreign, "not a socialdrive presets file"),
        (bare, "no classifier"),
        (wrong_kind, "not a socialdrive SLE classifier"),
        (tmp_path / "missing.json", "does not exist"),
    ):
        code, out, err = _classify(capsys, "--params", "{}", "--presets", str(path))
        assert code == 2 and out == "", path
        assert match in err and len(err.strip().splitlines()) == 1, err


def test_classify_refuses_presets_of_another_scenario(capsys):
    from socialdrive.calibration.classify import shipped_presets

    code, _, err = _classify(capsys, "--params", "{}", "--presets", str(shipped_presets("exit")))
    assert code == 2 and "calibrated on scenario 'exit'" in err
