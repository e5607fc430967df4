"""Altruistic vs egoistic AVs over training seeds and variants (merge, aggressive HVs, standard
profile on the fast backend, mu = 0; 200 evaluation episodes per network, the same episodes for all).

Per network: C, MF (Wilson 95 % CI) and DT; per arm the pooled counts; comparisons by Fisher's
exact test on pooled episodes (one-sided; the between-seed spread is printed, not modelled).

Usage: python summary.py [TAG] [--results DIR] [--seed0 DIR]
  TAG: thdefault (trained threshold, 1.5 s; default), th2.5, seq (test-time sequential coordination).
  --results: the folder of the variants (seeds/, social_speed_offset/, episodes_2000/,
    urgent_merge/, mission_weight/) with NAME.eval_TAG.json files; default ../results beside this
    script, or runs/altruism_vs_egoism for fresh runs.
  --seed0: the seed-0 networks avs_prio, ave_prio, avs_noprio; default
    ../../prioritizer_merge_aggressive/results, or runs/prioritizer_merge_aggressive.
../results/summary.txt is the output for thdefault, th2.5 and seq."""

import argparse
import json
import os
from pathlib import Path

from scipy.stats import fisher_exact

HERE = Path(__file__).resolve().parent
parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("tag", nargs="?", default="thdefault", choices=("thdefault", "th2.5", "seq"))
parser.add_argument("--results", default=str(HERE.parent / "results"))
parser.add_argument("--seed0", default=str(HERE.parents[1] / "prioritizer_merge_aggressive" / "results"))
args = parser.parse_args()
TAG = args.tag
FOLDERS = {
    "seed0": args.seed0,
    **{
        v: os.path.join(args.results, v)
        for v in ("seeds", "social_speed_offset", "episodes_2000", "urgent_merge", "mission_weight")
    },
}
# arm -> [(folder, name, training seed, training episodes)]
ARMS = {
    "AV_S": [("seed0", "avs_prio", 0, 1000), ("seeds", "avs_s1", 1, 1000), ("seeds", "avs_s2", 2, 1000)],
    "AV_E": [("seed0", "ave_prio", 0, 1000), ("seeds", "ave_s1", 1, 1000), ("seeds", "ave_s2", 2, 1000)],
    "AV_S, 2000 episodes": [("episodes_2000", "avs_prio", 0, 2000)],
    "AV_E, 2000 episodes": [("episodes_2000", "ave_prio", 0, 2000)],
    "AV_S, social_speed_offset=1": [("social_speed_offset", "avs_off1_s0", 0, 1000)],
    "AV_S, mission_weight=10": [
        ("mission_weight", "avs_w10", 0, 1000),
        ("mission_weight", "avs_w10_s1", 1, 1000),
        ("mission_weight", "avs_w10_s2", 2, 1000),
    ],
    "AV_S, mission_weight=30": [
        ("mission_weight", "avs_w30", 0, 1000),
        ("mission_weight", "avs_w30_s1", 1, 1000),
        ("mission_weight", "avs_w30_s2", 2, 1000),
    ],
    "AV_S, urgent merge": [("urgent_merge", "avs", 0, 1000)],
    "AV_E, urgent merge": [("urgent_merge", "ave", 0, 1000)],
    "AV_S, no prioritizer": [("seed0", "avs_noprio", 0, 1000)],
}


def load(path):
    with open(path) as fh:
        return json.load(fh)


pooled = {}
print(f"evaluation: {TAG}")
for arm, runs in ARMS.items():
    k = km = n = 0
    for folder, name, seed, episodes in runs:
        tag = "thdefault" if arm.endswith("no prioritizer") and TAG == "seq" else TAG
        path = os.path.join(FOLDERS[folder], f"{name}.eval_{tag}.json")
        if not os.path.exists(path):
            continue
        d = load(path)
        e = d["episodes"]
        c, m = round(d["crash_rate"] * e), round(d["mission_failure_rate"] * e)
        lo, hi = d["crash_rate_ci"]
        mlo, mhi = d["mission_failure_rate_ci"]
        print(
            f"  {arm:30s} seed {seed} ({episodes} ep): C {100 * c / e:5.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]  "
            f"MF {100 * m / e:5.1f} % [{100 * mlo:.1f}, {100 * mhi:.1f}]  DT {d['distance_travelled_av']:.0f} m  "
            f"safe_th {d['safe_th']}  {d.get('safety_coordination', 'none')}  kinds {d.get('collided_kinds_episodes')}"
        )
        k, km, n = k + c, km + m, n + e
    if n:
        pooled[arm] = (k, km, n)
        print(f"  {arm:30s} pooled: C {100 * k / n:.1f} % ({k}/{n}), MF {100 * km / n:.1f} % ({km}/{n})")


def compare(a, b, idx, what):
    if a in pooled and b in pooled:
        ka, kb, na, nb = pooled[a][idx], pooled[b][idx], pooled[a][2], pooled[b][2]
        _, p = fisher_exact([[ka, na - ka], [kb, nb - kb]], alternative="less")
        print(f"{what}: {a} {100 * ka / na:.1f} % vs {b} {100 * kb / nb:.1f} %, one-sided Fisher p = {p:.3g}")


compare("AV_S", "AV_E", 0, "C lower than egoistic")
compare("AV_S", "AV_S, no prioritizer", 0, "C lower than without the prioritizer")
compare("AV_S", "AV_E", 1, "MF lower than egoistic")
compare("AV_S, 2000 episodes", "AV_E, 2000 episodes", 0, "C lower than egoistic, 2000 episodes")
compare("AV_S, 2000 episodes", "AV_E, 2000 episodes", 1, "MF lower than egoistic, 2000 episodes")
compare("AV_S, social_speed_offset=1", "AV_E", 0, "C lower than egoistic, offset 1")
for w in (10, 30):
    compare(f"AV_S, mission_weight={w}", "AV_E", 0, f"C lower than egoistic, mission_weight={w}")
    compare(f"AV_S, mission_weight={w}", "AV_E", 1, f"MF lower than egoistic, mission_weight={w}")
compare("AV_S, urgent merge", "AV_E, urgent merge", 0, "C lower than egoistic, urgent merge")
compare("AV_S, urgent merge", "AV_E, urgent merge", 1, "MF lower than egoistic, urgent merge")
