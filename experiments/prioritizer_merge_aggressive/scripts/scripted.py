"""Upper/lower reference: every AV repeats one meta-action (IDLE, SLOWER, FASTER) on merge/aggressive,
200 episodes on the fast backend; prints crash and mission-failure rates (../results/scripted.txt).
Shows how much the AVs' actions can move MF at all.

    python experiments/prioritizer_merge_aggressive/scripts/scripted.py
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))  # the checkout this script is in

import numpy as np

from socialdrive import traffic

for act in (1, 4, 3):
    sim = traffic.make_simulator(
        "merge", "aggressive", num_envs=50, n_avs=4, n_hvs=18, backend="fast", seed=12345, duration=20.0
    )
    res = []
    for rep in range(4):
        st = sim.reset(12345 + rep)
        done = np.zeros(50, bool)
        got = [None] * 50
        while not done.all():
            st, info = sim.step(np.full((50, 4), act))
            for b, m in enumerate(info.episode_metrics):
                if m is not None and got[b] is None:
                    got[b] = m
            done |= info.terminated | info.truncated
        res += got
    c = np.mean([bool(m.get("crashed", m.get("crash", False))) for m in res])
    mf = np.mean([bool(m["mission_failed"]) for m in res])
    print(traffic.ACTIONS[act] if hasattr(traffic, "ACTIONS") else act, "C", c, "MF", mf, "keys", sorted(res[0])[:12])
