"""Scripted AVs on the paper roads under each start rule and failure physics: does the traffic let
the AVs' policy decide the outcome?

Each cell is ``socialdrive simulate --layout paper --traffic T --speed-floor F --scenario S
--behavior B --av-policy P --episodes 200 --seed 7 --json`` (the same function the command calls),
for B in aggressive / moderate / conservative, P in idle / idm / guide and HVs alone
(``--n-avs 0``). Per grid: C, MF (the authors' rule), distinct outcomes (crash, MF, AV distance
to 0.1 m) per cell, and for each preset the pair of policies whose MF differ most with Newcombe's
95 % interval.

    python experiments/traffic_distribution/scripted.py                       # every grid below
    python experiments/traffic_distribution/scripted.py --grid mixed_floor0   # one

Writes ``results/GRID.json`` (every cell's summary), ``results/GRID.md`` (the table) and
``results/GRID.png`` (MF per cell). Grids (``GRIDS``): merge on mixed and platoon, floor 0 and 10,
with the chapter's Table 3 presets; merge on platoon with the authors' presets (beside their
scripted figures, DESIGN.md); exit on platoon with both exit rules and the authors' presets
(beside their exit figures), and exit on mixed (physical rule).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
sys.path.insert(0, str(HERE.parents[1]))

from socialdrive.reports.simulate import simulate  # noqa: E402
from socialdrive.reports.stats import rate_difference_ci  # noqa: E402
from socialdrive.traffic.atomic import atomic_json, atomic_write  # noqa: E402

BEHAVIORS = ("aggressive", "moderate", "conservative")
POLICIES = ("HVs only", "idle", "idm", "guide")
#: grid -> (scenario, simulate options, the authors' figures to put beside it or None)
GRIDS = {
    "mixed_floor0": ("merge", {"traffic": "mixed", "speed_floor": 0.0}, None),
    "mixed_floor10": ("merge", {"traffic": "mixed", "speed_floor": 10.0}, None),
    "platoon_floor10": ("merge", {"traffic": "platoon", "speed_floor": 10.0}, None),
    "platoon_floor0": ("merge", {"traffic": "platoon", "speed_floor": 0.0}, None),
    "platoon_floor10_authors": (
        "merge",
        {"traffic": "platoon", "speed_floor": 10.0, "presets": "authors"},
        "the authors' scripted AVs (50 episodes, a constant action): MF 80-84 % aggressive, "
        "14 % moderate, 0 % conservative; AV crashes 0-4 %",
    ),
    "exit_platoon_swerve_authors": (
        "exit",
        {"traffic": "platoon", "exit_rule": "swerve_at_ramp", "presets": "authors"},
        "the authors' exit code (50 episodes per cell): idle AVs MF 100 / 98 / 98 % "
        "(aggressive / moderate / conservative), HVs only 62 %",
    ),
    "exit_platoon_lane_change_authors": (
        "exit",
        {"traffic": "platoon", "exit_rule": "lane_change", "presets": "authors"},
        None,
    ),
    "exit_mixed_floor0": ("exit", {"traffic": "mixed", "speed_floor": 0.0}, None),
}


def cell(scenario: str, behavior: str, policy: str, options: dict, episodes: int, seed: int) -> dict:
    n_avs = 0 if policy == "HVs only" else 4
    return simulate(
        scenario,
        behavior,
        episodes=episodes,
        seed=seed,
        n_avs=n_avs,
        layout="paper",
        av_policy="idle" if policy == "HVs only" else policy,
        **options,
    )


def best_pair(row: dict, episodes: int) -> str:
    """The two policies (AVs present) whose MF differ most, with Newcombe's 95 % interval."""
    pols = [p for p in POLICIES if p != "HVs only"]
    best = None
    for i, a in enumerate(pols):
        for b in pols[i + 1 :]:
            ka, kb = round(row[a]["mission_failure_rate"] * episodes), round(row[b]["mission_failure_rate"] * episodes)
            d, lo, hi = rate_difference_ci(ka, episodes, kb, episodes)
            if best is None or abs(d) > abs(best[2]):
                best = (a, b, d, lo, hi)
    a, b, d, lo, hi = best
    excl = "excludes 0" if lo > 0 or hi < 0 else "includes 0"
    return f"{a} - {b}: {100 * d:+.1f} pp [{100 * lo:+.1f}, {100 * hi:+.1f}] ({excl})"


def run_grid(name: str, episodes: int, seed: int) -> str:
    scenario, options, authors = GRIDS[name]
    rows = {b: {p: cell(scenario, b, p, options, episodes, seed) for p in POLICIES} for b in BEHAVIORS}
    atomic_json(
        {"grid": name, "scenario": scenario, "options": options, "episodes": episodes, "seed": seed, "cells": rows},
        RESULTS / f"{name}.json",
    )
    opts = ", ".join(f"{k}={v}" for k, v in options.items())
    lines = [
        f"## {name}: {scenario}, layout paper, {opts} ({episodes} episodes per cell, seed {seed})",
        "",
        "C % / MF % / distinct outcomes per cell; MF pair: the policies whose MF differ most (Newcombe 95 %).",
        "",
        "| HVs | " + " | ".join(POLICIES) + " | MF pair |",
        "|---|" + "---|" * (len(POLICIES) + 1),
    ]
    for b in BEHAVIORS:
        cells = [
            f"{100 * r['crash_rate']:.1f} / {100 * r['mission_failure_rate']:.1f} / {r['distinct_outcomes']}"
            for r in (rows[b][p] for p in POLICIES)
        ]
        lines.append(f"| {b} | " + " | ".join(cells) + f" | {best_pair(rows[b], episodes)} |")
    if authors:
        lines += ["", f"Beside: {authors}."]
    text = "\n".join(lines) + "\n"
    atomic_write(RESULTS / f"{name}.md", text)
    figure(name, rows)
    return text


def figure(name: str, rows: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(6.4, 3.2))
    width = 0.2
    for j, p in enumerate(POLICIES):
        mf = [100 * rows[b][p]["mission_failure_rate"] for b in BEHAVIORS]
        err = np.array(
            [
                [
                    100 * (rows[b][p]["mission_failure_rate"] - rows[b][p]["mission_failure_rate_ci"][0]),
                    100 * (rows[b][p]["mission_failure_rate_ci"][1] - rows[b][p]["mission_failure_rate"]),
                ]
                for b in BEHAVIORS
            ]
        ).T
        ax.bar(np.arange(len(BEHAVIORS)) + (j - 1.5) * width, mf, width, yerr=err, capsize=2, label=p)
    ax.set_xticks(range(len(BEHAVIORS)), BEHAVIORS)
    ax.set_ylabel("MF % (Wilson 95 %)")
    ax.set_ylim(0, 105)
    ax.set_title(name, fontsize=9)
    ax.legend(fontsize=7, ncol=4)
    fig.tight_layout()
    atomic_write(RESULTS / f"{name}.png", lambda p: fig.savefig(p, dpi=110, format="png"))
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid", action="append", choices=list(GRIDS), help="grids to run (default: all)")
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args(argv)
    for name in args.grid or GRIDS:
        print(run_grid(name, args.episodes, args.seed), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
