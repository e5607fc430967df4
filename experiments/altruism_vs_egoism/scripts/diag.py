"""Why do AV_S crash? Per-run behaviour statistics and crash geometry over 100 evaluation
episodes: action shares, interventions, speeds, time headways, and per crash its geometry, the
other vehicle's kind and the action taken. Prints one JSON line per run folder
(../results/diag.txt, diag_more.txt):

    python experiments/altruism_vs_egoism/scripts/diag.py runs/prioritizer_merge_aggressive/avs_prio ...
"""

import collections
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))  # the checkout this script is in

import numpy as np

from socialdrive.marl.config import from_dict
from socialdrive.marl.env import BatchedMARLEnv
from socialdrive.marl.evaluate import GreedyPolicy


def diag(run, episodes=100, safe_th=None, seed=12345):
    pol = GreedyPolicy(run, safe_th)
    cfg = from_dict({**pol.cfg.to_dict(), "seed": seed, "safe_th": pol.safe_th, "num_envs": 8})
    env = BatchedMARLEnv(cfg, backend="fast")
    obs = env.reset(seed=seed)
    A = env.n_agents
    acts = np.zeros(5)
    inter = 0
    steps = 0
    gaps = []
    speeds = []
    crashes = collections.Counter()
    crash_act = collections.Counter()
    crash_inter = 0
    crash_minscore = []
    done_eps = set()
    while len(done_eps) < episodes:
        st = env.state
        actions, hit = pol.act(obs, st)
        sc = env.safety_scores()
        al = env.alive.copy()
        acts += np.bincount(actions[al], minlength=5)
        inter += hit[al].sum()
        steps += al.sum()
        # gap to the leader in the same lane
        for b in range(env.num_envs):
            for a in range(A):
                if not al[b, a]:
                    continue
                same = (st.lane[b] == st.lane[b, a]) & (st.x[b] > st.x[b, a]) & st.present[b]
                if same.any():
                    gaps.append((st.x[b][same].min() - st.x[b, a]) / max(st.speed[b, a], 1.0))
                speeds.append(st.speed[b, a])
        ep_before = st.episode.copy()
        obs, r, done, info = env.step(actions)
        post = info["post_state"]
        newc = post.crashed[:, :A] & al
        for b, a in zip(*np.nonzero(newc)):
            if ep_before[b] >= episodes:
                continue
            others = np.flatnonzero(post.crashed[b] & ~st.crashed[b])
            others = others[others != a]
            if len(others):
                o = others[np.argmin(np.hypot(post.x[b, others] - post.x[b, a], post.y[b, others] - post.y[b, a]))]
                kind = "AV" if o < A else ("M" if post.is_mission[o] else "HV")
                dx, dy = st.x[b, o] - st.x[b, a], st.y[b, o] - st.y[b, a]
                geo = "side" if abs(dy) > 1.0 else ("front" if dx > 0 else "rear")
            else:
                kind, geo = "none", "?"
            crashes[f"{geo}-{kind}"] += 1
            crash_act[int(actions[b, a])] += 1
            crash_inter += int(hit[b, a])
            crash_minscore.append(float(sc[b, a, actions[b, a]]))
        for b in np.flatnonzero(info["ended"]):
            if ep_before[b] < episodes:
                done_eps.add(int(ep_before[b]))
    names = ["LEFT", "IDLE", "RIGHT", "FASTER", "SLOWER"]
    return {
        "run": run,
        "actions": {n: round(float(v / steps), 3) for n, v in zip(names, acts)},
        "interventions_per_step": round(float(inter / steps), 3),
        "speed_mean": round(float(np.mean(speeds)), 2),
        "time_headway_median_s": round(float(np.median(gaps)), 2),
        "time_headway_lt1s": round(float(np.mean(np.array(gaps) < 1.0)), 3),
        "crash_geometry": dict(crashes),
        "crash_action": {names[k]: v for k, v in crash_act.items()},
        "crash_step_intervened": crash_inter,
        "crash_action_score_mean": round(float(np.mean(crash_minscore)), 2) if crash_minscore else None,
    }


if __name__ == "__main__":
    for run in sys.argv[1:]:
        print(json.dumps(diag(run)), flush=True)
