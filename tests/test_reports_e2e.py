"""reports end to end with the real commands (train / evaluate subprocesses): one study quickly,
the whole smoke suite (``socialdrive demo`` = ``report all --profile smoke``), which issue 7 asks
to pass in CI (about 2-3 minutes on 2 cores)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pandas as pd
import pytest

from socialdrive.cli import main
from socialdrive.reports.build import build_report
from socialdrive.reports.profiles import GRIDS_DIR, STUDIES

pytest.importorskip("socialdrive.marl.evaluate")


def test_one_cell_runs_train_and_evaluate_for_real_and_resumes(tmp_path):
    grids = tmp_path / "grids"
    shutil.copytree(GRIDS_DIR, grids)
    (grids / "profiles.toml").write_text(
        (grids / "profiles.toml").read_text().replace("eval_episodes = 4", "eval_episodes = 2", 1)
    )
    safety = (grids / "safety.toml").read_text().replace("safe_th = [0.0, 0.5]", "safe_th = [0.5]", 1)
    (grids / "safety.toml").write_text(safety)
    out = tmp_path / "out"
    res = build_report(["safety"], "smoke", out, workers=1, progress=False, grids_dir=grids)
    assert res["failures"] == [] and (res["trained"], res["evaluated"]) == (1, 1)
    df = pd.read_parquet(out / "results" / "safety.parquet")
    assert list(df["threshold"]) == [0.5] and list(df["episodes"]) == [2]
    assert 0 <= df["crash_rate"].iloc[0] <= 1 and df["distance_travelled_av"].iloc[0] > 0
    (run,) = list((out / "runs").iterdir())
    cfg = json.loads((run / "config.json").read_text())  # marl's run folder, trained as the grid says
    assert (cfg["episodes"], cfg["prefill_episodes"], cfg["safe_th"], cfg["mode"]) == (3, 1, 0.5, "AV_S")
    assert (out / "figures" / "safety.png").exists() and "safety.png" not in (out / "index.html").read_text()
    res = build_report(["safety"], "smoke", out, workers=1, progress=False, grids_dir=grids)
    assert (res["trained"], res["evaluated"], res["skipped"]) == (0, 0, 2)


def test_demo_runs_the_whole_smoke_suite(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--no-progress"]) == 0
    index = Path(capsys.readouterr().out.strip().splitlines()[-1])
    assert index == (out / "index.html").resolve() and index.exists()
    page = index.read_text()
    for study in STUDIES:
        assert f"id='{study}'" in page
    assert json.loads((out / "failures.json").read_text()) == []
    assert {h["name"] for h in json.loads((out / "hypotheses.json").read_text())} == {"H1", "H2", "H3"}
    # a second run resumes: nothing is trained or evaluated again
    assert main(["report", "all", "--profile", "smoke", "--out", str(out), "--no-progress"]) == 0
    t = json.loads((out / "timings.json").read_text())["invocations"][-1]
    assert (t["trained"], t["evaluated"]) == (0, 0)
