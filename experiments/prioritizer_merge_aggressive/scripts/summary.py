"""Table of the experiment: C, MF, DT with 95 % CIs (from `socialdrive evaluate --json`), training
wall times, and the comparisons of the verdicts (difference of proportions, Fisher's exact test).

    python summary.py [DIR]   DIR: the results folder (default: ../results beside this script, whose
                              output is ../results/summary.txt) or the run folder runs/prioritizer_merge_aggressive
"""

import glob
import json
import os
import sys
from pathlib import Path

from scipy.stats import fisher_exact

D = sys.argv[1] if len(sys.argv) > 1 else str(Path(__file__).resolve().parents[1] / "results")
ev = {}
for f in sorted(glob.glob(f"{D}/*.eval_th*.json")):
    d = json.load(open(f))
    name = os.path.basename(f)[:-5]
    ev[name] = d
    c, (cl, ch) = d["crash_rate"], d["crash_rate_ci"]
    m, (ml, mh) = d["mission_failure_rate"], d["mission_failure_rate_ci"]
    t, (tl, th) = d["distance_travelled_av"], d["distance_travelled_av_ci"]
    print(
        f"{name:26s} n={d['episodes']} safe_th={d['safe_th']}: C {100 * c:5.1f} % [{100 * cl:.1f}, {100 * ch:.1f}]  "
        f"MF {100 * m:5.1f} % [{100 * ml:.1f}, {100 * mh:.1f}]  DT_AV {t:5.0f} m [{tl:.0f}, {th:.0f}]  "
        f"v_AV {d['mean_speed_av']:.1f} m/s  interv/ep {d['interventions_per_episode']:.2f}  kinds {d.get('collided_kinds_episodes')}"
    )
if os.path.exists(f"{D}/autopilot.json"):
    d = json.load(open(f"{D}/autopilot.json"))
    print(
        f"{'autopilot (IDM AVs)':26s} n={d['episodes']}: C {100 * d['crash_rate']:.1f} % {[round(100 * x, 1) for x in d['crash_rate_ci']]}  "
        f"MF {100 * d['mission_failure_rate']:.1f} % {[round(100 * x, 1) for x in d['mission_failure_rate_ci']]}  "
        f"DT_AV {d['distance_travelled_av']:.0f} m {[round(x) for x in d['distance_travelled_av_ci']]}"
    )
for r in ("avs_prio", "ave_prio", "avs_noprio"):
    # done.json inside the run folder (runs/), or copied beside it as NAME.done.json (results/)
    p = next((q for q in (f"{D}/{r}/done.json", f"{D}/{r}.done.json") if os.path.exists(q)), None)
    if p:
        s = json.load(open(p))
        print(
            f"{r}: train wall {s['wall_s']:.0f} s, {s['episodes']} episodes, {s['grad_steps']} gradient steps, "
            f"{s['env_steps']} batched env steps, {s['interventions']} interventions"
        )


def cmp(a, b, key):
    if a not in ev or b not in ev:
        return
    n1, n2 = ev[a]["episodes"], ev[b]["episodes"]
    k1, k2 = round(ev[a][key] * n1), round(ev[b][key] * n2)
    _, p = fisher_exact([[k1, n1 - k1], [k2, n2 - k2]], alternative="less")
    print(
        f"{key}: {a} {k1}/{n1} vs {b} {k2}/{n2}: difference {100 * (k1 / n1 - k2 / n2):+.1f} points, "
        f"one-sided Fisher p = {p:.3g} (H1: {a} lower)"
    )


cmp("avs_prio.eval_thdefault", "ave_prio.eval_thdefault", "crash_rate")
cmp("avs_prio.eval_thdefault", "avs_noprio.eval_thdefault", "crash_rate")
cmp("avs_prio.eval_thdefault", "ave_prio.eval_thdefault", "mission_failure_rate")
cmp("avs_prio.eval_thdefault", "avs_prio.eval_th0", "crash_rate")
