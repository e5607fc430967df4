"""Per-episode sums of the SVO reward terms under random meta-actions (merge/aggressive),
for the reward settings compared here. Prints the mean per AV-episode of each term
(../results/reward_scale.txt).

    python experiments/prioritizer_merge_aggressive/scripts/reward_scale.py
"""

import dataclasses
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))  # the checkout this script is in

import numpy as np

from socialdrive.marl.config import load_config
from socialdrive.marl.env import BatchedMARLEnv
from socialdrive.marl.reward import svo_reward

cfg = load_config(profile="standard", overrides=["backend=fast", "num_envs=8"])
env = BatchedMARLEnv(cfg)
rng = np.random.default_rng(0)
pairs = []
for ep in range(2):
    env.reset(seed=ep)
    for t in range(20):
        prev = env.state
        a = rng.integers(0, 5, (env.num_envs, env.n_agents))
        _, _, _, info = env.step(a)
        pairs.append((prev, info["post_state"], info["alive"]))
settings = {
    "standard (mu=1,W=10,wM=100)": dict(),
    "mu=0,wM=100": dict(mu=0.0),
    "mu=0,wM=100,W=1": dict(mu=0.0, w_hv=1.0, w_av=1.0),
    "mu=0,wM=200,W=2": dict(mu=0.0, w_hv=2.0, w_av=2.0, mission_weight=200.0),
}
for name, kw in settings.items():
    svo = dataclasses.replace(env.svo, **kw)
    tot = {}
    for prev, post, alive in pairs:
        t = svo_reward(prev, post, svo, env.vm, env.agents_index)
        svo0 = dataclasses.replace(svo, mission_weight=0.0)
        t0 = svo_reward(prev, post, svo0, env.vm, env.agents_index)
        parts = {
            "ego": t["ego"],
            "social_speed_crash": t0["coop"] + t0["symp"],
            "social_mission": (t["coop"] + t["symp"]) - (t0["coop"] + t0["symp"]),
        }
        for k, v in parts.items():
            tot[k] = tot.get(k, 0.0) + np.where(alive, v, 0).sum()
    n = 2 * env.num_envs * env.n_agents
    print(name, {k: round(v / n, 2) for k, v in tot.items()})
