"""A shipped reference network, evaluated again, reproduces its cell of the shipped results.

The cell: the comparison study's "ours moderate", training seed 0 (merge, moderate HVs, safe_th
1.5, seed 10000, 500 episodes, fast backend; its episodes end in several ways: MF 55.6 %), found
through ``results/comparison.parquet``; its network is the folder the row's ``checkpoint`` names
under ``data/reference/standard/``. The reference was made with the command's batch of episodes;
here all 500 run in batches of 250 (episode k of the seed is the same episode whatever its slot).
Measured: about a minute of CPU (a 2-core machine)."""

from pathlib import Path

import pandas as pd
import pytest

from socialdrive.marl.evaluate import evaluate

REFERENCE = Path(__file__).resolve().parent.parent / "data" / "reference" / "standard"


def _cell(approach: str, behavior: str, train_seed: int = 0) -> pd.Series:
    df = pd.read_parquet(REFERENCE / "results" / "comparison.parquet")
    rows = df[(df["approach"] == approach) & (df["behavior"] == behavior) & (df["train_seed"] == train_seed)]
    assert len(rows) == 1, rows
    return rows.iloc[0]


def test_ours_moderate_reproduces_its_reference_cell():
    ref = _cell("ours", "moderate")
    assert (ref["scenario"], ref["backend"], int(ref["seed"]), int(ref["episodes"])) == ("merge", "fast", 10000, 500)
    assert 0.0 < ref["mission_failure_rate"] < 1.0  # a cell whose episodes differ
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
        num_envs=250,
    )
    assert out["episodes"] == 500 and out["backend"] == "fast" and out["safe_th"] == 1.5
    # rates are counts over 500 episodes: equal exactly
    assert out["crash_rate"] == ref["crash_rate"]
    assert out["mission_failure_rate"] == ref["mission_failure_rate"]
    assert out["mission_completed_rate"] == ref["mission_completed_rate"]
    # means over the episodes: equal to the last bits a different summation order could change
    for key in ("distance_travelled_av", "distance_travelled_all", "mean_speed_all", "mean_speed_hv"):
        assert out[key] == pytest.approx(ref[key], rel=1e-12, abs=0), key
