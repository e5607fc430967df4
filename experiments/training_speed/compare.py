"""Training speed, old checkout vs new, measured in one run on one machine (see README.md).

    python experiments/training_speed/compare.py bench --old ../old-checkout [--rounds 2]
    python experiments/training_speed/compare.py curve --old ../old-checkout [--episodes 300]
    python experiments/training_speed/compare.py plot

``--old`` / ``--new`` are repository checkouts (``--new`` defaults to the one holding this
script); each measurement runs in a fresh process with ``PYTHONPATH`` set to that checkout.

- ``bench``: for each round, old then new: (1) ``socialdrive bench marl --json`` of that checkout
  (its own figures: the new one's keys are a superset of the old one's) and (2) the same
  learning-phase harness for both (``_steady`` below): the standard profile after its pre-fill,
  the simulator compiled and warmed first, agent transitions per CPU-second of ``train`` itself.
  Writes ``results/bench.json``.
- ``curve``: one short standard training (seed 0) per checkout, one after the other; copies each
  run's ``metrics.csv`` to ``results/curve_{old,new}.csv``.
- ``plot``: ``results/bench.png`` and ``results/learning_curve.png`` from those files.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
NEW_DEFAULT = HERE.parent.parent


def _run_in(checkout: Path, args: list[str], timeout: float) -> str:
    env = {**os.environ, "PYTHONPATH": str(checkout), "OMP_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, *args], cwd=checkout, env=env, capture_output=True, text=True,
                         timeout=timeout)
    if out.returncode != 0:
        raise RuntimeError(f"{args} in {checkout} failed:\n{out.stderr[-3000:]}")
    return out.stdout


def _last_json(text: str) -> dict:
    return json.loads([line for line in text.splitlines() if line.startswith("{")][-1])


# ---------------------------------------------------------------------------------------------
# The learning-phase harness: the same code for both checkouts (it uses only train())
# ---------------------------------------------------------------------------------------------
def _steady(episodes: int) -> dict:
    """Runs in the measured checkout. The standard profile's learner (batch 32, 2 gradient steps
    per step of 8 episodes x 4 AVs, 128 x 16 grid, full-size network); a pre-fill of 8 episodes
    (one batch) so most of the time is the learning phase; ``episodes`` in all."""
    import resource
    import tempfile

    import torch
    torch.set_num_threads(1)
    from marl.config import load_config
    from marl.ddqn import train

    def cfg(n):
        return load_config(profile="standard", overrides=[f"episodes={n}", "prefill_episodes=8",
                                                           "checkpoint_seconds=100000", f"checkpoint_episodes={n}"])
    with tempfile.TemporaryDirectory() as tmp:          # warm-up: compile the simulator's kernels
        train(cfg(8), Path(tmp) / "warm", progress=False, log=lambda m: None)
        t, c = time.perf_counter(), time.process_time()
        s = train(cfg(episodes), Path(tmp) / "run", progress=False, log=lambda m: None)
        wall, cpu = time.perf_counter() - t, time.process_time() - c
    c0 = cfg(episodes)
    return {"cpu_s": cpu, "wall_s": wall, "env_steps": int(s["env_steps"]), "grad_steps": int(s["grad_steps"]),
            "agent_transitions_per_cpu_s": s["env_steps"] * c0.num_envs * c0.n_avs / cpu,
            "grad_steps_per_cpu_s": s["grad_steps"] / cpu,
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def bench(old: Path, new: Path, rounds: int, episodes: int) -> dict:
    from tqdm import tqdm

    harness = [str(Path(__file__).resolve()), "_steady", "--episodes", str(episodes)]
    out: dict = {"old": str(old), "new": str(new), "rounds": []}
    bar = tqdm(total=4 * rounds, desc="bench", unit="run")
    for _ in range(rounds):
        r = {}
        for name, checkout in (("old", old), ("new", new)):
            r[f"{name}_bench"] = _last_json(_run_in(checkout, ["-m", "reports.cli", "bench", "marl", "--json"], 3000))
            bar.update(1)
            r[f"{name}_steady"] = _last_json(_run_in(checkout, harness, 3000))
            bar.update(1)
        out["rounds"].append(r)
    bar.close()
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "bench.json").write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
    return out


def curve(old: Path, new: Path, episodes: int, work: Path) -> None:
    RESULTS.mkdir(exist_ok=True)
    for name, checkout in (("new", new), ("old", old)):
        run = work / f"curve_{name}"
        t = time.process_time()
        subprocess.run([sys.executable, "-m", "reports.cli", "train", "--profile", "standard",
                        "--set", f"episodes={episodes}", "--set", "seed=0", "--out", str(run)], cwd=checkout,
                       env={**os.environ, "PYTHONPATH": str(checkout), "OMP_NUM_THREADS": "1"}, check=True)
        shutil.copy(run / "metrics.csv", RESULTS / f"curve_{name}.csv")
        print(f"{name}: {episodes} episodes in {time.process_time() - t:.0f} s (children's CPU not counted)")


# ---------------------------------------------------------------------------------------------
# Figures
# ---------------------------------------------------------------------------------------------
def _rolling(v, w):
    import numpy as np
    v = np.asarray(v, dtype=float)
    return np.convolve(v, np.ones(w) / w, mode="valid")


def plot() -> None:
    import csv

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    if (RESULTS / "bench.json").is_file():
        b = json.loads((RESULTS / "bench.json").read_text())
        keys = [("bench", "train_agent_transitions_per_s", "bench marl: agent transitions\nper CPU-s"),
                ("steady", "agent_transitions_per_cpu_s", "learning phase: agent\ntransitions per CPU-s"),
                ("bench", "forward_ms_conv3d_128x16", "Conv3D forward per agent,\nbatch 1 [ms]"),
                ("bench", "peak_rss_mb", "bench marl: peak memory,\nfull replay [MB]")]
        fig, axes = plt.subplots(1, len(keys), figsize=(3.2 * len(keys), 3.2))
        for ax, (part, key, label) in zip(axes, keys):
            vals = {n: [r[f"{n}_{part}"][key] for r in b["rounds"]] for n in ("old", "new")}
            for i, n in enumerate(("old", "new")):
                ax.bar(i, np.mean(vals[n]), color=("0.6", "C0")[i])
                ax.plot([i] * len(vals[n]), vals[n], "k.", ms=5)
            ax.set_xticks([0, 1], ["old\n6760e49", "new"])
            ax.set_title(label, fontsize=9)
        fig.suptitle("old vs new in one run, one CPU thread (dots: rounds)", fontsize=9)
        fig.tight_layout()
        fig.savefig(RESULTS / "bench.png", dpi=110)
        plt.close(fig)
    curves = {n: RESULTS / f"curve_{n}.csv" for n in ("old", "new")}
    if all(p.is_file() for p in curves.values()):
        fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
        for n, p in curves.items():
            rows = list(csv.DictReader(open(p)))
            ep = np.array([int(r["episode"]) for r in rows])
            for ax, key, label in zip(axes, ("return", "crashed", "loss"),
                                      ("mean return per AV", "crash rate", "TD loss (per episode)")):
                v = np.array([float(r[key]) for r in rows])
                ok = np.isfinite(v)
                w = 20
                ax.plot(ep[ok], v[ok], ".", ms=2, alpha=0.3, color="0.5" if n == "old" else "C0")
                if ok.sum() >= w:
                    ax.plot(ep[ok][w - 1:], _rolling(v[ok], w), "-", color="0.3" if n == "old" else "C0",
                            label=f"{n} (rolling mean of 20)")
                ax.set_ylabel(label, fontsize=8)
        axes[0].legend(fontsize=8)
        axes[-1].set_xlabel("training episode (standard profile, seed 0)")
        fig.tight_layout()
        fig.savefig(RESULTS / "learning_curve.png", dpi=110)
        plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    for name in ("bench", "curve"):
        s = sub.add_parser(name)
        s.add_argument("--old", type=Path, required=True, help="checkout of the old commit")
        s.add_argument("--new", type=Path, default=NEW_DEFAULT, help="checkout of the new code (default: this one)")
        if name == "bench":
            s.add_argument("--rounds", type=int, default=2)
            s.add_argument("--episodes", type=int, default=24, help="episodes of the learning-phase harness")
        else:
            s.add_argument("--episodes", type=int, default=300)
            s.add_argument("--work", type=Path, default=RESULTS / "runs", help="run folders (not committed)")
    sub.add_parser("plot")
    h = sub.add_parser("_steady")
    h.add_argument("--episodes", type=int, default=24)
    a = p.parse_args(argv)
    if a.cmd == "_steady":
        print(json.dumps(_steady(a.episodes)))
    elif a.cmd == "bench":
        bench(a.old.resolve(), a.new.resolve(), a.rounds, a.episodes)
        plot()
    elif a.cmd == "curve":
        curve(a.old.resolve(), a.new.resolve(), a.episodes, a.work.resolve())
        plot()
    else:
        plot()
    return 0


if __name__ == "__main__":
    sys.exit(main())
