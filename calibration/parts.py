"""The rows a sweep has finished: ``OUT/parts/part-*.parquet``, one file per finished chunk.

Read by the sweep (what is left to run) and by the fit (the finished table); a module of its own
so that neither imports the other in a circle.
"""

from __future__ import annotations

import os
from pathlib import Path


def read_rows(out_dir: str | os.PathLike):
    """All finished rows of a sweep directory (parts), sorted by (role, sample, seed), deduplicated."""
    import pandas as pd

    parts = sorted((Path(out_dir) / "parts").glob("part-*.parquet"))
    if not parts:
        return pd.DataFrame()
    df = pd.concat([pd.read_parquet(p) for p in parts], ignore_index=True)
    df = df.drop_duplicates(subset=["sample", "seed"], keep="first")
    return df.sort_values(["sample", "seed"], key=_anchor_last).reset_index(drop=True)


def _anchor_last(col):
    # Sweep samples 0..n-1 first, then the anchors -1, -2, -3.
    if col.name == "sample":
        return col.where(col >= 0, 10**9 - col)
    return col
