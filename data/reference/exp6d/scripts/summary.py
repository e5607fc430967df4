"""Issue 6 must-show over training seeds and variants (merge, aggressive HVs, standard profile on
the fast backend, mu = 0; 200 evaluation episodes per network, the same episodes for all).

Per network: C, MF (Wilson 95 % CI) and DT; per arm the pooled counts; comparisons by Fisher's
exact test on pooled episodes (one-sided; the between-seed spread is printed, not modelled).

Usage: python summary.py [ROOT] [TAG]   ROOT holds exp6b/ exp6d/ exp6e/ exp6f/ with
NAME.eval_TAG.json files (default: runs; the copies beside this script are in ../results);
TAG: thdefault (trained threshold, 1.5 s), th2.5, seq (test-time sequential coordination)."""
import json
import os
import sys

from scipy.stats import fisher_exact

ROOT = sys.argv[1] if len(sys.argv) > 1 else "runs"
TAG = sys.argv[2] if len(sys.argv) > 2 else "thdefault"
# arm -> [(folder/name, training seed, training episodes)]
ARMS = {
    "AV_S": [("exp6b/avs_prio", 0, 1000), ("exp6d/avs_s1", 1, 1000), ("exp6d/avs_s2", 2, 1000)],
    "AV_E": [("exp6b/ave_prio", 0, 1000), ("exp6d/ave_s1", 1, 1000), ("exp6d/ave_s2", 2, 1000)],
    "AV_S, 2000 episodes": [("exp6f/avs_prio", 0, 2000)],
    "AV_E, 2000 episodes": [("exp6f/ave_prio", 0, 2000)],
    "AV_S, social_speed_offset=1": [("exp6e/avs_off1_s0", 0, 1000)],
    "AV_S, mission_weight=10": [("exp6h/avs_w10", 0, 1000), ("exp6h/avs_w10_s1", 1, 1000), ("exp6h/avs_w10_s2", 2, 1000)],
    "AV_S, mission_weight=30": [("exp6h/avs_w30", 0, 1000), ("exp6h/avs_w30_s1", 1, 1000), ("exp6h/avs_w30_s2", 2, 1000)],
    "AV_S, urgent merge": [("exp6g/avs", 0, 1000)],
    "AV_E, urgent merge": [("exp6g/ave", 0, 1000)],
    "AV_S, no prioritizer": [("exp6b/avs_noprio", 0, 1000)],
}


def load(path):
    with open(path) as fh:
        return json.load(fh)


pooled = {}
print(f"evaluation: {TAG}")
for arm, runs in ARMS.items():
    k = km = n = 0
    for name, seed, episodes in runs:
        tag = "thdefault" if arm.endswith("no prioritizer") and TAG == "seq" else TAG
        path = os.path.join(ROOT, f"{name}.eval_{tag}.json")
        if not os.path.exists(path):
            continue
        d = load(path)
        e = d["episodes"]
        c, m = round(d["crash_rate"] * e), round(d["mission_failure_rate"] * e)
        lo, hi = d["crash_rate_ci"]
        mlo, mhi = d["mission_failure_rate_ci"]
        print(f"  {arm:30s} seed {seed} ({episodes} ep): C {100 * c / e:5.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]  "
              f"MF {100 * m / e:5.1f} % [{100 * mlo:.1f}, {100 * mhi:.1f}]  DT {d['distance_travelled_av']:.0f} m  "
              f"safe_th {d['safe_th']}  {d.get('safety_coordination', 'none')}  kinds {d.get('collided_kinds_episodes')}")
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
