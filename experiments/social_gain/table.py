"""Tables and figures of the social-gain experiment from what ``run.py`` has finished so far.

Per condition (platoon / mixed start x speed floor 10 / 0) and arm (AV_S, AV_E): every network's
C, MF and DT over its evaluation episodes; the arm's mean over networks with the seed-level 95 %
interval (a bootstrap over networks) beside the episode-level one (Wilson over the pooled
episodes, which treats every episode as independent); the AV_S - AV_E difference at seed level;
how many networks open the merge: "k of N networks beat idle", a network whose MF is below that of
scripted idle AVs on the same evaluation episodes with a Newcombe 95 % interval excluding 0.
Scripted idle and guide AVs are computed here on the same episodes (fast backend).

    python experiments/social_gain/table.py            # writes results/table.md and results/*.png

Writes ``results/table.md``, ``results/baselines.json``, ``results/mf_per_network.png`` (MF per
network, arms side by side, with the scripted baselines), ``results/learning_curves.png`` (training
MF and C per 100 episodes, every network) and ``results/decision_times.png`` (the merge decision
time's distribution per arm, from the per-episode tables).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
sys.path.insert(0, str(HERE))
from run import CONDITIONS, EVAL_SEED, MODES  # noqa: E402

from socialdrive.reports.stats import k_of_n, rate_difference_ci, seed_level_ci, seed_level_difference_ci, wilson  # noqa: E402


def load_evals() -> pd.DataFrame:
    rows = []
    for path in sorted((RESULTS / "evals").glob("*.json")):
        s = json.loads(path.read_text())
        rows.append(
            {
                "name": path.stem,
                "condition": s["condition"],
                "mode": s["mode"],
                "seed": s["train_seed"],
                "episodes": s["episodes"],
                "C": s["crash_rate"],
                "MF": s["mission_failure_rate"],
                "completed": s["mission_completed_rate"],
                "DT": s["distance_travelled_av"],
                "distinct": s["distinct_outcomes"],
                "av_crash": s.get("av_involved_crash_rate"),
            }
        )
    return pd.DataFrame(rows)


def baselines(episodes: int) -> dict:
    """Scripted idle and guide AVs on each condition's evaluation episodes (cached in baselines.json)."""
    from socialdrive.traffic.av_policies import evaluate_policy

    path = RESULTS / "baselines.json"
    cached = json.loads(path.read_text()) if path.is_file() else {}
    for cond, sets in CONDITIONS.items():
        for policy in ("idle", "guide"):
            key = f"{cond}/{policy}/{episodes}"
            if key in cached:
                continue
            s = evaluate_policy(
                policy,
                "merge",
                "aggressive",
                episodes=episodes,
                seed=EVAL_SEED,
                backend="fast",
                num_envs=episodes,
                n_avs=4,
                n_hvs=sets.get("n_hvs", 12),
                layout="paper",
                traffic=sets["traffic"],
                speed_floor=sets["speed_floor"],
            )
            cached[key] = {
                k: s[k]
                for k in (
                    "crash_rate",
                    "mission_failure_rate",
                    "distance_travelled_av",
                    "distinct_outcomes",
                    "episodes",
                )
            }
    from socialdrive.traffic.atomic import atomic_json

    atomic_json(cached, path, sort_keys=True)
    return cached


def pct(x: float) -> str:
    return "n/a" if x is None or not np.isfinite(x) else f"{100 * x:.1f}"


def table(df: pd.DataFrame, base: dict) -> str:
    lines = [
        "# AV_S vs AV_E on merge, aggressive HVs: what is done so far",
        "",
        f"Evaluation: {int(df['episodes'].max()) if len(df) else 0} greedy episodes per network (episodes "
        f"0..N-1 of seed {EVAL_SEED}); seed-level intervals: bootstrap over networks; episode-level: Wilson "
        'over the pooled episodes (treats episodes as independent). "beats idle": MF below scripted idle '
        "AVs' on the same episodes, Newcombe 95 % interval excluding 0.",
        "",
    ]
    for cond in CONDITIONS:
        sub = df[df["condition"] == cond]
        if sub.empty:
            continue
        n_ep = int(sub["episodes"].iloc[0])
        idle, guide = base.get(f"{cond}/idle/{n_ep}"), base.get(f"{cond}/guide/{n_ep}")
        lines += [
            f"## {cond} ({', '.join(f'{k}={v}' for k, v in CONDITIONS[cond].items())})",
            "",
            "| arm | networks | C % per network | MF % per network | C % seed-level [95 %] | "
            "MF % seed-level [95 %] | MF % episode-level [95 %] | DT m | networks beating idle |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        arms = {}
        for mode in MODES:
            a = sub[sub["mode"] == mode].sort_values("seed")
            if a.empty:
                continue
            arms[mode] = a
            c, clo, chi = seed_level_ci(a["C"])
            m, mlo, mhi = seed_level_ci(a["MF"])
            k_mf = int(round((a["MF"] * a["episodes"]).sum()))
            n_all = int(a["episodes"].sum())
            elo, ehi = wilson(k_mf, n_all)
            beats = []
            for _, r in a.iterrows():
                if idle is None:
                    beats.append(False)
                    continue
                d, lo, hi = rate_difference_ci(
                    int(round(r["MF"] * r["episodes"])),
                    int(r["episodes"]),
                    int(round(idle["mission_failure_rate"] * idle["episodes"])),
                    int(idle["episodes"]),
                )
                beats.append(hi < 0)
            one = " (1 network)" if len(a) == 1 else ""
            lines.append(
                f"| {mode} | {len(a)} (seeds {', '.join(str(s) for s in a['seed'])}) | "
                f"{' / '.join(pct(x) for x in a['C'])} | {' / '.join(pct(x) for x in a['MF'])} | "
                f"{pct(c)} [{pct(clo)}, {pct(chi)}]{one} | {pct(m)} [{pct(mlo)}, {pct(mhi)}]{one} | "
                f"{pct(k_mf / n_all)} [{pct(elo)}, {pct(ehi)}] | {a['DT'].mean():.0f} | "
                f"{k_of_n(beats, 'beat idle')} |"
            )
        for name, b in (("scripted idle", idle), ("scripted guide", guide)):
            if b is not None:
                lines.append(
                    f"| {name} | | | | {pct(b['crash_rate'])} | | {pct(b['mission_failure_rate'])} | "
                    f"{b['distance_travelled_av']:.0f} | |"
                )
        if len(arms) == 2:
            lines.append("")
            for key, label in (("C", "C"), ("MF", "MF")):
                d, lo, hi = seed_level_difference_ci(arms["AV_S"][key], arms["AV_E"][key])
                lines.append(
                    f"- AV_S - AV_E, {label}: {100 * d:+.1f} pp, seed-level 95 % [{100 * lo:+.1f}, "
                    f"{100 * hi:+.1f}] ({len(arms['AV_S'])} vs {len(arms['AV_E'])} networks)"
                )
        lines.append("")
    return "\n".join(lines) + "\n"


def save(fig, name: str) -> None:
    """Lay out ``fig``, write it to ``RESULTS / name`` (PNG, atomically) and close it."""
    from socialdrive.reports.figures import save_figure

    fig.tight_layout()
    save_figure(fig, RESULTS / name, tight=False)


def figures(df: pd.DataFrame, base: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    conds = [c for c in CONDITIONS if (df["condition"] == c).any()]
    if not conds:
        return
    fig, axes = plt.subplots(1, len(conds), figsize=(4 * len(conds), 3.4), sharey=True, squeeze=False)
    for ax, cond in zip(axes[0], conds):
        sub = df[df["condition"] == cond]
        for j, mode in enumerate(MODES):
            a = sub[sub["mode"] == mode]
            ax.scatter(
                np.full(len(a), j) + np.linspace(-0.1, 0.1, max(len(a), 1))[: len(a)],
                100 * a["MF"],
                label=mode,
                zorder=3,
            )
            if len(a):
                m, lo, hi = seed_level_ci(a["MF"])
                ax.errorbar(j + 0.25, 100 * m, yerr=[[100 * (m - lo)], [100 * (hi - m)]], fmt="_k", capsize=4)
        n_ep = int(sub["episodes"].iloc[0])
        for policy, style in (("idle", "--"), ("guide", ":")):
            b = base.get(f"{cond}/{policy}/{n_ep}")
            if b is not None:
                ax.axhline(100 * b["mission_failure_rate"], ls=style, c="grey", label=f"scripted {policy}")
        ax.set_xticks(range(len(MODES)), MODES)
        ax.set_title(cond)
        ax.set_ylim(-5, 105)
    axes[0][0].set_ylabel("MF % per network (mean, seed-level 95 %)")
    axes[0][-1].legend(fontsize=7)
    save(fig, "mf_per_network.png")

    fig, axes = plt.subplots(2, len(conds), figsize=(4 * len(conds), 5.5), sharex=True, squeeze=False)
    for j, cond in enumerate(conds):
        for name in sorted(df[df["condition"] == cond]["name"]):
            path = RESULTS / "networks" / name / "metrics.csv"
            if not path.is_file():
                continue
            m = pd.read_csv(path)
            block = m.groupby(m.index // 100)
            mode = "AV_S" if "_AV_S_" in name else "AV_E"
            color = "C0" if mode == "AV_S" else "C1"
            for i, col in enumerate(("mission_failed", "crashed")):
                if col in m:
                    axes[i][j].plot(
                        100 * (block.ngroup().unique() + 1), 100 * block[col].mean(), c=color, alpha=0.6, label=mode
                    )
        axes[0][j].set_title(cond)
        axes[1][j].set_xlabel("training episode")
    axes[0][0].set_ylabel("MF % (training, per 100)")
    axes[1][0].set_ylabel("C % (training, per 100)")
    handles, labels = axes[0][0].get_legend_handles_labels()
    uniq = dict(zip(labels, handles))
    axes[0][-1].legend(uniq.values(), uniq.keys(), fontsize=7)
    save(fig, "learning_curves.png")

    fig, axes = plt.subplots(1, len(conds), figsize=(4 * len(conds), 3.2), sharey=True, squeeze=False)
    for ax, cond in zip(axes[0], conds):
        for mode, color in zip(MODES, ("C0", "C1")):
            names = df[(df["condition"] == cond) & (df["mode"] == mode)]["name"]
            frames = [
                pd.read_parquet(RESULTS / "episodes" / f"{n}.parquet")
                for n in names
                if (RESULTS / "episodes" / f"{n}.parquet").is_file()
            ]
            if frames:
                t = pd.concat(frames)["mission_decision_time"].dropna()
                ax.hist(t, bins=np.arange(0, 18.5, 0.5), alpha=0.5, color=color, label=f"{mode} ({len(t)} decisions)")
        ax.set_title(cond)
        ax.set_xlabel("merge decision time [s]")
        ax.legend(fontsize=7)
    axes[0][0].set_ylabel("evaluation episodes")
    save(fig, "decision_times.png")


def main() -> int:
    df = load_evals()
    if df.empty:
        print("table.py: no evaluation yet in results/evals (run run.py first)", file=sys.stderr)
        return 2
    base = baselines(int(df["episodes"].max()))
    text = table(df, base)
    from socialdrive.traffic.atomic import atomic_write

    atomic_write(RESULTS / "table.md", text)
    figures(df, base)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
