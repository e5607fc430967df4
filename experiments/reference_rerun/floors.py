"""Does the social gain depend on failure physics? The comparison study on ``mixed`` traffic under
speed floor 10 (a boxed-in merger crashes) and floor 0 (it waits), read from the two results
folders' per-network tables (``mixed_floor*/report/results/comparison.csv``).

For every approach and HV behaviour: C % and MF % (mean over the cell's networks, seed-level 95 %
bootstrap interval), and "ours minus approach" (a two-sample bootstrap over training seeds; a
negative C difference means our policy crashes less). Writes ``floors.md`` and ``floors.png`` beside
this file; a floor whose folder is missing is left out.

    python experiments/reference_rerun/floors.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import pandas as pd

from socialdrive.reports.figures import save_figure
from socialdrive.reports.html import Table, _md_table
from socialdrive.reports.stats import seed_level_ci, seed_level_difference_ci

HERE = Path(__file__).resolve().parent
FLOORS = {10: HERE / "mixed_floor10", 0: HERE / "mixed_floor0"}
BEHAVIORS = ("aggressive", "moderate", "conservative")
OURS = "ours"
METRICS = {"C": "crash_rate", "MF": "mission_failure_rate"}


def _pct(t: tuple[float, float, float]) -> str:
    return f"{100 * t[0]:.1f} [{100 * t[1]:.1f}, {100 * t[2]:.1f}]"


def load() -> dict[int, pd.DataFrame]:
    """floor -> the per-network rows of that floor's comparison (floors without results left out)."""
    found = {}
    for floor, folder in FLOORS.items():
        path = folder / "report" / "results" / "comparison.csv"
        if path.is_file():
            found[floor] = pd.read_csv(path)
    return found


def table(per_floor: dict[int, pd.DataFrame]) -> pd.DataFrame:
    rows = []
    for floor, df in per_floor.items():
        for (approach, behavior), g in df.groupby(["approach", "behavior"], sort=False):
            ours = df[(df.approach == OURS) & (df.behavior == behavior)]
            row = {"floor": floor, "behavior": behavior, "approach": g.approach_label.iloc[0], "networks": len(g)}
            for name, col in METRICS.items():
                row[f"{name} %"] = _pct(seed_level_ci(g[col].tolist()))
                row[f"ours - this, {name} pp"] = (
                    "" if approach == OURS else _pct(seed_level_difference_ci(ours[col].tolist(), g[col].tolist()))
                )
            rows.append(row)
    out = pd.DataFrame(rows)
    out["behavior"] = pd.Categorical(out["behavior"], BEHAVIORS, ordered=True)
    return out.sort_values(["behavior", "floor"], ascending=[True, False], kind="stable")


def figure(per_floor: dict[int, pd.DataFrame], path: Path) -> None:
    """C % per approach, one panel per HV behaviour, each network a point, one marker per floor."""
    fig, axes = plt.subplots(1, len(BEHAVIORS), figsize=(13, 4), sharey=True)
    for ax, behavior in zip(axes, BEHAVIORS):
        for k, (floor, df) in enumerate(per_floor.items()):
            d = df[df.behavior == behavior]
            labels = list(dict.fromkeys(d.approach_label))
            for i, label in enumerate(labels):
                c = 100 * d[d.approach_label == label].crash_rate
                ax.scatter(
                    [i + 0.15 * (k - 0.5)] * len(c),
                    c,
                    marker="o" if floor else "s",
                    s=22,
                    color=f"C{k}",
                    label=f"floor {floor}" if i == 0 else None,
                )
            ax.set_xticks(range(len(labels)), labels, rotation=35, ha="right", fontsize=8)
        ax.set_title(f"{behavior} HVs")
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylabel("C % (one point per network)")
    axes[0].legend()
    fig.tight_layout()
    save_figure(fig, path, tight=False)


def main() -> int:
    per_floor = load()
    if not per_floor:
        print("floors.py: no results yet: neither mixed_floor10/report nor mixed_floor0/report exists", file=sys.stderr)
        return 1
    t = table(per_floor)
    caption = "Comparison on mixed traffic, floor 10 vs 0: C and MF over networks; ours minus each approach"
    md = _md_table(Table(caption, t.reset_index(drop=True), csv="floors.csv"))
    t.to_csv(HERE / "floors.csv", index=False)
    (HERE / "floors.md").write_text(md + "\n")
    figure(per_floor, HERE / "floors.png")
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
