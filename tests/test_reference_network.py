"""A shipped reference network, evaluated again, reproduces its cell of the shipped results.

The cell: the comparison study's "ours aggressive" (merge, aggressive HVs, safe_th 1.5, seed 10000,
100 episodes, fast backend), found through ``results/comparison.parquet``; its network is the
folder the row's ``checkpoint`` names under ``data/reference/standard/``. The reference was made
with the command's 8 episodes stepped together; here all 100 run in one batch (episode k of the
seed is the same episode whatever its slot). Measured: about 13 s of CPU (a 2-core machine)."""

from pathlib import Path

import pandas as pd
import pytest

from socialdrive.marl.evaluate import evaluate

REFERENCE = Path(__file__).resolve().parent.parent / "data" / "reference" / "standard"


def _cell(approach: str, behavior: str) -> pd.Series:
    df = pd.read_parquet(REFERENCE / "results" / "comparison.parquet")
    rows = df[(df["approach"] == approach) & (df["behavior"] == behavior)]
    assert len(rows) == 1, rows
    return rows.iloc[0]


def test_ours_aggressive_reproduces_its_reference_cell():
    ref = _cell("ours", "aggressive")
    assert (ref["scenario"], ref["backend"], int(ref["seed"]), int(ref["episodes"])) == ("merge", "fast", 10000, 100)
    run = REFERENCE / ref["checkpoint"]
    assert (run / "model.pt").is_file() and (run / "config.json").is_file()
    out = evaluate(
        run,
        scenario=ref["scenario"],
        behavior=ref["behavior"],
        episodes=int(ref["episodes"]),
        safe_th=float(ref["safe_th"]),
        backend="fast",
        seed=int(ref["seed"]),
        num_envs=100,
    )
    assert out["episodes"] == 100 and out["backend"] == "fast" and out["safe_th"] == 1.5
    # rates are counts over 100 episodes: equal exactly
    assert out["crash_rate"] == ref["crash_rate"]
    assert out["mission_failure_rate"] == ref["mission_failure_rate"]
    assert out["mission_completed_rate"] == ref["mission_completed_rate"]
    # means over the episodes: equal to the last bits a different summation order could change
    for key in ("distance_travelled_av", "distance_travelled_all", "mean_speed_all", "mean_speed_hv"):
        assert out[key] == pytest.approx(ref[key], rel=1e-12, abs=0), key
