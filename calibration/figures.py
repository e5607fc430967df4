"""Figures of a calibration sweep (matplotlib, headless, PNG written atomically).

- ``sle_scatter.png``: SLE_l vs SLE_o of every sample, coloured by class, the paper presets
  (anchors) and the calibrated presets marked;
- ``params_vs_score.png``: each varied parameter against the aggressiveness score;
- ``sle_timeseries.png``: SLE_l(t) and SLE_o(t) of one probe driving each calibrated preset.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from socialdrive.traffic.atomic import atomic_write

COLORS = {"aggressive": "#d62728", "moderate": "#ff7f0e", "conservative": "#1f77b4"}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    try:
        return atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, bbox_inches="tight"))
    finally:
        _plt().close(fig)


def sle_scatter(
    samples,
    anchors: Mapping[str, tuple[float, float]],
    calibrated: Mapping[str, tuple[float, float]],
    path: Path,
    title: str = "",
    how: str = "per sample",
) -> Path:
    """SLE_l vs SLE_o per sample coloured by class (``samples``: DataFrame with sle_l, sle_o, behavior)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    for name, color in COLORS.items():
        part = samples[samples["behavior"] == name]
        ax.scatter(part["sle_o"], part["sle_l"], s=10, alpha=0.55, color=color, label=f"{name} ({len(part)})")
    for name, (l, o) in anchors.items():
        ax.scatter([o], [l], marker="*", s=220, color=COLORS.get(name, "k"), edgecolor="k", zorder=5)
        ax.annotate(f"paper {name}", (o, l), textcoords="offset points", xytext=(6, 6), fontsize=8)
    for name, (l, o) in calibrated.items():
        ax.scatter([o], [l], marker="D", s=70, color=COLORS.get(name, "k"), edgecolor="k", zorder=5)
    ax.set_xlabel("SLE_o = |dC_D/dt| [vehicles/s]")
    ax.set_ylabel("SLE_l = |dC_C/dt| [1/(m s)]")
    ax.set_title((title or "SLE of the sweep") + f"\n({how})", fontsize=10)
    ax.text(
        0.99,
        0.01,
        "stars: paper presets (sweep episodes); diamonds: calibrated presets (fresh episodes)",
        transform=ax.transAxes,
        ha="right",
        va="bottom",
        fontsize=7,
        color="0.3",
    )
    ax.legend(fontsize=8)
    return _save(fig, path)


def params_vs_score(samples, names: Sequence[str], path: Path, thresholds: Sequence[float] = ()) -> Path:
    """One panel per varied parameter: its value against the aggressiveness score."""
    plt = _plt()
    n = len(names)
    cols = min(4, n)
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.6 * rows), squeeze=False)
    colors = [COLORS.get(b, "k") for b in samples["behavior"]]
    for ax, name in zip(axes.flat, names):
        ax.scatter(samples[name], samples["score"], s=6, alpha=0.5, c=colors)
        for t in thresholds:
            ax.axhline(t, color="grey", lw=0.8, ls="--")
        ax.set_xlabel(name, fontsize=9)
        ax.set_ylabel("score", fontsize=9)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    fig.tight_layout()
    return _save(fig, path)


def sle_timeseries(series: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]], path: Path) -> Path:
    """``series``: class -> (time [s], SLE_l(t), SLE_o(t)) of one probe."""
    plt = _plt()
    fig, axes = plt.subplots(2, 1, figsize=(7.0, 4.8), sharex=True)
    for name, (t, l, o) in series.items():
        axes[0].plot(t, l, color=COLORS.get(name, "k"), lw=1.0, label=name)
        axes[1].plot(t, o, color=COLORS.get(name, "k"), lw=1.0, label=name)
    axes[0].set_ylabel("SLE_l(t) = |dC_C/dt|")
    axes[1].set_ylabel("SLE_o(t) = |dC_D/dt|")
    axes[1].set_xlabel("time [s]")
    axes[0].legend(fontsize=8)
    axes[0].set_title("One probe driving each calibrated preset (validation episode 0)")
    fig.tight_layout()
    return _save(fig, path)
