"""The shipped reference networks (``data/reference/PROFILE/runs/KEY``) found by their study cell:
``reference_networks`` is a readable index of the hash-named folders, ``reference_network``
returns one with its config, its reference row and an ``evaluate()`` that reruns the cell.
Exported by ``socialdrive`` (``socialdrive.api``); see docs/api.md.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

#: The shipped reference results of a checkout: data/reference/PROFILE (results/, runs/KEY/).
REFERENCE_DIR = Path(__file__).resolve().parent.parent / "data" / "reference"


# -- the shipped reference networks -----------------------------------------------------------


def _reference_root(profile: str, root: str | Path | None) -> Path:
    base = Path(root) if root is not None else REFERENCE_DIR
    if not base.is_dir():
        raise ValueError(
            f"no shipped reference at {str(base)!r} (it lives in a checkout's data/reference, "
            "not in the wheel); pass root=<checkout>/data/reference"
        )
    profiles = sorted(p.name for p in base.iterdir() if (p / "results").is_dir())
    if profile not in profiles:
        raise ValueError(f"unknown reference profile {profile!r}; accepted: {', '.join(profiles)}")
    return base / profile


def _results(ref: Path):
    import pandas as pd

    frames = [pd.read_parquet(p) for p in sorted((ref / "results").glob("*.parquet"))]
    if not frames:  # a reference written without pyarrow has the CSVs only
        frames = [pd.read_csv(p) for p in sorted((ref / "results").glob("*.csv"))]
    return pd.concat(frames, ignore_index=True, sort=False)


#: the study whose cell names a network best, first (``reference_networks``' ``label``)
_LABEL_ORDER = ("comparison", "safety", "coordination", "transfer", "sensitivity", "adaptation")


def reference_networks(profile: str = "standard", root: str | Path | None = None):
    """A readable index of the shipped networks (``data/reference/PROFILE/runs/KEY``): a pandas
    DataFrame, one row per network: ``key`` (the folder), ``label`` (its most telling cell, e.g.
    ``comparison: ours aggressive``), ``scenario`` and ``behavior`` (the HVs it trained with),
    ``n_avs``, ``safe_th`` [s], ``episodes`` (of training), ``cells`` (every ``study: cell`` of
    the results it was evaluated in; ``reference_network`` takes one) and ``path``.

    >>> idx = reference_networks().set_index("key")
    >>> idx.loc[reference_network("comparison", "ours aggressive").key, "label"]
    'comparison: ours aggressive'
    """
    import pandas as pd

    ref = _reference_root(profile, root)
    df = _results(ref)
    rank = {s: i for i, s in enumerate(_LABEL_ORDER)}
    cells_of: dict[str, list[str]] = {}
    for s, c, ckpt in zip(df["study"], df["cell"], df["checkpoint"]):
        cells_of.setdefault(Path(ckpt).name, []).append(f"{s}: {c}")
    starts: dict[str, list[str]] = {k: [] for k in df["init_from"].dropna().unique()} if "init_from" in df else {}
    for s, c, k in zip(df["study"], df["cell"], df.get("init_from", ())):
        if isinstance(k, str):
            starts[k].append(f"{s}: {c}")
    rows = []
    for run in sorted(p for p in (ref / "runs").iterdir() if (p / "config.json").is_file()):
        key = run.name
        cfg = json.loads((run / "config.json").read_text())
        cells = cells_of.get(key, [])
        if cells:
            label = min(cells, key=lambda c: rank.get(c.split(":")[0], len(rank)))
        elif key in starts:  # trained only to start another (transfer learning)
            label = f"start of {', '.join(starts[key])}"
        else:
            label = f"in no results table ({cfg.get('scenario')}, {cfg.get('behavior')})"
        rows.append(
            {
                "key": key,
                "label": label,
                "scenario": cfg.get("scenario"),
                "behavior": cfg.get("behavior"),
                "n_avs": cfg.get("n_avs"),
                "safe_th": cfg.get("safe_th"),
                "episodes": cfg.get("episodes"),
                "cells": cells,
                "path": str(run),
            }
        )
    return pd.DataFrame(rows)


#: ``marl.evaluate.evaluate``'s own arguments; any other setting is a scenario option.
_EVALUATE_ARGUMENTS = (
    "scenario",
    "behavior",
    "episodes",
    "safe_th",
    "backend",
    "seed",
    "num_envs",
    "presets",
    "n_avs",
    "n_hvs",
    "layout",
    "device",
)


@dataclass(frozen=True)
class ReferenceNetwork:
    """A shipped network and one cell of the reference results it produced.

    ``path``: its run folder (config.json, model.pt); ``config``: its training config;
    ``reference``: the results row (``crash_rate``, ``mission_failure_rate``,
    ``distance_travelled_av`` [m] ... and their ``_lo`` / ``_hi``); ``settings``: the
    ``evaluate`` arguments that produced the row. ``evaluate()`` runs them again."""

    study: str
    cell: str
    key: str
    path: Path
    config: dict[str, Any] = field(repr=False)
    reference: dict[str, Any] = field(repr=False)
    settings: dict[str, Any] = field(repr=False)

    def evaluate(self, **changes) -> dict[str, Any]:
        """``evaluate`` of this network with the cell's settings (``changes`` on top, e.g.
        ``episodes=10``). All the cell's episodes run in one batch: episode k of the seed is the
        same whatever its slot, so the numbers are the reference's."""
        settings = {**self.settings, **changes}
        settings.setdefault("num_envs", min(int(settings["episodes"]), 100))
        from socialdrive.marl.evaluate import evaluate

        named = {k: settings.pop(k) for k in list(settings) if k in _EVALUATE_ARGUMENTS}
        return evaluate(self.path, **named, scenario_changes=settings)  # the rest: scenario options


def reference_network(
    study: str, cell: str, train_seed: int = 0, profile: str = "standard", root: str | Path | None = None
) -> ReferenceNetwork:
    """The shipped network of a study cell (``study``: comparison | safety | coordination |
    adaptation | sensitivity | transfer; ``cell`` as in ``results/STUDY.csv``, e.g.
    ``"ours aggressive"``, ``"safe_th=1.5"``, ``"T1"``) and training seed (a cell trained with
    several seeds has one network per seed; 0 is the profile's own seed). A name or seed not found
    is a ``ValueError`` listing the accepted ones.

    >>> net = reference_network("comparison", "ours aggressive", train_seed=1)
    >>> net.config["scenario"], net.config["seed"], net.settings["seed"], net.settings["episodes"]
    ('merge', 1, 10000, 500)
    """
    import pandas as pd

    ref = _reference_root(profile, root)
    df = _results(ref)
    studies = sorted(df["study"].unique())
    if study not in studies:
        raise ValueError(f"unknown study {study!r}; accepted: {', '.join(studies)}")
    rows = df[(df["study"] == study) & (df["cell"] == cell)]
    if rows.empty:
        cells = list(dict.fromkeys(df.loc[df["study"] == study, "cell"]))
        raise ValueError(f"unknown {study} cell {cell!r}; accepted: {', '.join(cells)}")
    # results written before training seeds were a grid axis have no column: one network, seed 0
    seeds = rows["train_seed"].fillna(0).astype(int) if "train_seed" in rows else pd.Series(0, index=rows.index)
    if train_seed not in set(seeds):
        accepted = ", ".join(str(k) for k in sorted(set(seeds)))
        raise ValueError(f"{study} cell {cell!r} has no network of train_seed={train_seed!r}; accepted: {accepted}")
    rows = rows[seeds == train_seed]
    row = {k: _plain(v) for k, v in rows.iloc[0].to_dict().items()}
    path = ref / row["checkpoint"]
    config = json.loads((path / "config.json").read_text())
    settings = {
        "scenario": row["scenario"],
        "behavior": row["behavior"],
        "episodes": int(row["episodes"]),
        "seed": int(row["seed"]),
        "safe_th": float(row["safe_th"]),
        "backend": row["backend"],
    }
    if row.get("presets"):  # a study's own presets file (sensitivity levels), shipped beside the runs
        settings["presets"] = str(ref / row["presets"])
    if row.get("n_avs") is not None:  # a study that tests with another number of AVs
        settings["n_avs"] = int(row["n_avs"])
    return ReferenceNetwork(
        study=study, cell=cell, key=path.name, path=path, config=config, reference=row, settings=settings
    )


def _plain(v):
    """A results value as a plain Python value (NaN and missing as None)."""
    if hasattr(v, "item"):
        v = v.item()
    return None if isinstance(v, float) and math.isnan(v) else v
