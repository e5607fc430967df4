"""What the authors' reward pays scripted AVs on the paper merge (aggressive HVs): the mean
return per AV (standard profile: the authors' reward and termination, normalised per step onto
[0, 1]) of idle, guide and slower AVs, AV_S and AV_E, with the mission outcome. Does the reward
prefer the guide AV, the only policy that opens this merge?

    python experiments/paper_layout/scripted_returns.py [--episodes 50] [--set mission_weight=30 ...]

Runs from any checkout: it imports the packages of the checkout it is in.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))

from socialdrive.marl.config import load_config  # noqa: E402
from socialdrive.marl.env import BatchedMARLEnv  # noqa: E402
from socialdrive.traffic.av_policies import policy_actions  # noqa: E402

POLICIES = ("idle", "guide", "slower")


def returns(mode: str, policy: str, episodes: int, overrides=()) -> dict:
    """Episodes 0..episodes-1 of seed 5, all at once: the mean undiscounted return of each AV,
    C and MF."""
    cfg = load_config(profile="standard", overrides=[f"mode={mode}", f"num_envs={episodes}", "seed=5", *overrides])
    env = BatchedMARLEnv(cfg, backend="fast")
    env.reset(seed=5)
    ret = np.zeros((episodes, cfg.scenario_options.n_avs))
    over = np.zeros(episodes, dtype=bool)
    metrics = [None] * episodes
    while not over.all():
        _, reward, _, info = env.step(policy_actions(policy, env.state))
        ret[~over] += (reward * info["alive"])[~over]
        for b in np.flatnonzero(info["ended"] & ~over):
            metrics[b] = info["episode_metrics"][b]
        over |= info["ended"]
    env.close()
    return {
        "mode": mode,
        "policy": policy,
        "episodes": episodes,
        "overrides": list(overrides),
        "return_per_av": ret.mean(axis=0).round(3).tolist(),
        "return_mean": round(float(ret.mean()), 3),
        "crash_rate": float(np.mean([m["crashed"] for m in metrics])),
        "mission_failure_rate": float(np.mean([m["mission_failed"] for m in metrics])),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--out", default=None, help="write the rows as JSON here")
    args = ap.parse_args(argv)
    rows = [returns(mode, policy, args.episodes, args.overrides) for mode in ("AV_S", "AV_E") for policy in POLICIES]
    for r in rows:
        print(
            f"{r['mode']:5} {r['policy']:7} return per AV {r['return_per_av']}  mean {r['return_mean']:6.2f}  "
            f"C {100 * r['crash_rate']:5.1f} %  MF {100 * r['mission_failure_rate']:5.1f} %"
        )
    if args.out:
        Path(args.out).write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
