"""socialdrive.calibration.sweep: a tiny sweep end to end, resume after an interruption, worker-count
independence and refusal of a foreign directory (the Ray executor: tests/test_ray.py)."""

import pandas as pd
import pytest
from helpers import assert_files

import socialdrive.calibration.sweep as sweep_mod
from socialdrive.calibration.protocol import Protocol
from socialdrive.calibration.space import ParameterSpace
from socialdrive.calibration.sweep import SweepConfig, read_rows, run_sweep
from socialdrive.traffic import presets

# Short episodes keep the sweep tests fast; the protocol is otherwise the default one.
PROTOCOL = Protocol(scenario="merge", duration=8.0, backend="fast")
SPACE = ParameterSpace(ranges={"time_headway": (0.5, 3.0), "max_accel": (1.0, 7.0), "politeness": (0.0, 1.0)})


def config(**changes):
    base = dict(space=SPACE, protocol=PROTOCOL, samples=6, seeds=2, sampler="lhs", seed=1)
    base.update(changes)
    return SweepConfig(**base)


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep")
    result = run_sweep(config(), out, workers=1, chunk=2, progress=False)
    return out, result


def test_sweep_writes_every_output(finished):
    out, result = finished
    assert_files(
        out,
        "config.json",
        "sweep.parquet",
        "samples.parquet",
        "presets.json",
        "summary.md",
        "figures/sle_scatter.png",
        "figures/params_vs_score.png",
        "figures/sle_timeseries.png",
        "figures/params_vs_lateral_score.png",
        "figures/params_vs_longitudinal_score.png",
    )
    df = pd.read_parquet(out / "sweep.parquet")
    # one row per (sample, seed): 6 sweep samples + 9 anchors (paper presets, lateral and
    # longitudinal axis anchors), 2 seeds each
    assert len(df) == (6 + 9) * 2 and not df.duplicated(["sample", "seed"]).any()

    # Each class is its score's (classes at -1/2 and +1/2 band units), one per sample (its seeds
    # pooled), and the sweep's class counts are the samples' classes.
    def band(score):
        return "aggressive" if score > 0.5 else "conservative" if score < -0.5 else "moderate"

    for col, score in (("behavior", "score"), ("lateral", "score_lateral"), ("longitudinal", "score_longitudinal")):
        assert (df[col] == df[score].map(band)).all(), col
        assert (df.groupby("sample")[col].nunique() == 1).all(), col
    per_sample = df[df.role == "sweep"].drop_duplicates("sample")
    assert result["class_counts"] == {
        c: int((per_sample.behavior == c).sum()) for c in ("aggressive", "moderate", "conservative")
    }
    # The anchors the classifier is fitted on fall in their own classes: the paper presets on
    # both axes, each axis anchor on its axis; a lateral anchor (moderate IDM fields) stays
    # longitudinally moderate. (A longitudinal anchor does move the lateral figures: not asserted.)
    for role, cols in (
        ("anchor", ("behavior", "lateral", "longitudinal")),
        ("anchor_lateral", ("lateral",)),
        ("anchor_longitudinal", ("longitudinal",)),
    ):
        rows = df[df.role == role]
        for col in cols:
            assert (rows[col] == rows["name"]).all(), (role, col, rows[["name", col]])
    assert (df.loc[df.role == "anchor_lateral", "longitudinal"] == "moderate").all()
    for col in (
        "sle_l",
        "sle_o",
        "lane_change_rate",
        "cut_in_rate",
        "imposed_braking",
        "mean_speed",
        "lane_changes_per_vehicle_minute",
        "min_ttc",
        "crash_rate",
        "score",
        "score_lateral",
        "score_longitudinal",
    ):
        assert col in df and df[col].notna().all(), col
    for role in ("anchor", "anchor_lateral", "anchor_longitudinal"):
        assert sorted(df.loc[df.role == role, "name"].unique()) == ["aggressive", "conservative", "moderate"], role
    # the axis anchors differ from the moderate preset only in their axis' fields
    lat = df[(df.role == "anchor_lateral") & (df.name == "aggressive")].iloc[0]
    assert (lat["politeness"], lat["time_headway"]) == (0.0, 1.0)
    lon = df[(df.role == "anchor_longitudinal") & (df.name == "aggressive")].iloc[0]
    assert (lon["politeness"], lon["time_headway"]) == (0.3, 0.5)
    doc = presets.read(out / "presets.json")
    assert set(doc["presets"]) == {"aggressive", "moderate", "conservative"}
    prov = doc["provenance"]
    assert (prov["scenario"], prov["samples"], prov["seeds"], prov["backend"]) == ("merge", 6, 2, "fast")
    assert prov["package_version"]
    assert doc["classifier"]["kind"] == "socialdrive/style-classifier"
    assert doc["classifier"]["lateral"]["features"] == ["lane_change_rate", "cut_in_rate", "imposed_braking"]
    assert doc["classifier"]["longitudinal"]["features"] == ["sle_l", "sle_o"]
    assert set(prov["identifiability"]["scores"]) == {"lateral", "longitudinal", "combined"}
    assert set(prov["axis_class_counts"]) == {"lateral", "longitudinal"}
    assert sum(prov["axis_class_counts"]["lateral"].values()) == 6
    for v in prov["validation"].values():
        assert {"lateral", "longitudinal", "behavior", "score_lateral", "score_longitudinal"} <= set(v)
    # The calibrated presets take the space's fixed values and vary only within its ranges.
    for p in doc["presets"].values():
        assert p.desired_speed == 30.0 and 0.5 <= p.time_headway <= 3.0
    assert "paper" in (out / "summary.md").read_text()


def test_rerun_resumes_without_simulating(finished):
    out, _ = finished
    before = pd.read_parquet(out / "sweep.parquet")
    again = run_sweep(config(), out, workers=1, chunk=2, progress=False)
    assert again["simulated"] == 0 and again["skipped"] == 15
    pd.testing.assert_frame_equal(before, pd.read_parquet(out / "sweep.parquet"))


def test_interruption_keeps_finished_chunks_and_resume_matches(finished, tmp_path, monkeypatch):
    ref_dir, _ = finished
    reference = pd.read_parquet(ref_dir / "sweep.parquet")
    real = sweep_mod.run_chunk
    calls = {"n": 0}

    def interrupted(task):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(task)

    monkeypatch.setattr(sweep_mod, "run_chunk", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(config(), tmp_path, workers=1, chunk=2, progress=False)
    kept = read_rows(tmp_path)
    assert kept["sample"].nunique() == 4  # the two chunks that finished, nothing of the third
    monkeypatch.setattr(sweep_mod, "run_chunk", real)
    result = run_sweep(config(), tmp_path, workers=1, chunk=3, progress=False)
    assert result["simulated"] == 11 and result["skipped"] == 4
    pd.testing.assert_frame_equal(reference, pd.read_parquet(tmp_path / "sweep.parquet"))


def _rows(path):
    return read_rows(path).drop(
        columns=["score", "behavior", "score_lateral", "score_longitudinal", "lateral", "longitudinal"], errors="ignore"
    )


def test_results_do_not_depend_on_worker_count(finished, tmp_path):
    # Two worker processes and another chunking give the same rows; the fit is a function of
    # the rows (test_rerun_resumes_without_simulating), so the same presets follow.
    ref_dir, _ = finished
    result = run_sweep(config(), tmp_path, workers=2, chunk=4, progress=False, finish=False)
    assert result["simulated"] == 15
    pd.testing.assert_frame_equal(_rows(ref_dir), _rows(tmp_path))


def test_a_directory_of_another_sweep_is_refused(finished, tmp_path):
    out, _ = finished
    with pytest.raises(ValueError, match="different configuration .*samples"):
        run_sweep(config(samples=7), out, progress=False)
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="not empty"):
        run_sweep(config(), tmp_path, progress=False)
