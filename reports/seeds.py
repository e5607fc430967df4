"""Training seeds in the studies: a cell is a distribution over networks, not one network.

A study's grid may give ``train_seeds`` (a list of distinct integers >= 0, per profile): every
training of its plan is then run once per seed (``with_seeds``; a pre-training chain gets the same
seed) and every evaluation once per network, labelled ``train_seed``. Before a study analyses its
results, ``pool_seeds`` folds a cell's networks into one row, so the study's tables read as before:

- a rate (C, MF, completed) is k / n over every episode of every network, with Wilson's 95 %
  interval (``_lo`` / ``_hi``: the episode-level interval, which treats episodes as independent);
- a mean (DT, speeds) is the mean of the networks' means (equal episodes per network);
- ``_seed_lo`` / ``_seed_hi``: the seed-level 95 % interval of the mean over networks (a bootstrap
  over networks, ``reports.stats.seed_level_ci``), zero-width with one network;
- ``networks``: how many networks the cell pools; ``networks_mf_below_half``: how many of them fail
  fewer than half of their missions (where a cell's networks split into policies that open the
  merge and policies that do not).

``seed_table`` is the per-cell table each study's section carries: both intervals side by side
and "k of N networks" where the networks split; with one network per cell it says so.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np
import pandas as pd

from socialdrive.traffic.metrics import DISTANCE_SPEED_METRICS

from .specs import TrainSpec
from .stats import k_of_n, seed_level_ci, wilson

#: Pooled as k / n with Wilson's interval.
RATES = ("crash_rate", "mission_failure_rate", "mission_completed_rate", "av_involved_crash_rate")
#: Pooled as the mean of the networks' means (the episode figures ``summarize`` averages, and the
#: prioritizer's interventions).
MEANS = (*DISTANCE_SPEED_METRICS, "interventions_per_episode")


def check_seeds(value, where: str) -> list[int] | None:
    """``train_seeds`` of a grid: None, or a list of distinct integers >= 0."""
    if value is None:
        return None
    if (
        not isinstance(value, list)
        or not value
        or len(set(value)) < len(value)
        or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in value)
    ):
        raise ValueError(f"{where}: train_seeds={value!r} is not accepted; accepted: a list of distinct integers >= 0")
    return list(value)


def seeded(spec: TrainSpec, seed: int) -> TrainSpec:
    """``spec`` trained with ``seed`` (its pre-training too); an existing run folder stays itself."""
    if spec.external:
        return spec
    init = None if spec.init_from is None else seeded(spec.init_from, seed)
    return TrainSpec.make(spec.profile, {**spec.settings, "seed": seed}, init_from=init)


def with_seeds(plan, seeds: Sequence[int] | None):
    """The plan with every training run per seed and every evaluation per network (``train_seed``
    label); ``seeds`` None: the plan as it is (the profile's one seed)."""
    if not seeds:
        return plan
    trainings = list(dict.fromkeys(seeded(t, s) for t in plan.trainings for s in seeds))
    evaluations = []
    for e in plan.evaluations:
        for s in seeds if not e.train.external else seeds[:1]:
            evaluations.append(
                dataclasses.replace(
                    e, train=seeded(e.train, s), labels=tuple(sorted({**dict(e.labels), "train_seed": s}.items()))
                )
            )
    return type(plan)(trainings=trainings, evaluations=evaluations)


def _seed_of(df: pd.DataFrame) -> pd.Series:
    return df["train_seed"] if "train_seed" in df else pd.Series(np.zeros(len(df), int), index=df.index)


def _columns(g: pd.DataFrame, cols):
    """``(col, values as floats)`` for each of ``cols`` that ``g`` has."""
    return ((col, g[col].to_numpy(float)) for col in cols if col in g)


def pool_seeds(df: pd.DataFrame) -> pd.DataFrame:
    """One row per (study, cell): the cell's networks pooled (module docstring)."""
    if df.empty:
        return df
    rows = []
    for _, g in df.groupby(["study", "cell"], sort=False):
        row = g.iloc[0].to_dict()
        n_i = g["episodes"].to_numpy(float)
        n = float(n_i.sum())
        row.update(episodes=int(n), networks=len(g))
        for col, v in _columns(g, RATES):
            ok = np.isfinite(v)
            if not ok.any():
                continue
            k = float(np.round(v[ok] * n_i[ok]).sum())
            lo, hi = wilson(int(k), int(n_i[ok].sum()))
            _, slo, shi = seed_level_ci(v[ok])
            row.update(
                {col: k / n_i[ok].sum(), f"{col}_lo": lo, f"{col}_hi": hi, f"{col}_seed_lo": slo, f"{col}_seed_hi": shi}
            )
            if col in ("crash_rate", "mission_failure_rate"):
                row[col.replace("_rate", "_count")] = int(k)
        for col, v in _columns(g, MEANS):
            if len(g) > 1 and np.isfinite(v).any():
                mean, slo, shi = seed_level_ci(v)
                row.update({col: mean, f"{col}_seed_lo": slo, f"{col}_seed_hi": shi})
                # the episode-level interval of the pooled mean: the networks' standard errors combined
                if f"{col}_lo" in g:
                    se = (g[f"{col}_hi"].to_numpy(float) - g[f"{col}_lo"].to_numpy(float)) / (2 * 1.96)
                    half = 1.96 * np.sqrt(np.nansum(se**2)) / np.isfinite(se).sum()
                    row.update({f"{col}_lo": mean - half, f"{col}_hi": mean + half})
            elif len(g) == 1 and np.isfinite(v).any():
                row.update({f"{col}_seed_lo": float(v[0]), f"{col}_seed_hi": float(v[0])})
        if "distinct_outcomes" in g:
            row["distinct_outcomes"] = int(g["distinct_outcomes"].max())
        mf = g["mission_failure_rate"].to_numpy(float) if "mission_failure_rate" in g else np.array([])
        row["networks_mf_below_half"] = int((mf < 0.5).sum())
        row["train_seeds"] = ",".join(str(int(s)) for s in sorted(_seed_of(g)))
        rows.append(row)
    return pd.DataFrame(rows)


def _ci(v, lo, hi, scale=100.0, digits=3) -> str:
    if v is None or not np.isfinite(v):
        return "–"
    return f"{scale * v:.{digits}g} [{scale * lo:.{digits}g}, {scale * hi:.{digits}g}]"


def seed_table(pooled: pd.DataFrame) -> pd.DataFrame:
    """Per cell: networks (training seeds), C % and MF % with the episode-level and the seed-level
    95 % intervals, DT with its seed-level interval, distinct outcomes, and "k of N networks" whose
    MF is below 50 %."""
    rows = []
    for _, r in pooled.iterrows():
        row = {"cell": r["cell"], "networks": f"{int(r.get('networks', 1))} (seeds {r.get('train_seeds', '')})"}
        for col, label in (("crash_rate", "C %"), ("mission_failure_rate", "MF %")):
            if col in r and np.isfinite(r[col]):
                row[f"{label} episode-level"] = _ci(r[col], r[f"{col}_lo"], r[f"{col}_hi"])
                row[f"{label} seed-level"] = _ci(
                    r[col], r.get(f"{col}_seed_lo", np.nan), r.get(f"{col}_seed_hi", np.nan)
                )
        if "distance_travelled_av" in r:
            row["DT m seed-level"] = _ci(
                r["distance_travelled_av"],
                r.get("distance_travelled_av_seed_lo", np.nan),
                r.get("distance_travelled_av_seed_hi", np.nan),
                scale=1.0,
                digits=4,
            )
        if "distinct_outcomes" in r and pd.notna(r["distinct_outcomes"]):
            row["distinct outcomes (max over networks)"] = int(r["distinct_outcomes"])
        n = int(r.get("networks", 1))
        k = int(r.get("networks_mf_below_half", 0))
        row["split"] = k_of_n([True] * k + [False] * (n - k), "fail < 50 % of missions") if 0 < k < n else ""
        rows.append(row)
    return pd.DataFrame(rows).set_index("cell")


def seed_note(pooled: pd.DataFrame) -> list[str]:
    """What the intervals mean for this study's cells (one network per cell, or several)."""
    if pooled.empty or "networks" not in pooled:
        return []
    n = pooled["networks"].astype(int)
    if (n <= 1).all():
        notes = [
            "One training seed per cell: every interval is over the evaluation episodes of one network, so it "
            "says nothing about the spread between training runs (the seed-level intervals have zero width)."
        ]
    else:
        notes = [
            f"Cells pool {n.min()}-{n.max()} networks (training seeds); the per-network table gives the "
            "episode-level interval (Wilson over every episode, as if independent) beside the seed-level one "
            "(a bootstrap over networks)."
        ]
    flat = pooled[(pooled.get("distinct_outcomes", pd.Series(0, index=pooled.index)) == 1)]
    if len(flat):
        notes.append(
            f"{len(flat)} cell(s) with a single distinct outcome (every evaluation episode of every network "
            f"ended alike: same crash flag, MF and AV distance to 0.1 m), so their intervals have zero "
            f"width: {', '.join(flat['cell'])}."
        )
    # Several outcomes, yet no spread between networks: every network scored the same episodes alike.
    lo, hi = (
        pooled.get(f"distance_travelled_av_seed_{e}", pd.Series(np.nan, index=pooled.index)) for e in ("lo", "hi")
    )
    same = pooled[(n > 1) & (pooled.get("distinct_outcomes", pd.Series(1, index=pooled.index)) > 1) & (lo == hi)]
    if len(same):
        notes.append(
            f"{len(same)} cell(s) whose seed-level DT interval has zero width although their episodes differ: "
            "every network gave the same mean AV distance on the same evaluation episodes (the networks act "
            f"alike; the episodes differ in the HVs' and the merger's outcome): {', '.join(same['cell'])}."
        )
    return notes


def episode_files(df: pd.DataFrame, out_dir) -> dict[str, list]:
    """cell -> the per-episode tables (``evals/KEY.parquet``) of its networks that exist."""
    from pathlib import Path

    files: dict[str, list] = {}
    for _, r in df.iterrows():
        path = Path(out_dir) / "evals" / f"{r['eval_key']}.parquet"
        if path.is_file():
            files.setdefault(r["cell"], []).append(path)
    return files
