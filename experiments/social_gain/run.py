"""AV_S vs AV_E on merge with aggressive HVs, over training seeds, under four traffic conditions.

Does the altruists' social gain depend on the start distribution and on the failure physics?
Conditions (``CONDITIONS``): the authors' ``platoon`` start and ``mixed`` traffic (AVs among the
HVs, 8-14 HVs per episode), each with the authors' speed floor (10 m/s: a boxed-in merger hits
the lane end, a crash) and without it (0: it waits there). Each network trains for ``--episodes``
on the standard profile (the authors' reward and termination), then plays ``--eval-episodes``
greedy episodes in its own condition; one row per episode goes to
``results/episodes/NAME.parquet``, the summary to ``results/evals/NAME.json`` and the network
(``config.json``, ``model.pt``, ``metrics.csv``: the learning curve) to ``results/networks/NAME/``.

Resumable: every training resumes from its last checkpoint, finished evaluations are skipped.
``--worker K --workers W`` runs every W-th job (two processes on two cores). Runs live under
``runs/social_gain/`` of the checkout it runs in.

    python experiments/social_gain/run.py --seeds 0 1 2 3 4 --worker 0 --workers 2
    python experiments/social_gain/run.py --seeds 0 1 2 3 4 --worker 1 --workers 2
    python experiments/social_gain/table.py          # the tables and figures from what is done
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
RESULTS = HERE / "results"
#: name -> train-time overrides (flat config keys).
CONDITIONS = {
    "platoon_floor10": {"traffic": "platoon", "speed_floor": 10.0},
    "mixed_floor0": {"traffic": "mixed", "n_hvs": "8-14", "speed_floor": 0.0},
    "mixed_floor10": {"traffic": "mixed", "n_hvs": "8-14", "speed_floor": 10.0},
    "platoon_floor0": {"traffic": "platoon", "speed_floor": 0.0},
}
MODES = ("AV_S", "AV_E")
EVAL_SEED = 10000


def jobs(seeds, conditions, modes):
    """Seed-major, so that what is done at any time covers every condition evenly."""
    for seed in seeds:
        for cond in conditions:
            for mode in modes:
                yield cond, mode, seed


def name_of(cond: str, mode: str, seed: int) -> str:
    return f"{cond}_{mode}_s{seed}"


def run_job(cond: str, mode: str, seed: int, episodes: int, eval_episodes: int) -> None:
    name = name_of(cond, mode, seed)
    run = ROOT / "runs" / "social_gain" / name
    sets = {"mode": mode, "seed": seed, "episodes": episodes, "threads": 1, **CONDITIONS[cond]}
    cmd = [sys.executable, "-m", "socialdrive", "train", "--profile", "standard", "--out", str(run), "--no-progress"]
    for k, v in sets.items():
        cmd += ["--set", f"{k}={v}"]
    summary_path = RESULTS / "evals" / f"{name}.json"
    if summary_path.is_file():  # done (its network ships in results/networks): a fresh checkout skips it
        return
    t0 = time.time()
    subprocess.run(cmd, check=True, cwd=ROOT)
    from socialdrive.marl.evaluate import evaluate
    from socialdrive.traffic.atomic import atomic_json

    (RESULTS / "episodes").mkdir(parents=True, exist_ok=True)
    summary = evaluate(
        run,
        episodes=eval_episodes,
        seed=EVAL_SEED,
        num_envs=100,
        backend="fast",
        episodes_out=str(RESULTS / "episodes" / f"{name}.parquet"),
    )
    summary.update(
        {
            "condition": cond,
            "mode": mode,
            "train_seed": seed,
            "train_episodes": episodes,
            "checkpoint": f"runs/social_gain/{name}",
            "wall_s_this_call": round(time.time() - t0, 1),
        }
    )
    # The network ships with its results (about 0.3 MB): evaluate --checkpoint loads it.
    net = RESULTS / "networks" / name
    net.mkdir(parents=True, exist_ok=True)
    for f in ("config.json", "model.pt", "metrics.csv"):
        shutil.copyfile(run / f, net / f)
    atomic_json(summary, summary_path)
    print(
        f"{name}: C {100 * summary['crash_rate']:.1f} % MF {100 * summary['mission_failure_rate']:.1f} % "
        f"DT {summary['distance_travelled_av']:.0f} m",
        flush=True,
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--conditions", nargs="+", default=list(CONDITIONS), choices=list(CONDITIONS))
    ap.add_argument("--modes", nargs="+", default=list(MODES), choices=list(MODES))
    ap.add_argument("--episodes", type=int, default=1000, help="training episodes per network (default 1000)")
    ap.add_argument("--eval-episodes", type=int, default=500, help="greedy evaluation episodes (default 500)")
    ap.add_argument("--worker", type=int, default=0)
    ap.add_argument("--workers", type=int, default=1)
    args = ap.parse_args(argv)
    if not 0 <= args.worker < args.workers:
        print(f"run.py: --worker must be in 0..{args.workers - 1}", file=sys.stderr)
        return 2
    todo = list(jobs(args.seeds, args.conditions, args.modes))[args.worker :: args.workers]
    for k, (cond, mode, seed) in enumerate(todo):
        print(f"[{k + 1}/{len(todo)}] {name_of(cond, mode, seed)}", flush=True)
        run_job(cond, mode, seed, args.episodes, args.eval_episodes)
    return 0


if __name__ == "__main__":
    sys.exit(main())
