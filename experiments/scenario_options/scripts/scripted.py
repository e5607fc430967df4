"""Fixed-behaviour AVs on merge (fast backend): the figures on the AV speed grid and on the
urgent merge (../results/scripted_grid.txt, ../results/scripted_urgent.txt). Prints C and MF per case.

  python experiments/scenario_options/scripts/scripted.py grid     # every AV always SLOWER / IDLE, 50 episodes
  python experiments/scenario_options/scripts/scripted.py urgent   # IDM autopilot AVs, 200 episodes, urgent merge off / on
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))  # the checkout this script is in

import numpy as np

from socialdrive.traffic import make_simulator
from socialdrive.traffic.metrics import summarize


def run(behavior, episodes, action=None, **options):
    sim = make_simulator(
        "merge", behavior, num_envs=50, n_avs=4, n_hvs=18, seed=12345, backend="fast", duration=20.0, **options
    )
    state, done = sim.reset(12345), {}
    while len(done) < episodes:
        episode = state.episode.copy()
        state, info = sim.step(None if action is None else np.full((50, 4), action))
        for b, m in enumerate(info.episode_metrics):
            if m is not None and episode[b] < episodes:
                done[int(episode[b])] = m
    s = summarize([done[k] for k in sorted(done)])
    return f"C {100 * s['crash_rate']:.1f} % MF {100 * s['mission_failure_rate']:.1f} % ({s['episodes']} episodes)"


if __name__ == "__main__":
    what = sys.argv[1] if len(sys.argv) > 1 else "grid"
    if what == "grid":
        for grid in ((20, 25, 30), (0, 5, 10, 15, 20, 25, 30)):
            for behavior in ("conservative", "aggressive"):
                for name, action in (("SLOWER", 4), ("IDLE", 1)):
                    print(
                        f"av_target_speeds={grid} {behavior:12s} always {name:6s}:",
                        run(behavior, 50, action, av_target_speeds=grid),
                    )
    else:
        for d, b in ((0.0, 12.0), (60.0, 30.0)):
            print(
                f"IDM autopilot AVs, aggressive HVs, urgent_merge_distance={d:g} urgent_merge_braking={b:g}:",
                run("aggressive", 200, None, urgent_merge_distance=d, urgent_merge_braking=b),
            )
