"""Figures of the report: matplotlib (Agg) functions on plain tables, each writing one PNG.

- ``heatmap``: a matrix on a logarithmic colour scale (the paper's adaptation matrices), values
  written in the cells; zeros and negatives are drawn at the scale's floor.
- ``curves``: y against x per group, with the 95 % interval as a band.
- ``bars``: grouped bars with 95 % error bars.
- ``trajectories``: vehicles' paths with circles whose size is the speed (paper's qualitative plots).
- ``learning_curves``: training metric against episode, a trailing mean and a band of +- one
  standard deviation over the window.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.colors import LogNorm  # noqa: E402

from socialdrive.traffic.atomic import atomic_write  # noqa: E402

DPI = 110
KIND_COLOURS = {"AV": "#2ca02c", "HV": "#1f77b4", "M": "#d62728"}


def save_figure(fig, path: str | os.PathLike, dpi: int = DPI, tight: bool = True) -> Path:
    """Write ``fig`` to ``path`` atomically (format from the suffix) and close it; ``tight``: crop
    to the drawn area."""
    try:
        return atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=dpi, **({"bbox_inches": "tight"} if tight else {})))
    finally:
        plt.close(fig)


def error_extents(values: np.ndarray, lo, hi) -> np.ndarray:
    """The (2, n) lengths of 95 % error bars below and above ``values`` from the interval's ends
    ``lo``, ``hi``: never negative (an end on the wrong side draws no bar), 0 where unknown."""
    below = np.clip(values - np.asarray(lo, dtype=float), 0, None)
    above = np.clip(np.asarray(hi, dtype=float) - values, 0, None)
    return np.nan_to_num(np.vstack([below, above]))


def heatmap(
    matrix: pd.DataFrame,
    path,
    title: str,
    cbar_label: str,
    log: bool = True,
    fmt: str = "{:.3g}",
    floor: float | None = None,
) -> Path:
    """Matrix (rows x columns) on a log colour scale. ``floor`` (default: a tenth of the smallest
    positive value, or 0.1) is where zeros are drawn, so a 0 % cell is the darkest, not blank."""
    values = matrix.to_numpy(dtype=float)
    finite = values[np.isfinite(values)]
    positive = finite[finite > 0]
    if floor is None:
        floor = float(positive.min()) / 10.0 if positive.size else 0.1
    fig, ax = plt.subplots(figsize=(1.1 * values.shape[1] + 3.0, 0.7 * values.shape[0] + 2.0))
    if log:
        shown = np.where(np.isfinite(values), np.maximum(values, floor), np.nan)
        vmax = max(float(np.nanmax(shown)) if np.isfinite(shown).any() else 1.0, floor * 10)
        norm = LogNorm(vmin=floor, vmax=vmax)
    else:
        shown, norm = values, None
    im = ax.imshow(np.ma.masked_invalid(shown), cmap="viridis_r", norm=norm, aspect="auto")
    ax.set_xticks(range(values.shape[1]), [str(c) for c in matrix.columns], rotation=40, ha="right")
    ax.set_yticks(range(values.shape[0]), [str(r) for r in matrix.index])
    ax.set_xlabel(matrix.columns.name or "test")
    ax.set_ylabel(matrix.index.name or "train")
    for i in range(values.shape[0]):
        for j in range(values.shape[1]):
            if np.isfinite(values[i, j]):
                ax.text(
                    j,
                    i,
                    fmt.format(values[i, j]),
                    ha="center",
                    va="center",
                    fontsize=8,
                    color="white" if norm is not None and shown[i, j] > np.sqrt(norm.vmin * norm.vmax) else "black",
                )
    fig.colorbar(im, ax=ax, label=cbar_label + (" (log scale)" if log else ""))
    ax.set_title(title)
    return save_figure(fig, path)


def curves(
    df: pd.DataFrame,
    x: str,
    y: str,
    path,
    title: str,
    xlabel: str,
    ylabel: str,
    group: str | None = None,
    lo: str | None = None,
    hi: str | None = None,
    hline: float | None = 0.0,
) -> Path:
    """y(x) per ``group`` with the [lo, hi] interval as a band."""
    fig, ax = plt.subplots(figsize=(6.0, 4.0))
    groups = [(None, df)] if group is None else list(df.groupby(group, sort=True))
    for gval, g in groups:
        g = g.sort_values(x)
        label = None if gval is None else f"{group} = {gval}"
        (line,) = ax.plot(g[x], g[y], marker="o", label=label)
        if lo and hi:
            ax.fill_between(
                g[x].to_numpy(float),
                g[lo].to_numpy(float),
                g[hi].to_numpy(float),
                color=line.get_color(),
                alpha=0.2,
                linewidth=0,
            )
    if hline is not None:
        ax.axhline(hline, color="grey", linewidth=0.8, linestyle=":")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    if group is not None:
        ax.legend()
    ax.grid(alpha=0.3)
    return save_figure(fig, path)


def bars(
    df: pd.DataFrame,
    category: str,
    group: str,
    y: str,
    path,
    title: str,
    ylabel: str,
    lo: str | None = None,
    hi: str | None = None,
    categories: Sequence | None = None,
) -> Path:
    """Grouped bars: one cluster per ``category``, one bar per ``group``, 95 % error bars."""
    cats = list(categories) if categories is not None else list(dict.fromkeys(df[category]))
    grps = list(dict.fromkeys(df[group]))
    width = 0.8 / max(len(grps), 1)
    fig, ax = plt.subplots(figsize=(max(5.0, 1.4 * len(cats) * max(1, len(grps)) / 2 + 3), 4.0))
    for k, gval in enumerate(grps):
        g = df[df[group] == gval].set_index(category).reindex(cats)
        xs = np.arange(len(cats)) + (k - (len(grps) - 1) / 2) * width
        vals = g[y].to_numpy(float)
        err = error_extents(vals, g[lo], g[hi]) if lo and hi else None
        ax.bar(xs, np.nan_to_num(vals), width=width, yerr=err, capsize=3, label=str(gval))
    ax.set_xticks(range(len(cats)), [str(c) for c in cats])
    ax.set_xlabel(category)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    return save_figure(fig, path)


def map2d(pivot: pd.DataFrame, path, title: str, cbar_label: str, fmt: str = "{:.2g}") -> Path:
    """A 2-D map on a linear, diverging colour scale centred on 0 (gains can be negative)."""
    values = pivot.to_numpy(dtype=float)
    vmax = float(np.nanmax(np.abs(values))) if np.isfinite(values).any() else 1.0
    vmax = vmax or 1.0
    fig, ax = plt.subplots(figsize=(1.0 * values.shape[1] + 3.0, 0.8 * values.shape[0] + 2.0))
    im = ax.imshow(np.ma.masked_invalid(values), cmap="RdBu", vmin=-vmax, vmax=vmax, origin="lower", aspect="auto")
    ax.set_xticks(range(values.shape[1]), [f"{c:g}" for c in pivot.columns])
    ax.set_yticks(range(values.shape[0]), [f"{r:g}" for r in pivot.index])
    ax.set_xlabel(f"{pivot.columns.name} aggressiveness (0 conservative, 1 aggressive)")
    ax.set_ylabel(f"{pivot.index.name} aggressiveness")
    for i in range(values.shape[0]):
        for j in range(values.shape[1]):
            if np.isfinite(values[i, j]):
                ax.text(j, i, fmt.format(values[i, j]), ha="center", va="center", fontsize=8)
    fig.colorbar(im, ax=ax, label=cbar_label)
    ax.set_title(title)
    return save_figure(fig, path)


def errorbars(df: pd.DataFrame, x: str, ys: Sequence[tuple[str, str, str, str]], path, title: str, xlabel: str) -> Path:
    """One panel per (column, lo, hi, label) in ``ys``, points with 95 % error bars against x."""
    fig, axes = plt.subplots(1, len(ys), figsize=(4.5 * len(ys), 3.8), squeeze=False)
    d = df.sort_values(x)
    for ax, (col, lo, hi, label) in zip(axes[0], ys):
        v = d[col].to_numpy(float)
        ax.errorbar(d[x].to_numpy(float), v, yerr=error_extents(v, d[lo], d[hi]), marker="o", capsize=3)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    return save_figure(fig, path)


def learning_curves(
    df: pd.DataFrame,
    x: str,
    y: str,
    group: str,
    path,
    title: str,
    ylabel: str,
    window: int = 10,
    threshold: float | None = None,
) -> Path:
    """Trailing mean of y over ``window`` rows per group, band +- one standard deviation."""
    fig, ax = plt.subplots(figsize=(6.5, 4.0))
    for gval, g in df.groupby(group, sort=True):
        g = g.sort_values(x)
        r = g[y].rolling(window, min_periods=1)
        m, s = r.mean().to_numpy(float), np.nan_to_num(r.std().to_numpy(float))
        (line,) = ax.plot(g[x], m, label=str(gval))
        ax.fill_between(g[x].to_numpy(float), m - s, m + s, color=line.get_color(), alpha=0.15, linewidth=0)
    if threshold is not None:
        ax.axhline(threshold, color="grey", linestyle="--", linewidth=0.8, label=f"threshold {threshold:g}")
    ax.set_xlabel(x)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return save_figure(fig, path)


def trajectories(
    x: np.ndarray,
    y: np.ndarray,
    speed: np.ndarray,
    kind: Sequence[str],
    path,
    title: str,
    every: int = 1,
    size_scale: float = 3.0,
) -> Path:
    """Paths of vehicles over (T, N) arrays; a circle every ``every`` frames with its area
    proportional to the speed (NaN = absent). ``kind`` per vehicle: AV / HV / M (mission)."""
    x, y, speed = (np.asarray(a, float) for a in (x, y, speed))
    fig, ax = plt.subplots(figsize=(11.0, 3.2))
    for v in range(x.shape[1]):
        k = str(kind[v])
        c = KIND_COLOURS.get(k, "grey")
        ok = np.isfinite(x[:, v]) & np.isfinite(y[:, v])
        ax.plot(x[ok, v], y[ok, v], color=c, linewidth=0.6, alpha=0.6)
        idx = np.nonzero(ok)[0][:: max(1, int(every))]
        ax.scatter(
            x[idx, v],
            y[idx, v],
            s=size_scale * np.nan_to_num(speed[idx, v]),
            facecolors="none",
            edgecolors=c,
            linewidths=0.7,
        )
    for k, c in KIND_COLOURS.items():
        ax.scatter([], [], s=40, facecolors="none", edgecolors=c, label={"M": "mission vehicle"}.get(k, k))
    ax.invert_yaxis()  # lane 0 (leftmost) on top, as highway-env draws it
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title + " (circle size = speed)")
    ax.legend(fontsize=8, loc="upper right")
    return save_figure(fig, path)


def shared_bin_edges(samples: Sequence[np.ndarray], bins) -> np.ndarray:
    """Histogram edges for all ``samples`` together: ``bins`` itself when it is the edges, else
    that many equal bins over their finite values. Values that (nearly) coincide, such as one
    network's AV distance that differs only in the last bits between episodes, get one bin of
    1 unit around them rather than edges that numpy cannot tell apart.

    >>> shared_bin_edges([np.array([521.375, 521.3749999999998]), np.array([np.nan])], 4).round(3).tolist()
    [520.875, 521.125, 521.375, 521.625, 521.875]
    >>> shared_bin_edges([np.array([0.0, 2.0]), np.array([4.0])], 2).tolist()
    [0.0, 2.0, 4.0]
    """
    if np.ndim(bins):
        return np.asarray(bins, dtype=float)
    v = np.concatenate([np.asarray(s, dtype=float).ravel() for s in samples] or [np.zeros(0)])
    v = v[np.isfinite(v)]
    lo, hi = (float(v.min()), float(v.max())) if len(v) else (0.0, 1.0)
    if hi - lo <= 1e-9 * max(1.0, abs(hi)):
        lo, hi = lo - 0.5, hi + 0.5
    return np.linspace(lo, hi, int(bins) + 1)


def distributions(
    tables: dict[str, pd.DataFrame], columns: Sequence[tuple[str, str, np.ndarray]], path, title: str
) -> Path:
    """Per-episode distributions side by side: one panel per ``(column, xlabel, bins)``, one step
    histogram per label of ``tables`` (label -> the per-episode rows of its networks,
    ``traffic.metrics.episode_table``); NaN values (no merge decision) are left out and counted in
    the legend. ``bins`` is the edges, or a count of equal bins over all labels' values (one set
    of edges, so that the labels compare bin by bin)."""
    fig, axes = plt.subplots(1, len(columns), figsize=(4.6 * len(columns), 3.2), squeeze=False)
    for ax, (col, xlabel, bins) in zip(axes[0], columns):
        values = {label: t[col].to_numpy(float) for label, t in tables.items()}
        edges = shared_bin_edges(list(values.values()), bins)
        for label, v in values.items():
            ok = np.isfinite(v)
            ax.hist(v[ok], bins=edges, histtype="step", lw=1.4, label=f"{label} ({ok.sum()} of {len(v)})")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("evaluation episodes")
        ax.legend(fontsize=6)
    fig.suptitle(title, fontsize=9)
    return save_figure(fig, path)
