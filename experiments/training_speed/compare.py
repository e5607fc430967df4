"""Training speed, old checkout vs new, measured in one run on one machine (see README.md).

    python experiments/training_speed/compare.py bench --old ../old-checkout [--rounds 2]
    python experiments/training_speed/compare.py curve --old ../old-checkout [--episodes 300]
    python experiments/training_speed/compare.py same --old ../old-checkout [--steps 80]
    python experiments/training_speed/compare.py profile --old ../old-checkout [--seconds 120]
    python experiments/training_speed/compare.py threads
    python experiments/training_speed/compare.py plot

``--old`` / ``--new`` are repository checkouts (``--new`` defaults to the one holding this
script); each measurement runs in a fresh process with ``PYTHONPATH`` set to that checkout.

- ``bench``: for each round, old then new: (1) ``socialdrive bench marl --json`` of that checkout
  (its own figures: the new one's keys are a superset of the old one's) and (2) the same
  learning-phase harness for both (``_steady`` below): 6760e49's standard profile
  (``OLD_STANDARD``) after its pre-fill, the simulator compiled and warmed first, agent
  transitions per CPU-second of ``train`` itself.
  Writes ``results/bench.json``.
- ``curve``: one short training at ``OLD_STANDARD`` (seed 0) per checkout, one after the other;
  copies each run's ``metrics.csv`` to ``results/curve_{old,new}.csv``.
- ``same``: the TD loss of each of the first gradient steps on the same transitions and seeds, old
  (its replay switched to exact float32 stacks) vs new: ``results/same_updates.json`` (and a figure).
- ``profile``: cProfile of a training at ``OLD_STANDARD`` in each checkout (after a warm-up that
  compiles the simulator), cumulative seconds by part: ``results/profile.{json,md}``.
- ``threads``: the learning-phase harness of the new checkout with 1 and 2 torch threads, per
  wall-second and per CPU-second: ``results/threads.json``.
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


def _run_in(checkout: Path, args: list[str], timeout: float, threads: int = 1) -> str:
    env = {**os.environ, "PYTHONPATH": str(checkout), "OMP_NUM_THREADS": str(threads)}
    out = subprocess.run(
        [sys.executable, *args], cwd=checkout, env=env, capture_output=True, text=True, timeout=timeout
    )
    if out.returncode != 0:
        raise RuntimeError(f"{args} in {checkout} failed:\n{out.stderr[-3000:]}")
    return out.stdout


def _harness(name: str, *options) -> list[str]:
    """This script's own subcommand ``name`` (``_steady``, ``_curve`` ...) with ``options``, as the
    arguments ``_run_in`` runs: the harness is this file, the code it measures the checkout's."""
    return [str(Path(__file__).resolve()), name, *map(str, options)]


def _commit(checkout: Path) -> str:
    """The checked-out commit (what the results record instead of a machine path)."""
    out = subprocess.run(["git", "-C", str(checkout), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    dirty = subprocess.run(
        ["git", "-C", str(checkout), "status", "--porcelain", "--untracked-files=no"], capture_output=True, text=True
    ).stdout.strip()
    return (out.stdout.strip() or "unknown") + ("+changes" if dirty else "")


def _last_json(text: str) -> dict:
    return json.loads([line for line in text.splitlines() if line.startswith("{")][-1])


#: The standard profile of 6760e49 (dense layout, 18 HVs, 20 s, the chapter's reward defaults),
#: the settings both checkouts are measured at: the standard profile has since moved to the paper
#: layout, whose episodes end sooner and which 6760e49 cannot drive.
OLD_STANDARD = {
    "scenario": "merge",
    "behavior": "aggressive",
    "n_avs": 4,
    "n_hvs": 18,
    "num_envs": 8,
    "duration": 20.0,
    "buffer_size": 8000,
    "batch_size": 32,
    "lr": 0.0005,
    "gamma": 0.95,
    "target_update": 300,
    "eps_start": 1.0,
    "eps_end": 0.05,
    "eps_decay_episodes": 1200,
    "n_iterations": 50,
    "updates_per_step": 2,
    "seed": 0,
}


def old_standard(**changes):
    """Runs in the measured checkout: ``OLD_STANDARD`` with ``changes`` as a config of that
    checkout (``from_dict``: fields added after 6760e49 take the values its runs had)."""
    from socialdrive.marl.config import from_dict

    return from_dict({**OLD_STANDARD, **changes})


# ---------------------------------------------------------------------------------------------
# The learning-phase harness: the same code for both checkouts (it uses only train())
# ---------------------------------------------------------------------------------------------
def _steady(episodes: int, threads: int = 1) -> dict:
    """Runs in the measured checkout. ``OLD_STANDARD``: the standard learner (batch 32, 2 gradient steps
    per step of 8 episodes x 4 AVs, 128 x 16 grid, full-size network); a pre-fill of 8 episodes
    (one batch) so most of the time is the learning phase; ``episodes`` in all; ``threads`` torch
    threads (the config's ``threads``)."""
    import resource
    import tempfile

    import torch

    torch.set_num_threads(threads)
    from socialdrive.marl.ddqn import train

    def cfg(n):
        return old_standard(
            episodes=n, prefill_episodes=8, checkpoint_seconds=100000, checkpoint_episodes=n, threads=threads
        )

    with tempfile.TemporaryDirectory() as tmp:  # warm-up: compile the simulator's kernels
        train(cfg(8), Path(tmp) / "warm", progress=False, log=lambda m: None)
        t, c = time.perf_counter(), time.process_time()
        s = train(cfg(episodes), Path(tmp) / "run", progress=False, log=lambda m: None)
        wall, cpu = time.perf_counter() - t, time.process_time() - c
    c0 = cfg(episodes)
    return {
        "cpu_s": cpu,
        "wall_s": wall,
        "env_steps": int(s["env_steps"]),
        "grad_steps": int(s["grad_steps"]),
        "agent_transitions_per_cpu_s": s["env_steps"] * c0.to_dict()["num_envs"] * c0.to_dict()["n_avs"] / cpu,
        "grad_steps_per_cpu_s": s["grad_steps"] / cpu,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }


def _losses(steps: int) -> dict:
    """Runs in the measured checkout: the TD loss of each of ``steps`` double-DQN gradient steps
    (standard batch 32, Adam 5e-4, gamma 0.95, 25 % rare, target copied every 30 steps) on the
    same transitions and seeds in both checkouts: 20-step episodes of 32 frame streams of sparse
    VelocityMap-like frames (zeros before each episode's first frame), 640 transitions into a
    600-transition replay. The old replay is switched to its exact float32 path
    (``stacked=False``: whole stacks), so both sample the states the agent saw and the two differ
    only by the order of floating-point sums. (Real training cannot serve here: the dense
    layout's traffic itself changed after 6760e49, so the two checkouts see other states.)"""
    import copy

    import numpy as np
    import torch

    torch.set_num_threads(1)
    import socialdrive.marl.ddqn as ddqn
    from socialdrive.marl.networks import make_q_network

    shape, streams = (5, 10, 16, 128), 32
    data = np.random.default_rng(1)
    rng = np.random.default_rng(2)
    if hasattr(ddqn, "ReplayBuffer"):  # 6760e49
        buf = ddqn.ReplayBuffer(600, shape, False, rng)
        add = buf.add
    else:
        from socialdrive.marl.replay import make_replay

        buf = make_replay(600, shape, True, rng)
        add = lambda *a: buf.add(*a, np.arange(streams))  # noqa: E731
    stacks = np.zeros((streams, *shape), dtype=np.float32)
    for step in range(20):
        frame = data.random((streams, shape[0], 1, *shape[2:]), dtype=np.float32)
        frame *= data.random(frame.shape) < 0.1
        nxt = np.concatenate([stacks[:, :, 1:], frame], axis=2)
        add(
            stacks,
            data.integers(0, 5, streams),
            data.random(streams),
            nxt,
            data.random(streams) < 0.05,
            data.random(streams) < 0.1,
        )
        stacks = nxt
    torch.manual_seed(0)
    online = make_q_network("conv3d", shape)
    target = copy.deepcopy(online)
    opt = torch.optim.Adam(online.parameters(), lr=5e-4)
    record = []
    for k in range(steps):
        loss = ddqn.td_loss(online, target, buf.sample(32, 0.25), 0.95)
        opt.zero_grad()
        loss.backward()
        opt.step()
        record.append(float(loss))
        if (k + 1) % 30 == 0:
            target.load_state_dict(online.state_dict())
    return {"losses": record}


def same(old: Path, new: Path, steps: int) -> dict:
    """Loss of each gradient step, old (float32 replay) vs new, on the same transitions."""
    import numpy as np

    harness = _harness("_losses", "--steps", steps)
    a = np.array(_last_json(_run_in(old, harness, 3000))["losses"])
    b = np.array(_last_json(_run_in(new, harness, 3000))["losses"])
    n = min(len(a), len(b))
    rel = np.abs(a[:n] - b[:n]) / np.maximum(np.abs(a[:n]), 1e-12)
    apart = np.flatnonzero(rel > 1e-3)
    out = {
        "grad_steps": [len(a), len(b)],
        "max_rel_diff": float(rel.max()) if n else None,
        "first_step_rel_diff_over_1e-3": int(apart[0]) if len(apart) else None,
        "old": a.tolist(),
        "new": b.tolist(),
    }
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "same_updates.json").write_text(json.dumps(out, indent=1) + "\n")
    print({k: v for k, v in out.items() if k not in ("old", "new")})
    return out


def bench(old: Path, new: Path, rounds: int, episodes: int) -> dict:
    from tqdm import tqdm

    harness = _harness("_steady", "--episodes", episodes)
    out: dict = {"old": _commit(old), "new": _commit(new), "rounds": []}
    bar = tqdm(total=4 * rounds, desc="bench", unit="run")
    for _ in range(rounds):
        r = {}
        for name, checkout in (("old", old), ("new", new)):
            r[f"{name}_bench"] = _last_json(
                _run_in(
                    checkout,
                    [
                        "-m",
                        "socialdrive"
                        if (checkout / "socialdrive" / "__main__.py").exists()
                        else "socialdrive.reports.cli",
                        "bench",
                        "marl",
                        "--json",
                    ],
                    3000,
                )
            )
            bar.update(1)
            r[f"{name}_steady"] = _last_json(_run_in(checkout, harness, 3000))
            bar.update(1)
        out["rounds"].append(r)
    bar.close()
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "bench.json").write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
    return out


def threads(new: Path, episodes: int, counts=(1, 2)) -> dict:
    """The learning-phase harness of the new checkout with 1 and 2 torch threads: agent transitions
    per wall-second and per CPU-second. Writes ``results/threads.json``."""
    out: dict = {"new": _commit(new), "runs": {}}
    for n in counts:
        r = _last_json(_run_in(new, _harness("_steady", "--episodes", episodes, "--threads", n), 3000, threads=n))
        r["agent_transitions_per_wall_s"] = r["agent_transitions_per_cpu_s"] * r["cpu_s"] / r["wall_s"]
        out["runs"][str(n)] = r
        print(
            f"{n} thread(s): {r['agent_transitions_per_wall_s']:.0f} agent transitions per wall-second, "
            f"{r['agent_transitions_per_cpu_s']:.0f} per CPU-second"
        )
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "threads.json").write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
    return out


def _curve(episodes: int, out: str) -> dict:
    """Runs in the measured checkout: one training at ``OLD_STANDARD`` (seed 0) of ``episodes``
    episodes into the run folder ``out``."""
    import torch

    torch.set_num_threads(1)
    from socialdrive.marl.ddqn import train

    t = time.process_time()
    s = train(old_standard(episodes=episodes), Path(out), progress=False, log=lambda m: None)
    return {"cpu_s": time.process_time() - t, "env_steps": int(s["env_steps"]), "grad_steps": int(s["grad_steps"])}


def curve(old: Path, new: Path, episodes: int, work: Path) -> None:
    RESULTS.mkdir(exist_ok=True)
    for name, checkout in (("new", new), ("old", old)):
        run = work / f"curve_{name}"
        if run.exists():
            shutil.rmtree(run)
        r = _last_json(_run_in(checkout, _harness("_curve", "--episodes", episodes, "--out", run), 7200))
        shutil.copy(run / "metrics.csv", RESULTS / f"curve_{name}.csv")
        print(
            f"{name}: {episodes} episodes, {r['env_steps']} env steps, {r['grad_steps']} gradient steps "
            f"in {r['cpu_s']:.0f} CPU-s"
        )


# ---------------------------------------------------------------------------------------------
# Where the time goes: cProfile of a training at OLD_STANDARD, summed by part
# ---------------------------------------------------------------------------------------------
#: part -> (file suffix, function) whose cumulative time it is; a tuple of suffixes where the
#: module moved between the two checkouts
PARTS = {
    "simulator step": (("traffic/fast.py", "traffic/fast/simulator.py"), "step"),
    "VelocityMap rendering": ("marl/velocity_map.py", "render"),
    "frame stack push": ("marl/velocity_map.py", "push"),
    "reward": ("marl/reward.py", "svo_reward"),
    "env.step in all": ("marl/env.py", "step"),
    "inference (acting)": ("marl/ddqn.py", "q_values"),
    "prioritizer": ("marl/safety.py", "prioritize_agents"),
    "loss: 3 forward passes": ("marl/ddqn.py", "td_loss"),
    "backward": ("torch/_tensor.py", "backward"),
    "optimiser step": ("torch/optim/adam.py", "step"),
    "replay sampling": ("sample",),
    "replay storing": ("add",),
    "checkpoints + learning-curve figure": ("marl/ddqn.py", "checkpoint"),
    "tensorboard": ("tensorboard/writer.py", "add_scalar"),
    "numba compilation": ("numba/core/dispatcher.py", "_compile_for_args"),
}


def _profile(seconds: int, out: str) -> dict:
    """Runs in the measured checkout: cProfile of ``seconds`` of a training at ``OLD_STANDARD`` (a
    pre-fill of 8 episodes, then learning), after a warm-up that compiles the simulator."""
    import cProfile
    import signal
    import tempfile

    import torch

    torch.set_num_threads(1)
    from socialdrive.marl.ddqn import train

    class Stop(Exception):
        pass

    def stop(*_):
        raise Stop()

    def cfg(n):
        return old_standard(episodes=n, prefill_episodes=8, checkpoint_seconds=60, checkpoint_episodes=50)

    prof = cProfile.Profile()
    with tempfile.TemporaryDirectory() as tmp:
        train(cfg(8), Path(tmp) / "warm", progress=False, log=lambda m: None)
        signal.signal(signal.SIGALRM, stop)
        signal.alarm(seconds)
        prof.enable()
        try:
            train(cfg(100000), Path(tmp) / "run", progress=False, log=lambda m: None)
        except Stop:
            pass
        prof.disable()
    prof.dump_stats(out)
    return _parts(out)


def _parts(prof_file: str) -> dict:
    """Cumulative seconds of each of ``PARTS`` in a saved cProfile, with its env and gradient steps."""
    import pstats

    st = pstats.Stats(prof_file).stats
    total = sum(v[2] for v in st.values())

    def cum(key):
        if len(key) == 1:  # replay methods: in marl/ddqn.py before, marl/replay.py after
            return sum(
                v[3] for k, v in st.items() if k[2] == key[0] and ("marl/ddqn.py" in k[0] or "marl/replay.py" in k[0])
            )
        files = key[0] if isinstance(key[0], tuple) else (key[0],)
        return sum(v[3] for k, v in st.items() if k[0].endswith(files) and k[2] == key[1])

    steps = sum(v[0] for k, v in st.items() if k[0].endswith("marl/env.py") and k[2] == "step")
    upd = sum(v[0] for k, v in st.items() if k[0].endswith("torch/_tensor.py") and k[2] == "backward")
    return {
        "profiled_s": total,
        "env_steps": int(steps),
        "grad_steps": int(upd),
        "parts_s": {name: cum(key) for name, key in PARTS.items()},
    }


def profile(checkouts: dict, seconds: int) -> None:
    RESULTS.mkdir(exist_ok=True)
    for name, checkout in checkouts.items():
        _run_in(
            checkout,
            _harness("_profile", "--seconds", seconds, "--out", RESULTS / f"profile_{name}.prof"),
            seconds + 900,
        )
    profile_table(list(checkouts))


def profile_table(names) -> None:
    """``results/profile.{json,md}`` from the saved ``results/profile_NAME.prof`` files."""
    res = {name: _parts(str(RESULTS / f"profile_{name}.prof")) for name in names}
    (RESULTS / "profile.json").write_text(json.dumps(res, indent=1, sort_keys=True) + "\n")
    lines = ["| part | " + " | ".join(f"{n}: s (ms per env step)" for n in res) + " |", "|---|" + "---|" * len(res)]
    for part in PARTS:
        cells = [
            f"{r['parts_s'][part]:.1f} ({1e3 * r['parts_s'][part] / max(1, r['env_steps']):.1f})" for r in res.values()
        ]
        lines.append(f"| {part} | " + " | ".join(cells) + " |")
    lines.append(
        "| profiled in all | "
        + " | ".join(
            f"{r['profiled_s']:.1f} s, {r['env_steps']} env steps, {r['grad_steps']} gradient steps"
            for r in res.values()
        )
        + " |"
    )
    (RESULTS / "profile.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


# ---------------------------------------------------------------------------------------------
# Figures
# ---------------------------------------------------------------------------------------------
def _rolling(v, w):
    import numpy as np

    v = np.asarray(v, dtype=float)
    return np.convolve(v, np.ones(w) / w, mode="valid")


def _save(fig, path: Path) -> None:
    """Lay ``fig`` out, write it to ``path`` (atomically, 110 dpi) and close it."""
    from socialdrive.reports.figures import save_figure

    fig.tight_layout()
    save_figure(fig, path, dpi=110, tight=False)


def plot() -> None:
    import csv

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    if (RESULTS / "bench.json").is_file():
        b = json.loads((RESULTS / "bench.json").read_text())
        keys = [
            ("bench", "train_agent_transitions_per_s", "each bench marl's own figure\n(other traffic and method)"),
            ("steady", "agent_transitions_per_cpu_s", "learning phase, same settings:\nagent transitions per CPU-s"),
            ("bench", "forward_ms_conv3d_128x16", "Conv3D forward per agent,\nbatch 1 [ms]"),
            ("bench", "peak_rss_mb", "bench marl: peak memory,\nfull replay [MB]"),
        ]
        fig, axes = plt.subplots(1, len(keys), figsize=(3.2 * len(keys), 3.2))
        for ax, (part, key, label) in zip(axes, keys):
            vals = {n: [r[f"{n}_{part}"][key] for r in b["rounds"]] for n in ("old", "new")}
            for i, n in enumerate(("old", "new")):
                ax.bar(i, np.mean(vals[n]), color=("0.6", "C0")[i])
                ax.plot([i] * len(vals[n]), vals[n], "k.", ms=5)
            ax.set_xticks([0, 1], ["old\n6760e49", "new"])
            ax.set_title(label, fontsize=9)
            if part == "steady":  # the target and what the networks' multiply-adds allow at all
                ax.axhline(3 * np.mean(vals["old"]), color="C3", ls="--", lw=1, label="3x old (target)")
                bound = [r["new_bench"].get("train_agent_transitions_per_s_bound") for r in b["rounds"]]
                if all(bound):
                    ax.axhline(
                        np.mean(bound), color="k", ls=":", lw=1, label="networks alone at the\nmatrix-product peak"
                    )
                ax.legend(fontsize=7, loc="center")
        fig.suptitle("old vs new in one run, one CPU thread (dots: rounds)", fontsize=9)
        _save(fig, RESULTS / "bench.png")
    if (RESULTS / "same_updates.json").is_file():
        d = json.loads((RESULTS / "same_updates.json").read_text())
        a, b = np.array(d["old"]), np.array(d["new"])
        n = min(len(a), len(b))
        fig, axes = plt.subplots(2, 1, figsize=(7, 4.5), sharex=True)
        axes[0].plot(a, "-", color="0.5", lw=2.5, label="old (float32 replay)")
        axes[0].plot(b, "-", color="C0", lw=1, label="new")
        axes[0].set_ylabel("TD loss", fontsize=8)
        axes[0].legend(fontsize=8)
        rel = np.abs(a[:n] - b[:n]) / np.maximum(np.abs(a[:n]), 1e-12)
        axes[1].semilogy(np.maximum(rel, 1e-12), ".", ms=3)
        axes[1].set_ylabel("|old - new| / |old|", fontsize=8)
        axes[1].set_xlabel("gradient step (the same transitions and seeds in both)")
        _save(fig, RESULTS / "same_updates.png")
    curves = {n: RESULTS / f"curve_{n}.csv" for n in ("old", "new")}
    if all(p.is_file() for p in curves.values()):
        fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
        for n, p in curves.items():
            rows = list(csv.DictReader(open(p)))
            ep = np.array([int(r["episode"]) for r in rows])
            for ax, key, label in zip(
                axes, ("return", "crashed", "loss"), ("mean return per AV", "crash rate", "TD loss (per episode)")
            ):
                v = np.array([float(r[key]) for r in rows])
                ok = np.isfinite(v)
                w = 20
                ax.plot(ep[ok], v[ok], ".", ms=2, alpha=0.3, color="0.5" if n == "old" else "C0")
                if ok.sum() >= w:
                    ax.plot(
                        ep[ok][w - 1 :],
                        _rolling(v[ok], w),
                        "-",
                        color="0.3" if n == "old" else "C0",
                        label=f"{n} (rolling mean of 20)",
                    )
                ax.set_ylabel(label, fontsize=8)
        axes[0].legend(fontsize=8)
        axes[-1].set_xlabel("training episode (6760e49's standard settings, seed 0)")
        _save(fig, RESULTS / "learning_curve.png")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)

    def old_vs_new(name):  # the commands that compare two checkouts
        s = sub.add_parser(name)
        s.add_argument("--old", type=Path, required=True, help="checkout of the old commit")
        s.add_argument("--new", type=Path, default=NEW_DEFAULT, help="checkout of the new code (default: this one)")
        return s

    s = old_vs_new("bench")
    s.add_argument("--rounds", type=int, default=2)
    s.add_argument("--episodes", type=int, default=24, help="episodes of the learning-phase harness")
    s = old_vs_new("curve")
    s.add_argument("--episodes", type=int, default=300)
    s.add_argument("--work", type=Path, default=RESULTS / "runs", help="run folders (not committed)")
    old_vs_new("same").add_argument("--steps", type=int, default=80)
    sub.add_parser("_losses").add_argument("--steps", type=int, default=80)
    old_vs_new("profile").add_argument("--seconds", type=int, default=120)
    sub.add_parser("plot")
    hp = sub.add_parser("_profile")
    hp.add_argument("--seconds", type=int, default=120)
    hp.add_argument("--out", default="train.prof")
    hs = sub.add_parser("_steady")
    hs.add_argument("--episodes", type=int, default=24)
    hs.add_argument("--threads", type=int, default=1)
    st = sub.add_parser("threads")
    st.add_argument("--new", type=Path, default=NEW_DEFAULT, help="checkout of the new code (default: this one)")
    st.add_argument("--episodes", type=int, default=24)
    hc = sub.add_parser("_curve")
    hc.add_argument("--episodes", type=int, default=300)
    hc.add_argument("--out", required=True)
    a = p.parse_args(argv)
    if a.cmd == "_steady":
        print(json.dumps(_steady(a.episodes, a.threads)))
    elif a.cmd == "threads":
        threads(a.new.resolve(), a.episodes)
    elif a.cmd == "_curve":
        print(json.dumps(_curve(a.episodes, a.out)))
    elif a.cmd == "_losses":
        print(json.dumps(_losses(a.steps)))
    elif a.cmd == "same":
        same(a.old.resolve(), a.new.resolve(), a.steps)
    elif a.cmd == "_profile":
        print(json.dumps(_profile(a.seconds, a.out)))
    elif a.cmd == "profile":
        profile({"old": a.old.resolve(), "new": a.new.resolve()}, a.seconds)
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
