"""Scripted AVs on the paper layout (fast backend): C, MF (the authors' rule) and the completed
rate per scenario x HV preset x AV policy, 200 episodes per cell, with the HV-only crash rate and
the guide-vs-idle difference of MF in each cell (Newcombe 95 % interval).

    python experiments/paper_layout/scripted_table.py            # writes results/ and the figure
    python experiments/paper_layout/scripted_table.py --episodes 50

Runs from any checkout: it imports the packages of the checkout it is in.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))

from socialdrive.reports.simulate import RATE_KEYS  # noqa: E402
from socialdrive.reports.stats import rate_difference_ci  # noqa: E402
from socialdrive.traffic import make_simulator  # noqa: E402
from socialdrive.traffic import presets as presets_mod  # noqa: E402
from socialdrive.traffic.av_policies import run_episodes  # noqa: E402
from socialdrive.traffic.metrics import summarize  # noqa: E402

SCENARIOS = ("merge", "exit")
BEHAVIORS = ("aggressive", "moderate", "conservative")
POLICIES = ("idle", "idm", "guide")
SEED = 2024


def cell(scenario, behavior, policy, episodes, presets, n_avs=4):
    sim = make_simulator(
        scenario,
        behavior,
        num_envs=min(episodes, 200),
        n_avs=n_avs,
        n_hvs=12,
        backend="fast",
        seed=SEED,
        layout="paper",
        presets=presets,
    )
    metrics = run_episodes(sim, episodes, policy)
    s = summarize(metrics)
    av_crash = sum(any("AV" in k for k in m["collided_kinds"]) for m in metrics)
    return {
        "scenario": scenario,
        "behavior": behavior,
        "policy": policy if n_avs else "HV only",
        "episodes": episodes,
        "crashed": sum(m["crashed"] for m in metrics),
        "av_crashed": av_crash,
        "mission_failed": sum(m["mission_failed"] for m in metrics),
        "mission_completed": sum(m["mission_completed"] for m in metrics),
        **{k: s[k] for k in (*RATE_KEYS, "mean_speed_hv")},
    }


def table(episodes, presets_name):
    presets = presets_mod.load(presets_name) if presets_name != "table3" else None
    rows = []
    for scenario in SCENARIOS:
        for behavior in BEHAVIORS:
            rows.append(cell(scenario, behavior, "idm", episodes, presets, n_avs=0))
            for policy in POLICIES:
                rows.append(cell(scenario, behavior, policy, episodes, presets))
    for r in rows:
        r["presets"] = presets_name
    return rows


def differences(rows):
    """guide - idle in MF for each (presets, scenario, behavior)."""
    out = []
    key = lambda r: (r["presets"], r["scenario"], r["behavior"])  # noqa: E731
    by = {(key(r), r["policy"]): r for r in rows}
    for k in sorted({key(r) for r in rows}):
        g, i = by[(k, "guide")], by[(k, "idle")]
        d, lo, hi = rate_difference_ci(g["mission_failed"], g["episodes"], i["mission_failed"], i["episodes"])
        out.append(
            {
                "presets": k[0],
                "scenario": k[1],
                "behavior": k[2],
                "mf_guide_minus_idle": d,
                "ci": [lo, hi],
                "excludes_0": bool(hi < 0 or lo > 0),
            }
        )
    return out


def pct(r, key):
    lo, hi = r[f"{key}_ci"]
    return f"{100 * r[key]:5.1f} [{100 * lo:4.1f}, {100 * hi:5.1f}]"


def format_rows(rows, diffs):
    lines = []
    for presets in sorted({r["presets"] for r in rows}, reverse=True):
        lines.append(
            f"presets: {presets} (paper layout, fast backend, {rows[0]['episodes']} episodes per cell, seed {SEED})"
        )
        lines.append(
            f"{'scenario':8} {'behavior':12} {'AVs':8} {'C % [95 % CI]':>20} {'MF % (authors)':>20} {'completed %':>20}"
        )
        for r in rows:
            if r["presets"] != presets:
                continue
            lines.append(
                f"{r['scenario']:8} {r['behavior']:12} {r['policy']:8} {pct(r, 'crash_rate'):>20} "
                f"{pct(r, 'mission_failure_rate'):>20} {pct(r, 'mission_completed_rate'):>20}"
            )
        lines.append("MF guide - idle (Newcombe 95 % CI):")
        for d in diffs:
            if d["presets"] == presets:
                lines.append(
                    f"  {d['scenario']:8} {d['behavior']:12} {100 * d['mf_guide_minus_idle']:6.1f} pp "
                    f"[{100 * d['ci'][0]:6.1f}, {100 * d['ci'][1]:6.1f}]" + ("  excludes 0" if d["excludes_0"] else "")
                )
        lines.append("")
    return "\n".join(lines)


def figure(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    presets_names = sorted({r["presets"] for r in rows}, reverse=True)
    fig, axes = plt.subplots(len(presets_names), 2, figsize=(11, 3.6 * len(presets_names)), squeeze=False)
    colors = {"HV only": "0.6", "idle": "tab:blue", "idm": "tab:orange", "guide": "tab:green"}
    for i, presets in enumerate(presets_names):
        for j, scenario in enumerate(SCENARIOS):
            ax = axes[i, j]
            for k, policy in enumerate(("HV only", *POLICIES)):
                sel = [
                    r for r in rows if r["presets"] == presets and r["scenario"] == scenario and r["policy"] == policy
                ]
                x = np.arange(len(BEHAVIORS)) + (k - 1.5) * 0.2
                mf = np.array([100 * r["mission_failure_rate"] for r in sel])
                lo = np.array([100 * r["mission_failure_rate_ci"][0] for r in sel])
                hi = np.array([100 * r["mission_failure_rate_ci"][1] for r in sel])
                ax.bar(x, mf, 0.2, yerr=[mf - lo, hi - mf], color=colors[policy], label=policy, capsize=2)
                for xx, r in zip(x, sel):
                    if r["crash_rate"] > 0:
                        ax.text(xx, 2, f"C{100 * r['crash_rate']:.0f}", ha="center", fontsize=6, rotation=90)
            ax.set_xticks(np.arange(len(BEHAVIORS)), BEHAVIORS)
            ax.set_ylim(0, 105)
            ax.set_ylabel("MF % (authors' rule)")
            ax.set_title(f"{scenario}, presets {presets}")
            if i == 0 and j == 0:
                ax.legend(fontsize=7, ncol=4)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--out", default=str(HERE / "results"))
    args = ap.parse_args(argv)
    rows = table(args.episodes, "table3") + table(args.episodes, "authors")
    diffs = differences(rows)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    presets_mod.write_json_atomic({"rows": rows, "mf_guide_minus_idle": diffs}, out / "scripted.json")
    text = format_rows(rows, diffs)
    (out / "scripted.txt").write_text(text + "\n")
    figure(rows, out / "scripted_mf.png")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
