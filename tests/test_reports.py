"""reports: runner (resume, skip, sharing, foreign folders), stats and hypotheses on constructed
data, the HTML page and report.md, and the command's bad-input messages.

The machinery is driven by a constructed backend (no training): its numbers are functions of the
cell, so the tests can say what each table must hold."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import RecordingBackend

from socialdrive.cli import main
from socialdrive.reports import stats
from socialdrive.reports.build import build_report
from socialdrive.reports.profiles import GRIDS_DIR, PROFILES, STUDIES, load_grid
from socialdrive.reports.runner import Runner
from socialdrive.reports.specs import EvalSpec, TrainSpec

CRASH = {"aggressive": 0.30, "moderate": 0.15, "conservative": 0.05, "mixed": 0.12}


class FakeBackend(RecordingBackend):
    """Writes a run folder like marl's and answers evaluate with numbers derived from the cell:
    crash rate by behaviour (AV_E x 2, SAA x 1.5, safe_th > 0 halves it), DT 300 m less 100 C."""

    def __init__(self, fail_train_once: set[str] | None = None):
        super().__init__()
        self.fail_once = set(fail_train_once or ())

    def train(self, spec, run_dir, init_dir):
        self.record("train", spec.key)
        with self.lock:
            if spec.key in self.fail_once:
                self.fail_once.discard(spec.key)
                raise RuntimeError("killed")
        self.write_config(spec, run_dir)
        ep = np.arange(1, 31)
        start = 0.5 if init_dir is not None else -1.0  # transfer starts higher
        pd.DataFrame({"episode": ep, "return": start + ep / 10.0}).to_csv(run_dir / "metrics.csv", index=False)

    def evaluate(self, spec, run_dir, log):
        self.record("evaluate", spec.key)
        cfg = json.loads((run_dir / "config.json").read_text())
        c = CRASH.get(spec.behavior, 0.1)
        if spec.presets:
            level = json.loads(Path(spec.presets).read_text())["provenance"]["longitudinal_level"]
            c = 0.05 + 0.3 * level
        mode = cfg.get("mode", "AV_S")
        c *= {"AV_S": 1.0, "AV_E": 2.0, "SAA": 1.5}[mode]
        if (spec.safe_th if spec.safe_th is not None else cfg.get("safe_th", 1.5)) > 0:
            c *= 0.5
        if cfg.get("behavior") != spec.behavior or cfg.get("scenario") != spec.scenario:
            c = min(1.0, c + 0.1)  # off-diagonal: worse
        n = spec.episodes
        return self.result(n, int(round(c * n)), 300.0 - 100.0 * c)


def _specs(n_evals=3):
    t = TrainSpec.make("smoke", {"episodes": 2, "scenario": "merge", "behavior": "aggressive"})
    evals = [
        EvalSpec.make("s", f"c{i}", t, "merge", b, 10)
        for i, b in enumerate(["aggressive", "moderate", "conservative"][:n_evals])
    ]
    return t, evals


# -- runner -------------------------------------------------------------------------------------
def test_runner_skips_finished_cells_and_resumes_after_failure(tmp_path):
    t, evals = _specs()
    fake = FakeBackend(fail_train_once={t.key})
    r = Runner(tmp_path / "out", "smoke", backend=fake, workers=2, progress=False)
    rep = r.run([t], evals)
    assert rep.trained == 0 and rep.evaluated == 0
    assert len(rep.failures) == 4  # the training and the three evaluations that need it
    assert r.results(evals).empty
    rep = r.run([t], evals)  # resume
    assert (rep.trained, rep.evaluated) == (1, 3) and not rep.failures
    df = r.results(evals)
    assert list(df["behavior"]) == ["aggressive", "moderate", "conservative"]
    n_calls = len(fake.calls)
    rep = Runner(tmp_path / "out", "smoke", backend=fake, progress=False).run([t], evals)
    assert len(fake.calls) == n_calls and rep.skipped == 4  # nothing re-run
    (r.eval_path(evals[1])).unlink()  # one lost evaluation: only it runs again
    Runner(tmp_path / "out", "smoke", backend=fake, progress=False).run([t], evals)
    assert fake.calls[n_calls:] == [("evaluate", evals[1].key)]


def test_runner_refuses_a_results_folder_of_another_profile(tmp_path):
    Runner(tmp_path / "out", "smoke", backend=FakeBackend(), progress=False)
    with pytest.raises(ValueError, match="holds profile 'smoke'.*not 'standard'"):
        Runner(tmp_path / "out", "standard", backend=FakeBackend(), progress=False)
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "x.txt").write_text("mine")
    with pytest.raises(ValueError, match="not a socialdrive results folder"):
        Runner(tmp_path / "other", "smoke", backend=FakeBackend(), progress=False)


def test_same_resolved_training_config_shares_one_run(tmp_path):
    a = TrainSpec.make("smoke", {"episodes": 2, "behavior": "aggressive", "mode": "AV_S"})
    b = TrainSpec.make("smoke", {"behavior": "aggressive", "episodes": 2.0})  # mode AV_S is the default
    c = TrainSpec.make("smoke", {"episodes": 2, "behavior": "moderate"})
    assert a.key == b.key != c.key
    fake = FakeBackend()
    r = Runner(tmp_path / "out", "smoke", backend=fake, progress=False)
    e1 = EvalSpec.make("adaptation", "x", a, "merge", "aggressive", 5)
    e2 = EvalSpec.make("coordination", "y", b, "merge", "aggressive", 5)  # same evaluation too
    r.run([a, b, c], [e1, e2])
    assert sum(1 for k, _ in fake.calls if k == "train") == 2
    assert sum(1 for k, _ in fake.calls if k == "evaluate") == 1
    assert set(r.results([e1, e2])["study"]) == {"adaptation", "coordination"}


def test_unknown_training_key_is_named_before_anything_runs():
    pytest.importorskip("socialdrive.marl.config")
    with pytest.raises(ValueError, match="no_such_key"):
        TrainSpec.make("smoke", {"no_such_key": 1}).key


def test_transfer_training_runs_after_its_source(tmp_path):
    src = TrainSpec.make("smoke", {"episodes": 2, "scenario": "exit"})
    dst = TrainSpec.make("smoke", {"episodes": 2, "scenario": "merge"}, init_from=src)
    assert dst.key != TrainSpec.make("smoke", {"episodes": 2, "scenario": "merge"}).key
    fake = FakeBackend()
    Runner(tmp_path / "out", "smoke", backend=fake, workers=2, progress=False).run([dst], [])
    assert [k for _, k in fake.calls] == [src.key, dst.key]


# -- stats --------------------------------------------------------------------------------------
def test_a_error_and_gains_follow_their_definitions():
    assert stats.a_error(0.0, 400.0, 400.0) == 0.0
    assert math.isclose(stats.a_error(30.0, 300.0, 400.0), 2 / 3 * 30 + 1 / 3 * 100 * 0.25)
    rows = pd.DataFrame(
        [
            {
                "level": 1.0,
                "mode": "AV_S",
                "episodes": 100,
                "crash_count": 5,
                "crash_rate": 0.05,
                "distance_travelled_av": 330.0,
                "distance_travelled_av_lo": 320.0,
                "distance_travelled_av_hi": 340.0,
            },
            {
                "level": 1.0,
                "mode": "AV_E",
                "episodes": 100,
                "crash_count": 25,
                "crash_rate": 0.25,
                "distance_travelled_av": 300.0,
                "distance_travelled_av_lo": 290.0,
                "distance_travelled_av_hi": 310.0,
            },
        ]
    )
    pg = stats.performance_gains(rows, ["level"]).iloc[0]
    assert math.isclose(pg.PG_safety, 20.0) and pg.PG_safety_lo > 0 and pg.PG_safety_hi < 40
    assert math.isclose(pg.PG_efficiency, 10.0) and pg.PG_efficiency_lo < 10 < pg.PG_efficiency_hi


def test_h1_supported_when_gain_rises_and_not_when_it_falls():
    levels = np.repeat([0.0, 0.25, 0.5, 0.75, 1.0], 1)
    rising = pd.DataFrame(
        {"level": levels, "PG_safety": [1, 3, 4, 8, 12], "PG_efficiency": [0.5, 1, 2, 2.5, 4], "n_avs": 4}
    )
    h = stats.h1(rising)
    assert h.verdict == "supported"
    assert all(s["rho"] == pytest.approx(1.0) for s in h.statistics["series"])
    assert "rho = 1" in h.summary
    falling = rising.assign(PG_safety=[12, 8, 4, 3, 1])
    h = stats.h1(falling)
    assert h.verdict == "not supported" and "rho = -1" in h.summary
    flat_noise = rising.assign(PG_safety=[3, 1, 4, 1, 5], PG_efficiency=[2, 7, 1, 8, 2])
    assert stats.h1(flat_noise).verdict == "not supported"
    assert stats.h1(rising.iloc[:2]).verdict == "inconclusive"
    three = stats.h1(rising.iloc[:3])  # a perfect order of 3 levels: p = 1/6, cannot decide
    assert three.verdict == "inconclusive" and three.statistics["series"][0]["p"] == pytest.approx(1 / 6)


def _matrix(diag_low: bool):
    doms = [f"{s}, {b}" for s in ("merge", "exit") for b in ("aggressive", "moderate", "conservative")]
    rng = np.random.default_rng(0)
    m = pd.DataFrame(rng.uniform(20, 40, (6, 6)), index=doms, columns=doms)
    for d in doms:
        m.loc[d, d] = rng.uniform(1, 5) if diag_low else rng.uniform(45, 60)
    return m


def test_h2_compares_diagonal_and_off_diagonal_adaptation_error():
    h = stats.h2(_matrix(True))
    assert h.verdict == "supported" and h.statistics["p"] < 0.01
    assert h.statistics["difference"] > 15
    ca = h.statistics["conservative_to_aggressive"]
    assert {(x["train"], x["test"]) for x in ca} == {
        ("merge, conservative", "merge, aggressive"),
        ("exit, conservative", "exit, aggressive"),
    }
    assert stats.h2(_matrix(False)).verdict == "not supported"
    assert stats.h2(_matrix(True).iloc[:1, :1]).verdict == "inconclusive"


def test_adaptation_matrices_take_dt_max_per_test_column():
    df = pd.DataFrame(
        [
            {"train_domain": a, "test_domain": b, "crash_rate": c, "distance_travelled_av": dt}
            for a, b, c, dt in [("A", "A", 0.0, 300), ("A", "B", 0.1, 200), ("B", "A", 0.2, 150), ("B", "B", 0.0, 400)]
        ]
    )
    m = stats.adaptation_matrices(df)
    assert m["C"].loc["B", "A"] == pytest.approx(20.0)
    assert m["A_error"].loc["A", "A"] == pytest.approx(0.0)
    assert m["A_error"].loc["B", "A"] == pytest.approx(2 / 3 * 20 + 1 / 3 * 100 * 0.5)
    assert m["A_error"].loc["A", "B"] == pytest.approx(2 / 3 * 10 + 1 / 3 * 100 * 0.5)


def test_h3_verdict_follows_the_interval_of_the_crash_difference():
    assert stats.h3(30, 100, 5, 100).verdict == "supported"
    h = stats.h3(5, 100, 30, 100)
    assert h.verdict == "not supported" and h.statistics["difference_pp"] == pytest.approx(-25.0)
    assert stats.h3(3, 20, 2, 20).verdict == "inconclusive"
    assert stats.h3(0, 4, 0, 4).verdict == "inconclusive"  # no crashes in 4 episodes says little
    assert stats.h3(10, 1000, 10, 1000).verdict == "not supported"  # equal, and tight enough to rule out 5 pp
    d, lo, hi = stats.rate_difference_ci(30, 100, 5, 100)
    assert lo < d < hi and lo > 0


def test_episodes_to_threshold():
    assert stats.episodes_to_threshold([1, 2, 3, 4, 5], [0, 0, 1, 1, 1], 1.0, window=2) == 4.0
    assert math.isnan(stats.episodes_to_threshold([1, 2], [0, 0], 1.0))


# -- grids and the command ----------------------------------------------------------------------
def test_every_study_has_every_profile():
    for study in STUDIES:
        for profile in PROFILES:
            g = load_grid(study, profile)
            assert g["study"] == study and g["eval_episodes"] >= 1


@pytest.mark.parametrize(
    "argv,expect",
    [
        (["report", "nonsense", "--out", "x"], "unknown study 'nonsense'; accepted: calibration, adaptation"),
        (
            ["report", "all", "--profile", "huge", "--out", "x"],
            "unknown profile 'huge'; accepted: smoke, standard, paper",
        ),
    ],
)
def test_report_bad_names_list_the_choices(argv, expect, capsys, tmp_path):
    assert main(argv[:-1] + [str(tmp_path / argv[-1])]) == 2
    err = capsys.readouterr().err
    assert expect in err and "Traceback" not in err


def _grids(tmp_path, **extra) -> Path:
    d = tmp_path / "grids"
    shutil.copytree(GRIDS_DIR, d)
    for study, text in extra.items():
        with open(d / f"{study}.toml", "a") as fh:
            fh.write(text)
    return d


def test_grid_referring_to_a_missing_preset_or_checkpoint_says_which(tmp_path):
    d = tmp_path / "g1"
    shutil.copytree(GRIDS_DIR, d)
    text = (d / "safety.toml").read_text().replace("[smoke]\n", '[smoke]\npresets = "data/presets/nowhere.json"\n', 1)
    (d / "safety.toml").write_text(text)
    with pytest.raises(ValueError, match="presets file 'data/presets/nowhere.json'"):
        build_report(["safety"], "smoke", tmp_path / "o1", backend=FakeBackend(), grids_dir=d, progress=False)
    d = tmp_path / "g2"
    shutil.copytree(GRIDS_DIR, d)
    text = (
        (d / "coordination.toml")
        .read_text()
        .replace("[standard]", '[smoke.checkpoints]\n"MAA aggressive" = "data/reference/no-run"\n\n[standard]', 1)
    )
    (d / "coordination.toml").write_text(text)
    with pytest.raises(ValueError, match="checkpoint 'data/reference/no-run' for 'MAA aggressive'"):
        build_report(["coordination"], "smoke", tmp_path / "o2", backend=FakeBackend(), grids_dir=d, progress=False)


def test_report_page_has_every_table_figure_and_verdict(tmp_path, monkeypatch):
    studies = ["adaptation", "sensitivity", "coordination", "transfer", "safety", "comparison"]
    fake = FakeBackend()
    grids = tmp_path / "grids"  # the smoke grids with enough episodes that the rates are not all rounding
    shutil.copytree(GRIDS_DIR, grids)
    (grids / "profiles.toml").write_text(
        (grids / "profiles.toml").read_text().replace("eval_episodes = 4", "eval_episodes = 200", 1)
    )
    monkeypatch.chdir(tmp_path)  # a relative --out, as users type it
    res = build_report(studies, "smoke", "out", backend=fake, workers=2, progress=False, grids_dir=grids)
    assert not res["failures"] and res["index"] == str(tmp_path / "out" / "index.html")
    out = tmp_path / "out"
    page = (out / "index.html").read_text()
    md = (out / "report.md").read_text()
    # each study's section, its tables and its figures, embedded
    for study in studies:
        assert f"id='{study}'" in page
    n_png = len(list((out / "figures").glob("*.png")))
    assert n_png >= 10 and page.count("src='data:image/png;base64,") == n_png and "figure missing" not in page
    assert "<script" not in page and "http" not in page.split("</style>")[1].split("written")[0].replace("https", "")
    for name in ("adaptation_A_error", "coordination", "safety", "comparison", "sensitivity_pg", "transfer"):
        assert (out / "tables" / f"{name}.csv").exists(), name
        assert f"tables/{name}.csv" in page and f"tables/{name}.csv" in md
    # the paper's numbers beside ours
    assert "24.1" in page and "397" in page
    # every mission table shows MF (the authors' rule) and the missions completed
    missions = pd.read_csv(out / "tables" / "coordination_missions.csv")
    assert {"MF % [CI]", "completed % [CI]"} <= set(missions.columns) and len(missions) >= 2
    assert {"MF % [CI]", "completed % [CI]"} <= set(pd.read_csv(out / "tables" / "adaptation_cells.csv").columns)
    assert any(c.endswith("completed %") for c in pd.read_csv(out / "tables" / "comparison.csv").columns)
    # verdicts computed from the constructed data: crash rises with level, AV_E doubles it -> H1
    # supported; the fake makes off-diagonal cells worse -> H2 supported; safe_th halves -> H3
    hyps = {h["name"]: h for h in res["hypotheses"]}
    # smoke has 3 levels: rho = 1 for both gains, p = 1/6 -> inconclusive, not supported
    assert hyps["H1"]["verdict"] == "inconclusive"
    assert all(x["rho"] == pytest.approx(1.0) for x in hyps["H1"]["statistics"]["series"])
    assert hyps["H2"]["verdict"] == "inconclusive"  # 2 x 2 matrix: p >= 1/6 whatever the data
    assert hyps["H2"]["statistics"]["difference"] > 0
    assert hyps["H3"]["statistics"]["difference_pp"] > 0
    for h in hyps.values():
        assert h["verdict"] in page and h["summary"] in md
    results = pd.read_parquet(out / "results" / "adaptation.parquet")
    assert len(results) == 4 and {"crash_rate_lo", "crash_rate_hi", "episodes"} <= set(results.columns)
    assert pd.read_csv(out / "results" / "adaptation.csv").shape == results.shape
    # rerun: nothing runs again; the report is rewritten from the stored results
    n = len(fake.calls)
    res2 = build_report(studies, "smoke", tmp_path / "out", backend=fake, workers=2, progress=False, grids_dir=grids)
    assert len(fake.calls) == n and res2["evaluated"] == 0
    assert json.loads((out / "timings.json").read_text())["total_wall_s"] >= 0
    # the publishable subset, with each run's network and config (what evaluate needs)
    from socialdrive.reports.export import export_reference

    ref = export_reference(out, tmp_path / "reference")
    # report.md is the page that ships; index.html (figures again as base64) is not copied
    assert (ref / "report.md").read_text() == (out / "report.md").read_text() and not (ref / "index.html").exists()
    assert sorted(p.name for p in (ref / "tables").iterdir()) == sorted(p.name for p in (out / "tables").iterdir())
    runs = list((ref / "runs").iterdir())
    assert len(runs) == len(list((out / "runs").iterdir())) and all((r / "config.json").exists() for r in runs)


def test_runs_are_reused_from_a_reference_folder_instead_of_trained(tmp_path, monkeypatch):
    t, evals = _specs(1)
    fake = FakeBackend()
    Runner(tmp_path / "first", "smoke", backend=fake, progress=False).run([t], evals)
    ref = tmp_path / "reference"
    (ref / t.key).mkdir(parents=True)
    for name in ("config.json", "metrics.csv"):
        shutil.copyfile(tmp_path / "first" / "runs" / t.key / name, ref / t.key / name)
    (ref / t.key / "model.pt").write_bytes(b"weights")
    fake2 = FakeBackend()
    r = Runner(tmp_path / "second", "smoke", backend=fake2, progress=False, reuse_runs=ref)
    rep = r.run([t], evals)
    assert [k for k, _ in fake2.calls] == ["evaluate"] and rep.evaluated == 1
    assert (r.run_dir(t) / "model.pt").read_bytes() == b"weights"
    # the source as given outside the repository, by its place in it inside (the shipped runs)
    assert json.loads((r.run_dir(t) / "report_done.json").read_text())["reused_from"] == str((ref / t.key).resolve())
    monkeypatch.setattr("socialdrive.reports.runner.REPO_ROOT", tmp_path)
    Runner(tmp_path / "fourth", "smoke", backend=FakeBackend(), progress=False, reuse_runs=ref).run([t], evals)
    done = json.loads((tmp_path / "fourth" / "runs" / t.key / "report_done.json").read_text())
    assert done["reused_from"] == f"reference/{t.key}"
    with pytest.raises(ValueError, match="not a folder of trained runs"):
        Runner(tmp_path / "third", "smoke", backend=fake2, progress=False, reuse_runs=tmp_path / "nowhere")


def test_speed_floor_note_only_when_conservative_cells_crash_with_a_20_m_s_floor(tmp_path):
    from socialdrive.reports.studies.common import speed_floor_note

    old, wide = tmp_path / "old", tmp_path / "wide"
    for run, cfg in ((old, {}), (wide, {"av_target_speeds": [0, 5, 10, 15, 20, 25, 30]})):
        run.mkdir()
        (run / "config.json").write_text(json.dumps(cfg))
    df = pd.DataFrame(
        {"behavior": ["conservative", "aggressive"], "crash_rate": [0.9, 0.1], "checkpoint": [str(old), str(old)]}
    )
    (note,) = speed_floor_note(df)
    assert "90 %" in note and "20 m/s" in note
    assert speed_floor_note(df.assign(checkpoint=str(wide))) == []
    assert speed_floor_note(df.assign(crash_rate=[0.2, 0.1])) == []


def test_shipped_reference_networks_load_and_evaluate(capsys):
    """The standard reference ships its trained networks; each loads, and one evaluates."""
    from socialdrive.marl.run import load_model

    root = Path(__file__).resolve().parents[1] / "data" / "reference" / "standard" / "runs"
    runs = sorted(p for p in root.iterdir() if (p / "model.pt").exists())
    assert len(runs) >= 30
    for run in runs:
        load_model(run)
    assert main(["evaluate", "--checkpoint", str(runs[0]), "--episodes", "2", "--backend", "fast", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["episodes"] == 2


def test_report_set_trains_every_cell_with_it_and_cells_pool_their_seeds(tmp_path):
    """``report --set``: every training carries the setting; the smoke comparison grid trains two
    seeds per cell, pooled into one row with both intervals and a per-network table."""
    fake = FakeBackend()
    res = build_report(
        ["comparison"],
        "smoke",
        tmp_path / "out",
        backend=fake,
        progress=False,
        train_overrides={"speed_floor": 0.0, "traffic": "mixed"},
    )
    assert not res["failures"]
    configs = [json.loads(p.read_text()) for p in (tmp_path / "out" / "runs").glob("*/config.json")]
    assert configs and all(c["speed_floor"] == 0.0 and c["traffic"] == "mixed" for c in configs)
    assert sorted({c["seed"] for c in configs}) == [0, 1]
    nets = pd.read_csv(tmp_path / "out" / "tables" / "comparison_networks.csv")
    assert set(nets["networks"]) == {"2 (seeds 0,1)"}
    assert {"C % episode-level", "C % seed-level", "MF % seed-level"} <= set(nets.columns)
    assert len(pd.read_parquet(tmp_path / "out" / "results" / "comparison.parquet")) == 2 * len(nets)
    assert (
        "--set speed_floor=0.0 --set traffic=mixed"
        in json.loads((tmp_path / "out" / "timings.json").read_text())["invocations"][0]["command"]
    )
