"""``socialdrive bench marl``: the learner's speed and memory on one CPU core.

- per-agent forward latency of the Conv3D Q-network (batch 1) at the default 128 x 16 grid and
  at the paper's 512 x 64 (the paper: 3.7 ms on a V100, 65.2 ms on its CPU platform; goal here at
  the default grid: under 2 ms), and of the Conv2D / MLP baselines;
- gradient updates per second (double DQN, batch 32, default grid);
- environment transitions per second during training (agent transitions: episodes x AVs per
  second, with rendering, safety scores, replay and gradient steps) on the standard traffic;
- peak memory (max RSS) with a full 8,000-transition replay buffer at the default grid (goal: under 2 GB).
"""
from __future__ import annotations

import json
import resource
import tempfile
import time


def _latency(net, x, reps: int) -> float:
    """Milliseconds of CPU time per forward pass (process time, so other load on a shared
    machine does not inflate it; with one thread it equals the wall time of an idle core)."""
    import torch
    with torch.no_grad():
        for _ in range(3):
            net(x)
        t = time.process_time()
        for _ in range(reps):
            net(x)
    return (time.process_time() - t) / reps * 1e3


def measure(quick: bool = False) -> dict:
    import numpy as np
    import torch

    torch.set_num_threads(1)
    from marl.config import load_config
    from marl.ddqn import ReplayBuffer, td_loss, train
    from marl.env import observation_shape, resolve_backend
    from marl.networks import make_q_network

    reps = 20 if quick else 100
    out: dict = {"threads": 1}
    for grid in ((128, 16), (512, 64)):
        cfg = load_config(overrides=[f"grid_w={grid[0]}", f"grid_h={grid[1]}"])
        shape = observation_shape(cfg)
        net = make_q_network("conv3d", shape).eval()
        out[f"forward_ms_conv3d_{grid[0]}x{grid[1]}"] = _latency(net, torch.zeros(1, *shape),
                                                                 reps if grid[0] == 128 else max(5, reps // 10))
    cfg = load_config()
    shape = observation_shape(cfg)
    out["forward_ms_conv2d_128x16"] = _latency(make_q_network("conv2d", shape).eval(), torch.zeros(1, *shape), reps)
    mlp_cfg = load_config(overrides=["architecture=mlp"])
    mshape = observation_shape(mlp_cfg)
    out["forward_ms_mlp"] = _latency(make_q_network("mlp", mshape).eval(), torch.zeros(1, *mshape), reps)

    # gradient updates per second
    rng = np.random.default_rng(0)
    buf = ReplayBuffer(256, shape, stacked=True, rng=rng)
    fake = rng.random((256, *shape)).astype(np.float32)
    buf.add(fake, rng.integers(0, 5, 256), rng.random(256), fake, np.zeros(256, bool), np.zeros(256, bool))
    online, target = make_q_network("conv3d", shape), make_q_network("conv3d", shape)
    opt = torch.optim.Adam(online.parameters(), lr=5e-4)
    n_upd = 5 if quick else 20
    t = time.process_time()
    for _ in range(n_upd):
        loss = td_loss(online, target, buf.sample(32, 0.25), 0.95)
        opt.zero_grad()
        loss.backward()
        opt.step()
    out["gradient_updates_per_s_batch32"] = n_upd / (time.process_time() - t)

    # transitions per second during training (standard traffic, short run)
    backend = resolve_backend("auto")
    episodes = 8 if quick else 16
    tcfg = load_config(profile="standard", overrides=[f"episodes={episodes}", "prefill_episodes=1",
                                                      "checkpoint_seconds=100000", f"checkpoint_episodes={episodes}",
                                                      f"num_envs=8", f"backend={backend}"])
    with tempfile.TemporaryDirectory() as tmp:
        t, c = time.perf_counter(), time.process_time()
        s = train(tcfg, tmp, progress=False, log=lambda m: None)
        wall, cpu = time.perf_counter() - t, time.process_time() - c
    out["train_wall_s"], out["train_cpu_s"] = wall, cpu
    out["train_backend"] = backend
    out["train_env_steps"] = int(s["env_steps"])
    # per CPU-second (the run is single-threaded): what one free core would give
    out["train_agent_transitions_per_s"] = s["env_steps"] * tcfg.num_envs * tcfg.n_avs / cpu
    out["train_episode_steps_per_s"] = s["env_steps"] * tcfg.num_envs / cpu
    out["train_grad_steps"] = int(s["grad_steps"])

    # peak memory with a full replay buffer of the standard size
    full = ReplayBuffer(tcfg.buffer_size, shape, stacked=True, rng=rng)
    full.obs.fill(1)
    full.next_frame.fill(1)
    out["replay_buffer_mb"] = (full.obs.nbytes + full.next_frame.nbytes) / 2**20
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


def run(args) -> int:
    r = measure(quick=getattr(args, "quick", False))
    if getattr(args, "json", False):
        print(json.dumps({"benchmark": "marl", **r}, sort_keys=True))
        return 0
    print("marl (one CPU core, torch threads = 1; rates per CPU-second of this process)")
    print(f"  Conv3D forward per agent: {r['forward_ms_conv3d_128x16']:.2f} ms at 128 x 16 (goal < 2 ms), "
          f"{r['forward_ms_conv3d_512x64']:.1f} ms at 512 x 64 (paper: 3.7 ms V100, 65.2 ms CPU)")
    print(f"  baselines: Conv2D {r['forward_ms_conv2d_128x16']:.2f} ms, MLP {r['forward_ms_mlp']:.3f} ms")
    print(f"  gradient updates (batch 32, 128 x 16): {r['gradient_updates_per_s_batch32']:.1f} /s")
    print(f"  training on the {r['train_backend']} backend (4 AVs, 18 HVs, 8 episodes at once): "
          f"{r['train_agent_transitions_per_s']:.1f} agent transitions/s "
          f"({r['train_episode_steps_per_s']:.1f} episode steps/s, {r['train_grad_steps']} gradient steps; "
          f"wall {r['train_wall_s']:.0f} s for {r['train_cpu_s']:.0f} CPU-s)")
    print(f"  peak memory with a full 8,000-transition replay buffer ({r['replay_buffer_mb']:.0f} MB): "
          f"{r['peak_rss_mb']:.0f} MB (goal < 2048 MB)")
    return 0
