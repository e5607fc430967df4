"""socialdrive ablate: grid checks before anything runs, planning (keys shared with the studies),
pooling over training seeds, derived metrics, the page, resuming, and the example grids run at
smoke scale with the real train / evaluate commands (in-process, to spare the start-up of a
subprocess per cell); plus result tables whose checkpoint paths survive a copied folder.

Most tests drive a constructed backend whose numbers are functions of the cell, so they can say
what each table must hold."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import SOCIALDRIVE, RecordingBackend, checkout_env, start_quiet, wait_until

from socialdrive.cli import main
from socialdrive.reports import stats
from socialdrive.reports.ablate import plan, run_ablation
from socialdrive.reports.ablation_grid import METRICS, load_grid
from socialdrive.reports.cli_backend import CLIBackend
from socialdrive.reports.jobs import read_job, run_job, write_job
from socialdrive.reports.results import read_results
from socialdrive.reports.runner import Runner
from socialdrive.reports.specs import REPO_ROOT, EvalSpec, TrainSpec

EXAMPLES = REPO_ROOT / "examples" / "ablations"


class CellBackend(RecordingBackend):
    """Trains nothing (writes the run's config) and evaluates to numbers derived from the cell:
    C = 0.1 + 0.2 hv_level + 0.05 (n_avs - 2), doubled for AV_E, plus 0.1 per training seed;
    DT = 300 - 100 C; 20 interventions per episode times safe_th."""

    def train(self, spec, run_dir, init_dir):
        self.record("train", spec.key)
        self.write_config(spec, run_dir)

    @staticmethod
    def crash(spec, cfg) -> float:
        level = json.loads(Path(spec.presets).read_text())["provenance"]["hv_level"] if spec.presets else 0.0
        n_avs = dict(spec.options).get("n_avs", 2)
        c = 0.1 + 0.2 * level + 0.05 * (n_avs - 2) + 0.1 * cfg.get("seed", 0)
        return c * (2.0 if cfg.get("mode") == "AV_E" else 1.0)

    def evaluate(self, spec, run_dir, log):
        self.record("evaluate", spec.key)
        cfg = json.loads((run_dir / "config.json").read_text())
        n = spec.episodes
        k = int(round(self.crash(spec, cfg) * n))
        return self.result(
            n, k, 300.0 - 100.0 * k / n, interventions_per_episode=20.0 * (spec.safe_th or 0.0), checkpoint=str(run_dir)
        )


class InProcessCLI(CLIBackend):
    """The runner's real jobs (``reports.jobs``: training and evaluation through marl's API), run
    in this process instead of a worker process."""

    def _run(self, job_file, log):
        run_job(read_job(job_file), log=lambda m: None)


def write_grid(tmp_path: Path, text: str, name: str = "grid.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


GOOD = """
title = "t"
metrics = ["C", "DT", "PG"]
[base]
scenario = "merge"
behavior = "mixed"
[axes.train]
mode = ["AV_S", "AV_E"]
[axes.eval]
hv_level = [0.0, 1.0]
n_avs = [2, 4]
[seeds]
train = [0, 1]
episodes = 20
"""


@pytest.mark.parametrize(
    "change, key, accepted",
    [
        (("[base]", "[base]\nphj = 1.0"), "base.phj", "accepted: profile, eval, scenario"),
        (
            (
                '[axes.train]\nmode = ["AV_S", "AV_E"]\n[axes.eval]\n',
                '[axes.train]\nsafe_th = [1.0, 2.0]\nmode = ["AV_S", "AV_E"]\n[axes.eval]\nsafe_th = [0.0, 1.0]\n',
            ),
            "axes.train.safe_th",
            "both a training axis and an evaluation axis",
        ),
        (("[axes.eval]", "[axes.eval]\nsafe_th = [0.0, 1.0]\n[axes.train]\nsafe_th = [1.0, 2.0]"), None, None),
        (("n_avs = [2, 4]", "n_avs = [2]"), "axes.eval.n_avs", "at least 2 values"),
        (("n_avs = [2, 4]", "n_avs = [0, 4]"), "axes.eval.n_avs = 0", "accepted: an integer >= 1"),
        (("hv_level = [0.0, 1.0]", "hv_level = [0.0, 1.5]"), "axes.eval.hv_level = 1.5", "in [0, 1]"),
        (
            ('mode = ["AV_S", "AV_E"]', 'mode = ["AV_S", "AV_E"]\nphi = [0.0, 3.0]'),
            "axes.train.phi = 3.0",
            "must be in [0, pi/2]",
        ),
        (
            ('mode = ["AV_S", "AV_E"]', 'mode = ["AV_S", "AV_X"]'),
            "axes.train.mode = 'AV_X'",
            "accepted: AV_S, AV_E, SAA",
        ),
        (
            ("[axes.eval]", "[axes.eval]\nweather = [1, 2]"),
            "axes.eval.weather",
            "accepted: scenario, behavior, safe_th",
        ),
        (('"C", "DT", "PG"', '"C", "speed"'), "metrics", "accepted: C, MF, completed, DT"),
        (
            ('mode = ["AV_S", "AV_E"]', "phi = [0.0, 0.5]"),
            "metrics",
            "PG (of AV_S over AV_E) needs a training axis mode",
        ),
        (
            ("n_avs = [2, 4]", 'n_avs = [2, 3, 4]\n[axes]\ncombine = "zip"'),
            "axes.combine",
            "zip needs axes of one length; got mode: 2, hv_level: 2, n_avs: 3",
        ),
        (("episodes = 20", "episodes = 0"), "seeds.episodes", "accepted: an integer >= 1"),
        (("[seeds]", '[[plots]]\nkind = "line"\nx = "lvl"\n[seeds]'), "plots[0].x", "accepted: mode, hv_level, n_avs"),
        (('title = "t"', 'title = "t"\ncolour = 1'), "colour", "accepted: title, description"),
    ],
)
def test_every_grid_mistake_is_one_line_naming_file_and_key_and_nothing_runs(
    tmp_path, capsys, monkeypatch, change, key, accepted
):
    def ran(*args):
        raise AssertionError("a command ran")

    monkeypatch.setattr(CLIBackend, "_run", ran)
    text = GOOD.replace(*change)
    assert text != GOOD
    path = write_grid(tmp_path, text)
    out = tmp_path / "out"
    assert main(["ablate", str(path), "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    if key is None:  # not TOML (a table given twice): still one line naming the file
        assert str(path) in err and not out.exists()
        return
    assert err.startswith(f"socialdrive ablate: error: {path}: {key}"), err
    assert accepted in err, err
    assert not out.exists()  # found before anything ran


def test_a_plot_naming_no_axis_and_a_bad_profile_are_refused(tmp_path):
    path = write_grid(tmp_path, GOOD + '\n[[plots]]\nkind = "heatmap"\nx = "hv_level"\ny = "lvl"\n')
    with pytest.raises(ValueError, match=r"plots\[0\]\.y: 'lvl' is not an axis; accepted: mode, hv_level, n_avs"):
        load_grid(path)
    path = write_grid(tmp_path, GOOD + '\n[[plots]]\nkind = "line"\nx = "mode"\nmetrics = ["PG"]\n')
    with pytest.raises(ValueError, match="PG compares the modes"):
        load_grid(path)
    with pytest.raises(ValueError, match=r"--profile: unknown profile 'huge'; accepted: smoke, standard, paper"):
        load_grid(write_grid(tmp_path, GOOD), "huge")


def test_plan_product_seeds_and_keys_shared_with_the_studies(tmp_path):
    grid = load_grid(write_grid(tmp_path, GOOD))
    cells = plan(grid, tmp_path / "out")
    assert len(grid.points()) == 2 * 2 * 2 and len(cells) == 16
    assert len({c.train.key for c in cells}) == 4  # mode x training seed
    assert len({c.evaluation.key for c in cells}) == 16
    assert {dict(c.evaluation.options)["n_avs"] for c in cells} == {2, 4}
    # the AV_S seed-0 network is the one the sensitivity study trains for mixed HVs (resolved-config hash)
    from socialdrive.reports.profiles import load_grid as study_grid
    from socialdrive.reports.studies import common as studies

    s = studies.train(study_grid("sensitivity", "smoke"), scenario="merge", behavior="mixed", n_avs=2, mode="AV_S")
    assert s.key in {c.train.key for c in cells if c.point["mode"] == "AV_S" and c.seed == 0}
    # a presets axis: shown as the grid names the files, evaluated with the files found
    pg = load_grid(
        write_grid(
            tmp_path,
            GOOD.replace(
                "hv_level = [0.0, 1.0]", 'presets = ["calibration/presets/merge.json", "calibration/presets/exit.json"]'
            ),
            "presets.toml",
        )
    )
    assert pg.values["presets"] == ["calibration/presets/merge.json", "calibration/presets/exit.json"]
    assert {c.evaluation.presets for c in plan(pg, tmp_path / "out2")} == {
        str(REPO_ROOT / "calibration" / "presets" / f"{s}.json") for s in ("merge", "exit")
    }
    # zip: the i-th values together
    zipped = load_grid(
        write_grid(tmp_path, GOOD.replace("n_avs = [2, 4]", "").replace("[seeds]", '[axes]\ncombine = "zip"\n[seeds]'))
    )
    assert [(p["mode"], p["hv_level"]) for p in zipped.points()] == [("AV_S", 0.0), ("AV_E", 1.0)]


def test_theta_example_at_the_standard_profile_reuses_the_shipped_exit_network():
    grid = load_grid(EXAMPLES / "theta_exit.toml", "standard")
    keys = {c.point["theta"]: c.train.key for c in plan(grid, Path("/nonexistent"))}
    from socialdrive.reports.profiles import load_grid as study_grid
    from socialdrive.reports.studies import common as studies

    ours = studies.train(study_grid("transfer", "standard"), scenario="exit", behavior="mixed", mode="AV_S")
    assert keys[math.pi / 4] == ours.key
    assert len(set(keys.values())) == 3


def test_pooled_cells_gains_page_and_resume(tmp_path):
    path = write_grid(
        tmp_path,
        GOOD + '\n[[plots]]\nkind = "line"\nx = "hv_level"\ngroup = "n_avs"\nmetrics = ["PG"]\n'
        '[[plots]]\nkind = "heatmap"\nx = "hv_level"\ny = "n_avs"\nmetrics = ["C"]\n'
        '[[plots]]\nkind = "table"\nx = "hv_level"\ny = "n_avs"\nmetrics = ["C"]\n'
        '[[plots]]\nkind = "table"\n',
    )
    out = tmp_path / "out"
    backend = CellBackend()
    res = run_ablation(path, out, backend=backend, progress=False, workers=2)
    assert res["failures"] == [] and (res["trained"], res["evaluated"]) == (4, 16)
    results = pd.read_parquet(out / "results.parquet")
    assert len(results) == 16 and set(results["train_seed"]) == {0, 1}
    assert {"mode", "hv_level", "n_avs"} <= set(results.columns)
    cells = pd.read_parquet(out / "cells.parquet")
    assert len(cells) == 8 and (cells["episodes"] == 40).all() and (cells["seeds"] == 2).all()
    # C pooled over the two seeds' episodes (k / n) with Wilson's interval on the pooled counts
    c = cells[(cells["mode"] == "AV_E") & (cells["hv_level"] == 1.0) & (cells["n_avs"] == 4)].iloc[0]
    k = sum(int(round(min(1.0, (0.1 + 0.2 + 0.1 + 0.1 * s) * 2) * 20)) for s in (0, 1))
    assert c["crash_count"] == k and c["crash_rate"] == pytest.approx(k / 40)
    assert (c["crash_rate_lo"], c["crash_rate_hi"]) == pytest.approx(stats.wilson(k, 40))
    # PG_safety = C(AV_E) - C(AV_S) per (hv_level, n_avs)
    gains = pd.read_csv(out / "tables" / "gains.csv")
    assert len(gains) == 4
    for _, g in gains.iterrows():
        pair = cells[(cells["hv_level"] == g["hv_level"]) & (cells["n_avs"] == g["n_avs"])].set_index("mode")
        assert g["PG_safety"] == pytest.approx(100 * (pair.loc["AV_E", "crash_rate"] - pair.loc["AV_S", "crash_rate"]))
    page = (out / "index.html").read_text()
    # a line per n_avs for each gain; a C heatmap per mode (the axis the plot does not show)
    assert sorted(p.stem for p in (out / "figures").glob("*.png")) == [
        "00_line_PG_efficiency",
        "00_line_PG_safety",
        "01_heatmap_crash_rate_mode_AV_E",
        "01_heatmap_crash_rate_mode_AV_S",
    ]
    assert page.count("<img") == 4 and page.count("<table>") == 2 + 1 + 1  # C pivot per mode, cells, gains
    assert "40" in pd.read_csv(next((out / "tables").glob("*_cells.csv"))).astype(str)["episodes"].tolist()
    assert (out / "report.md").exists() and (out / "results.csv").exists()
    # rerun: nothing is trained or evaluated again, and the log says what was already there
    backend2 = CellBackend()
    res = run_ablation(path, out, backend=backend2, progress=False)
    assert backend2.calls == [] and (res["trained"], res["evaluated"]) == (0, 0)
    assert res["finished_before"] == {"trainings": 4, "evaluations": 16}
    assert "4 trainings (4 finished before), 16 evaluations (16 finished before)" in (out / "ablate.log").read_text()


def test_a_error_takes_dt_max_among_the_cells_with_the_same_evaluation_settings(tmp_path):
    path = write_grid(tmp_path, GOOD.replace('"C", "DT", "PG"', '"C", "DT", "A_error"'))
    run_ablation(path, tmp_path / "out", backend=CellBackend(), progress=False)
    cells = pd.read_parquet(tmp_path / "out" / "cells.parquet")
    for _, g in cells.groupby(["hv_level", "n_avs"]):
        dt_max = g["distance_travelled_av"].max()
        want = 2 / 3 * 100 * g["crash_rate"] + 1 / 3 * 100 * (1 - g["distance_travelled_av"] / dt_max)
        np.testing.assert_allclose(g["A_error"], want)
        assert g["A_error"].min() == pytest.approx(2 / 3 * 100 * g["crash_rate"].min())  # the best network: DT = DT_max
    assert list((tmp_path / "out" / "figures").glob("*A_error*.png"))


def test_interrupted_ablation_resumes_where_it_stopped(tmp_path):
    class Dies(CellBackend):
        def evaluate(self, spec, run_dir, log):
            if len([c for c in self.calls if c[0] == "evaluate"]) >= 3:
                raise RuntimeError("killed")
            return super().evaluate(spec, run_dir, log)

    path = write_grid(tmp_path, GOOD)
    out = tmp_path / "out"
    first = Dies()
    res = run_ablation(path, out, backend=first, progress=False, workers=1)
    done_evals = len(list((out / "evals").glob("*.json")))
    assert res["failures"] and 3 <= done_evals < 16
    second = CellBackend()
    res = run_ablation(path, out, backend=second, progress=False)
    assert res["failures"] == [] and res["evaluated"] == 16 - done_evals
    assert not {k for kind, k in second.calls if kind == "train"}  # every training had finished


def test_a_metric_the_results_lack_is_named_on_the_page(tmp_path):
    path = write_grid(tmp_path, GOOD.replace('"C", "DT", "PG"', '"C", "lane_changes"'))
    out = tmp_path / "out"
    run_ablation(path, out, backend=CellBackend(), progress=False)
    md = (out / "report.md").read_text()
    assert "metric 'lane_changes' (lane_changes_per_vehicle_minute): the evaluation results have no such column" in md
    assert not list((out / "figures").glob("*lane_changes*"))


def test_result_tables_store_checkpoints_relative_to_a_copied_results_folder(tmp_path):
    """Issue 11: a results folder copied elsewhere still finds its runs (old: absolute paths)."""
    t = TrainSpec.make("smoke", {"episodes": 2, "scenario": "merge", "behavior": "aggressive"})
    evals = [EvalSpec.make("s", f"c{i}", t, "merge", b, 10) for i, b in enumerate(["aggressive", "moderate"])]
    old = tmp_path / "machine-a" / "out"
    runner = Runner(old, "smoke", backend=CellBackend(), progress=False)
    runner.run([t], evals)
    runner.write_results("s", runner.results(evals))
    stored = pd.read_csv(old / "results" / "s.csv")["checkpoint"]
    assert set(stored) == {f"runs/{t.key}"}
    new = tmp_path / "machine-b" / "copy"
    shutil.copytree(old, new)
    shutil.rmtree(tmp_path / "machine-a")
    for suffix in (".csv", ".parquet"):
        df = read_results(new / "results" / f"s{suffix}")
        assert all((Path(p) / "config.json").exists() for p in df["checkpoint"])
    # the ablation's table too
    path = write_grid(tmp_path, GOOD)
    run_ablation(path, tmp_path / "abl", backend=CellBackend(), progress=False)
    shutil.move(tmp_path / "abl", tmp_path / "abl-moved")
    df = read_results(tmp_path / "abl-moved" / "results.parquet", tmp_path / "abl-moved")
    assert all(
        not Path(p).is_absolute() for p in pd.read_parquet(tmp_path / "abl-moved" / "results.parquet")["checkpoint"]
    )
    assert all((Path(p) / "config.json").exists() for p in df["checkpoint"])


def test_read_results_resolves_the_folder_paths_and_keeps_a_presets_name(tmp_path):
    (tmp_path / "presets").mkdir()
    (tmp_path / "presets" / "p.json").write_text("{}")
    df = pd.DataFrame({"checkpoint": ["runs/a", "runs/b"], "presets": ["presets/p.json", "authors"]})
    (tmp_path / "results").mkdir()
    df.to_csv(tmp_path / "results" / "s.csv", index=False)
    back = read_results(tmp_path / "results" / "s.csv")
    assert list(back["checkpoint"]) == [str(tmp_path / "runs" / "a"), str(tmp_path / "runs" / "b")]
    assert list(back["presets"]) == [str(tmp_path / "presets" / "p.json"), "authors"]


def test_a_results_folder_names_its_runs_by_their_place_and_its_jobs_replay_after_a_move(tmp_path):
    """The job files (``runs/KEY/job.json``, ``evals/KEY.job.json``) and the evaluation records
    (``evals/KEY.json``) name what is inside the results folder (runs, a presets file written
    there) relative to it, not by a path of the machine that ran it: the folder moves or is
    committed whole, and a job replays there. A job's presets name (``authors``) stays a name."""
    from socialdrive.traffic import presets

    tiny = {"n_avs": 2, "n_hvs": 4, "duration": 4, "prefill_episodes": 1, "batch_size": 8, "buffer_size": 300}
    t = TrainSpec.make("smoke", {"episodes": 2, "scenario": "merge", "behavior": "aggressive", **tiny})
    old = tmp_path / "machine-a" / "out"
    runner = Runner(old, "smoke", backend=InProcessCLI(), progress=False)
    table = presets.save(presets.paper(), old / "presets" / "paper_copy.json")  # as the sensitivity study's
    e = EvalSpec.make("s", "c", t, "merge", "aggressive", 3, presets=str(table))
    report = runner.run([t], [e])
    assert report.failures == []
    records = [old / "runs" / t.key / "job.json", old / "evals" / f"{e.key}.job.json", old / "evals" / f"{e.key}.json"]
    for path in records:
        assert str(tmp_path) not in path.read_text(), path.name
    doc = json.loads(records[2].read_text())
    recorded = doc["result"]
    assert (recorded["checkpoint"], doc["presets"]) == (f"runs/{t.key}", "presets/paper_copy.json")
    job = json.loads(records[1].read_text())
    assert (job["run_dir"], job["presets"], job["results_folder"]) == (f"runs/{t.key}", doc["presets"], "..")
    assert set(job["in_results_folder"]) == {"run_dir", "result_path", "episodes_out", "presets"}
    assert json.loads(records[0].read_text())["results_folder"] == "../.."
    # a job's presets may also be a name: it stays one
    named = dataclasses.replace(read_job(records[1]), presets="authors")
    write_job(named, old / "evals" / "named.job.json", old)
    assert json.loads((old / "evals" / "named.job.json").read_text())["presets"] == "authors"
    assert read_job(old / "evals" / "named.job.json") == named
    new = tmp_path / "machine-b" / "copy"
    shutil.copytree(old, new)
    shutil.rmtree(tmp_path / "machine-a")
    moved = read_job(new / records[1].relative_to(old))
    assert Path(moved.run_dir) == (new / "runs" / t.key).resolve()
    assert Path(moved.presets) == (new / "presets" / "paper_copy.json").resolve()
    result = run_job(moved, log=lambda m: None)  # the same episodes of the same network: the same numbers
    assert (new / "evals" / f"{records[2].stem}.result.json").exists()
    for m in ("episodes", "crash_rate", "mission_failure_rate", "distance_travelled_av"):
        assert result[m] == recorded[m], m


@pytest.mark.parametrize("example", sorted(p.name for p in EXAMPLES.glob("*.toml")))
def test_example_grids_run_at_smoke_scale_with_the_real_commands(tmp_path, example, monkeypatch):
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)
    out = tmp_path / "out"
    grid = load_grid(EXAMPLES / example, "smoke")
    res = run_ablation(EXAMPLES / example, out, profile="smoke", backend=InProcessCLI(), progress=False, workers=1)
    assert res["failures"] == [] and res["cells"] == len(grid.points())
    cells = pd.read_parquet(out / "cells.parquet")
    assert ((cells["crash_rate"] >= 0) & (cells["crash_rate"] <= 1)).all()
    assert (cells["episodes"] == grid.episodes * len(grid.train_seeds)).all()
    assert (cells["distance_travelled_av"] > 0).all()
    page = (out / "index.html").read_text()
    assert page.count("<img") >= 2 and "every cell" in page
    for m in grid.metrics:
        if m in METRICS and METRICS[m].column in pd.read_parquet(out / "results.parquet"):
            assert list((out / "figures").glob(f"*{METRICS[m].column}*.png")), m


@pytest.mark.slow
def test_kill_9_in_the_middle_then_rerun_redoes_nothing_that_finished(tmp_path):
    """The real command in a subprocess, killed with SIGKILL once a cell has finished."""
    out = tmp_path / "out"
    cmd = [
        *SOCIALDRIVE,
        "ablate",
        str(EXAMPLES / "theta_exit.toml"),
        "--out",
        str(out),
        "--profile",
        "smoke",
        "--workers",
        "1",
        "--no-progress",
    ]
    env = checkout_env()
    proc = start_quiet(cmd, cwd=REPO_ROOT, env=env)

    def finished_cells() -> int:
        # evals/KEY.json is a finished cell; KEY.job.json (the worker's job spec, written when the
        # cell starts) and KEY.result.json (its result on the way back) are not
        return sum(1 for p in (out / "evals").glob("*.json") if not p.name.endswith((".job.json", ".result.json")))

    wait_until(lambda: (out / "evals").is_dir() and finished_cells(), time.monotonic() + 300, 0.5)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    finished = finished_cells()
    assert 1 <= finished < 3
    assert subprocess.run(cmd, cwd=REPO_ROOT, env=env, timeout=600).returncode == 0
    log = (out / "ablate.log").read_text().splitlines()
    assert f"3 evaluations ({finished} finished before)" in log[-2]
    assert f"{3 - finished} evaluations" in log[-1]
