"""calibrate --from-tracks end to end on a small simulated highD recording, and the sweep's
identifiability (which fields the style estimates respond to)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from helpers import SIMULATE_MERGE, assert_files

from socialdrive import cli
from socialdrive.calibration.identifiability import correlation_ratio, keep_identified, sensitivity
from socialdrive.calibration.idm_fit import FIT_FIELDS, FitConfig
from socialdrive.calibration.synthetic import simulate_platoons, write_highd
from socialdrive.calibration.tracks import TracksConfig, calibrate_from_tracks, driver_params
from socialdrive.traffic import presets
from socialdrive.traffic.tracks import import_tracks


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    root = tmp_path_factory.mktemp("tracks")
    paper = presets.paper()
    rec = simulate_platoons(
        {n: paper[n] for n in ("aggressive", "conservative")}, n_platoons=2, platoon_size=3, duration=25.0, seed=3
    )
    path = write_highd(rec, root / "recording")
    import_tracks(path, "highd", root / "tracks.parquet", progress=False)
    return root, rec["truth"]


@pytest.fixture(scope="module")
def calibrated(recording):
    root, truth = recording
    config = TracksConfig(seeds=1, resamples=3, fit=FitConfig(maxiter=15, popsize=6))
    result = calibrate_from_tracks(root / "tracks.parquet", root / "cal", config=config, progress=False)
    return root / "cal", result, truth


def test_outputs_and_presets_load_like_any_presets_file(calibrated):
    out, result, truth = calibrated
    assert_files(
        out,
        "presets.json",
        "drivers.parquet",
        "episodes.parquet",
        "stability.parquet",
        "sle_windows.parquet",
        "lane_changes.parquet",
        "summary.md",
        "figures/sle_scatter.png",
        "figures/parameter_distributions.png",
    )
    loaded = presets.load(out / "presets.json")
    assert set(loaded) == {"aggressive", "moderate", "conservative"}
    doc = json.loads((out / "presets.json").read_text())
    assert doc["schema"] == "socialdrive/presets" and doc["classifier"]["kind"] in (
        "socialdrive/sle-score",
        "socialdrive/style-classifier",
    )
    prov = doc["provenance"]
    assert prov["source"] == "tracks" and prov["drivers"] == result["drivers"]
    assert sum(prov["class_counts"].values()) == result["drivers"]
    assert prov["prior"]["name"] == "literature" and prov["stability"]["resamples"] == 3
    # MOBIL: no lane change in this recording, said so, and the reference values kept.
    for name in loaded:
        assert "not identifiable from this recording: 0 lane changes" in prov["fields"][name]["politeness"]
        assert loaded[name].politeness == presets.paper()[name].politeness
    text = (out / "summary.md").read_text()
    assert "## Classes" in text and "not identifiable from this recording" in text
    assert "Drivers whose class is uncertain" in text and "### What the prior changes" in text
    assert "direct gap = s0 + v T" in text


def test_each_simulated_driver_is_classified_into_its_true_preset(calibrated):
    """The recording's followers are the paper's aggressive and conservative presets: every driver
    with an episode must come out in its own class (not merely in some class)."""
    out, result, truth = calibrated
    drivers = pd.read_parquet(out / "drivers.parquet")
    joined = drivers.merge(truth.rename(columns={"id": "vehicle_id"}), on="vehicle_id")
    joined = joined[joined["preset"] != "leader"]
    assert len(joined) == len(drivers) >= 4  # every fitted driver is a follower of known preset
    assert set(joined["preset"]) == {"aggressive", "conservative"}
    wrong = joined.loc[joined["behavior"] != joined["preset"], ["vehicle_id", "preset", "behavior"]]
    assert wrong.empty, wrong.to_dict("records")
    assert result["class_counts"]["moderate"] == 0


def test_spread_is_the_standard_deviation_of_each_class_identified_drivers(calibrated):
    out, result, _ = calibrated
    drivers, loaded = pd.read_parquet(out / "drivers.parquet"), presets.load(out / "presets.json")
    spread = presets.load_spread(out / "presets.json")
    expected = {}
    for name in ("aggressive", "moderate", "conservative"):
        part = drivers[drivers["behavior"] == name]
        for f in FIT_FIELDS:
            good = part.loc[part[f"{f}_identified"].astype(bool), f]
            if len(good) >= 2:
                expected.setdefault(name, {})[f] = float(np.std(good, ddof=1))
                # the preset value is the median of the same drivers
                assert getattr(loaded[name], f) == pytest.approx(np.median(good))
    assert expected, "no class with two identified drivers: the test recording is too small"
    for got in (spread, result["spread"]):
        assert set(got) == set(expected)
        for name in expected:
            assert got[name] == pytest.approx(expected[name])


def test_drivers_are_classified_on_identified_fields_with_a_stability(calibrated):
    out, _, _ = calibrated
    drivers = pd.read_parquet(out / "drivers.parquet")
    resamples = pd.read_parquet(out / "stability.parquet")
    assert len(resamples) == 3 * len(drivers)
    for r in drivers.itertuples(index=False):
        own = resamples.loc[resamples["vehicle"] == r.vehicle, "behavior"]
        assert r.stability == pytest.approx((own == r.behavior).mean())
        assert r.class_uncertain == (r.stability < 0.8)
        neutral = [f for f in FIT_FIELDS if not getattr(r, f"{f}_identified")]
        assert r.neutral_fields == ", ".join(neutral)
    row = drivers.iloc[0].to_dict()
    moderate = presets.paper()["moderate"]
    params = driver_params(row, moderate)
    for f in FIT_FIELDS:
        expected = row[f] if row[f"{f}_identified"] else getattr(moderate, f)
        assert getattr(params, f) == pytest.approx(expected)


def test_presets_run_in_simulate(calibrated, capsys):
    out, _, _ = calibrated
    code = cli.main(
        [
            *SIMULATE_MERGE,
            "--presets",
            str(out / "presets.json"),
            "--episodes",
            "1",
            "--json",
        ]
    )
    assert code == 0
    assert json.loads(capsys.readouterr().out)["episodes"] == 1


def test_calibrate_command_from_tracks_and_its_errors(recording, tmp_path, capsys):
    root, _ = recording
    code = cli.main(["calibrate", "--from-tracks", str(tmp_path / "missing.parquet"), "--out", str(tmp_path / "o")])
    assert code == 2 and "does not exist" in capsys.readouterr().err
    code = cli.main(["calibrate", "--out", str(tmp_path / "o")])
    assert code == 2 and "--scenario is required" in capsys.readouterr().err
    not_tracks = tmp_path / "x.parquet"
    pd.DataFrame({"a": [1]}).to_parquet(not_tracks)
    code = cli.main(["calibrate", "--from-tracks", str(not_tracks), "--out", str(tmp_path / "o")])
    assert code == 2 and "not a socialdrive trajectory file" in capsys.readouterr().err
    code = cli.main(
        ["calibrate", "--from-tracks", str(root / "tracks.parquet"), "--out", str(tmp_path / "o"), "--resamples", "-1"]
    )
    assert code == 2 and "--resamples -1 must be an integer >= 0" in capsys.readouterr().err
    tracks = ["calibrate", "--from-tracks", str(root / "tracks.parquet"), "--out", str(tmp_path / "o")]
    assert cli.main([*tracks, "--leader-speed-window", "-1"]) == 2
    assert "--leader-speed-window -1 must be >= 0 seconds" in capsys.readouterr().err
    assert cli.main([*tracks, "--leader-speed-filter", "savgol4", "--leader-speed-window", "0"]) == 2
    assert "needs --leader-speed-window > 0" in capsys.readouterr().err
    with pytest.raises(SystemExit) as info:
        cli.main([*tracks, "--leader-speed-filter", "savgol3"])
    assert info.value.code == 2 and "invalid choice: 'savgol3'" in capsys.readouterr().err
    with pytest.raises(SystemExit) as info:
        cli.main(
            [
                "calibrate",
                "--from-tracks",
                str(root / "tracks.parquet"),
                "--out",
                str(tmp_path / "o"),
                "--prior",
                "flat",
            ]
        )
    assert info.value.code == 2 and "invalid choice: 'flat'" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_sweep_identifiability_keeps_reference_values_for_fields_the_sle_ignores():
    rng = np.random.default_rng(0)
    n = 500
    s = pd.DataFrame(
        {
            "time_headway": rng.uniform(0.3, 3.0, n),
            "max_accel": rng.uniform(0.5, 8.0, n),
            "comfort_decel": rng.uniform(1.0, 15.0, n),
        }
    )
    # time_headway dominates, max_accel matters once its effect is removed, comfort_decel not at all.
    s["score"] = -s["time_headway"] + 0.15 * s["max_accel"] + rng.normal(0, 0.1, n)
    s["sle_o"] = np.exp(s["score"] - 1)
    s["sle_l"] = 0.002 + rng.uniform(0, 1e-4, n)
    table = sensitivity(s, ["time_headway", "max_accel", "comfort_decel"], band=2.0)
    assert table["field"].tolist() == ["time_headway", "max_accel", "comfort_decel"]  # by eta^2
    got = dict(zip(table["field"], table["identified"]))
    assert got == {"time_headway": True, "max_accel": True, "comfort_decel": False}
    row = table.set_index("field")
    assert row.loc["max_accel", "effect"] == pytest.approx(0.15 * 7.5 * 0.9, rel=0.2)  # bin means span 90 % of x
    assert row.loc["comfort_decel", "effect"] < row.loc["comfort_decel", "null"] * 1.5
    with pytest.raises(ValueError, match="band"):
        sensitivity(s, ["time_headway"], band=0.0)
    paper = presets.paper()
    drawn = {"moderate": paper["moderate"].replace(comfort_decel=11.9, time_headway=1.2)}
    kept, replaced = keep_identified(drawn, paper, got)
    assert kept["moderate"].comfort_decel == paper["moderate"].comfort_decel
    assert kept["moderate"].time_headway == 1.2 and replaced == {"moderate": ["comfort_decel"]}


def test_correlation_ratio_is_one_for_a_function_of_the_bins_and_near_zero_for_noise():
    x = np.repeat(np.arange(10.0), 50)
    assert correlation_ratio(x, x**2) == pytest.approx(1.0)
    noise = np.random.default_rng(0).normal(size=500)
    assert correlation_ratio(np.random.default_rng(1).uniform(size=500), noise) < 0.05


def test_population_prior_is_fitted_across_the_drivers_of_the_file(recording):
    from socialdrive.calibration.tracks import add_leaders, fit_drivers, following_episodes, vehicle_table
    from socialdrive.traffic.tracks import read_tracks

    root, _ = recording
    df, header = read_tracks(root / "tracks.parquet")
    vehicles = vehicle_table(header)
    d = add_leaders(df, vehicles)
    config = TracksConfig(prior="population", fit=FitConfig(maxiter=15, popsize=6))
    episodes = following_episodes(d, header["dt"], config)
    fits, drivers = fit_drivers(d, episodes, vehicles, header["dt"], config, progress=False)
    prior = drivers.attrs["prior"]
    assert prior["name"] == "population"
    # fewer than 5 drivers identify a field in the first pass: it keeps the literature prior, said so
    for f in FIT_FIELDS:
        assert prior["source"][f].startswith(("population: ", "literature ("))
    assert prior["source"]["desired_speed"].startswith("literature (")
    assert set(fits["prior"]) == {"population"} and len(fits) == len(episodes)
    with pytest.raises(ValueError, match="prior='flat'; accepted: literature, population, none"):
        TracksConfig(prior="flat")
