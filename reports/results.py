"""Tidy results tables: the flat row of one evaluation, and tables written atomically with the
paths inside the results folder relative to it (so a copied folder still finds its runs)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping

import pandas as pd

from socialdrive.traffic.atomic import atomic_parquet, atomic_write

#: metrics of ``socialdrive evaluate --json``; each also comes with ``_ci`` = [low, high]
METRICS = ("crash_rate", "mission_failure_rate", "distance_travelled_av", "distance_travelled_all")
#: columns of a results table that hold paths; stored relative to the results folder when inside it
PATH_COLUMNS = ("checkpoint", "presets")


def write_table(df: pd.DataFrame, stem: Path) -> tuple[Path, Path]:
    """Write ``stem.parquet`` and ``stem.csv`` atomically."""
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    out = []
    for suffix in (".parquet", ".csv"):
        path = stem.with_suffix(suffix)
        if suffix == ".parquet":
            atomic_parquet(df, path)
        else:
            atomic_write(path, lambda tmp: df.to_csv(tmp, index=False))
        out.append(path)
    return out[0], out[1]


def flatten_result(result: Mapping[str, Any]) -> dict[str, Any]:
    """``evaluate --json`` object -> flat columns: metric, metric_lo, metric_hi, plus counts."""
    row: dict[str, Any] = {"episodes": int(result.get("episodes", 0))}
    for m in METRICS:
        row[m] = float(result[m]) if result.get(m) is not None else float("nan")
        ci = result.get(f"{m}_ci") or [float("nan"), float("nan")]
        row[f"{m}_lo"], row[f"{m}_hi"] = float(ci[0]), float(ci[1])
    for m in ("crash_rate", "mission_failure_rate"):
        row[m.replace("_rate", "_count")] = int(round(row[m] * row["episodes"])) if row["episodes"] else 0
    for k, v in result.items():  # keep any further scalar the evaluator reports (e.g. interventions)
        if k not in row and not k.endswith("_ci") and isinstance(v, (int, float, str, bool)) and k not in METRICS:
            row[k] = v
            ci = result.get(f"{k}_ci")  # ... and its interval, as metric_lo / metric_hi
            if isinstance(ci, (list, tuple)) and len(ci) == 2 and not isinstance(v, (str, bool)):
                row[f"{k}_lo"], row[f"{k}_hi"] = (float("nan") if c is None else float(c) for c in ci)
    return row


def folder_relative(path: Any, folder: str | os.PathLike) -> Any:
    """``path`` relative to ``folder`` (POSIX separators) when it is an absolute path inside it;
    anything else as it is (a path outside, a relative one, None).

    >>> folder_relative("/data/out/runs/abc", "/data/out"), folder_relative("/elsewhere/x", "/data/out")
    ('runs/abc', '/elsewhere/x')
    """
    if not isinstance(path, str) or not path or not Path(path).is_absolute():
        return path
    try:
        return Path(path).resolve().relative_to(Path(folder).resolve()).as_posix()
    except ValueError:
        return path


def relative_paths(df: pd.DataFrame, folder: str | os.PathLike) -> pd.DataFrame:
    """``df`` with the paths of ``PATH_COLUMNS`` that lie inside ``folder`` made relative to it
    (``folder_relative``), so a results folder copied elsewhere still finds its runs; paths outside
    it (a shipped checkpoint, a presets file of the repository) are kept as they are."""
    out = df.copy()
    for col in PATH_COLUMNS:
        if col in out:
            out[col] = out[col].map(lambda v: folder_relative(v, folder))
    return out


def read_results(path: str | os.PathLike, folder: str | os.PathLike | None = None) -> pd.DataFrame:
    """A results table (``.parquet`` or ``.csv``) with its relative paths resolved against the
    results folder ``folder`` (default: the table's folder's parent, ``OUT`` of ``OUT/results/X``);
    a ``presets`` value that is no file there stays as it is (a name: paper, authors)."""
    path = Path(path)
    df = pd.read_parquet(path) if path.suffix == ".parquet" else pd.read_csv(path)
    root = Path(folder) if folder is not None else path.resolve().parent.parent

    def resolve(v, col):
        if not isinstance(v, str) or not v or Path(v).is_absolute():
            return v
        return str(root / v) if col != "presets" or (root / v).is_file() else v

    for col in PATH_COLUMNS:
        if col in df:
            df[col] = df[col].map(lambda v, col=col: resolve(v, col))
    return df
