"""``socialdrive bench marl``: the learner's speed and memory on one CPU core (or a GPU: ``--device``).

- per-agent forward latency of the Conv3D Q-network (batch 1) at the default 128 x 16 grid and
  at the paper's 512 x 64 (the paper: 3.7 ms on a V100, 65.2 ms on its CPU platform; goal here at
  the default grid: under 1 ms), of the Conv2D / MLP baselines, and per agent when all 32 agents
  of the standard profile's step are evaluated at once (how training acts);
- gradient updates per second (double DQN, batch 32, default grid);
- environment transitions per second in the learning phase of a training (agent transitions:
  episodes x AVs per second, with rendering, safety scores, replay and gradient steps) on the
  standard profile's traffic, and in its pre-fill (random actions, no gradient steps);
- peak memory (max RSS) with a full 8,000-transition replay buffer at the default grid (goal: under 1 GB);
- the projected wall time of one paper-profile network (10,000 episodes of 20 steps, 512 x 64)
  on this machine, from a short paper-profile training: pre-fill and learning steps timed apart;
- the compute the learning settings fix: multiply-adds of the Q-network per gradient step and per
  agent transition (``marl.networks.multiply_accumulates``), the rate this core reaches on a
  dense matrix product (its practical peak) and in the gradient steps, and the agent transitions
  per second training could reach if the networks' multiply-adds ran at that peak and nothing
  else took time (an upper bound, not a prediction).
"""

from __future__ import annotations

import json
import multiprocessing
import resource
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor


def _per_call(fn, reps: int, cuda: bool) -> float:
    """Seconds per call of ``fn`` over ``reps`` calls after 3 warm-up calls: CPU time of this
    process on the CPU (other load on a shared machine does not inflate it; with one thread it
    equals the wall time of an idle core), wall time with a synchronised GPU."""
    import torch

    clock = time.perf_counter if cuda else time.process_time
    for _ in range(3):
        fn()
    if cuda:
        torch.cuda.synchronize()
    t = clock()
    for _ in range(reps):
        fn()
    if cuda:
        torch.cuda.synchronize()
    return (clock() - t) / reps


def _latency(net, x, reps: int) -> float:
    """Milliseconds per forward pass (timed as in ``_per_call``)."""
    import torch

    with torch.inference_mode():
        return _per_call(lambda: net(x), reps, x.device.type == "cuda") * 1e3


def _sgemm_rate(device) -> float:
    """Multiply-adds per second (x 1e9) of a 1024 x 1024 float32 matrix product: the practical peak
    of this core (or GPU) for dense work."""
    import torch

    a = torch.randn(1024, 1024, device=device)
    return 1024**3 / _per_call(lambda: a @ a, 20, a.device.type == "cuda") / 1e9


def _fill_like_training(buf, shape, rng, episode_steps: int = 20, streams: int = 32) -> None:
    """Fill ``buf`` to capacity with the transitions ``streams`` agents of ``episode_steps``-step
    episodes give (random VelocityMap-like frames, zeros before each episode's first frame)."""
    import numpy as np

    c, f, h, w = shape
    stacks = np.zeros((streams, c, f, h, w), dtype=np.float32)
    step = 0
    while buf.size < buf.capacity:
        if step % episode_steps == 0:
            stacks[:] = 0.0
            stacks[:, :, -1] = rng.random((streams, c, h, w), dtype=np.float32)
        nxt = np.concatenate([stacks[:, :, 1:], rng.random((streams, c, 1, h, w), dtype=np.float32)], axis=2)
        n = min(streams, buf.capacity - buf.size)
        buf.add(
            stacks[:n],
            rng.integers(0, 5, n),
            rng.random(n),
            nxt[:n],
            np.zeros(n, bool),
            np.zeros(n, bool),
            np.arange(n),
        )
        stacks = nxt
        step += 1


def _full_replay_peak(device: str) -> dict:
    """Max RSS of one process holding what a standard-profile training holds once its replay buffer
    is full: the batched env, the online / frozen / target networks, Adam, the 8,000-transition
    buffer (its frames written as training writes them) and two gradient steps on it."""
    import copy

    import numpy as np
    import torch

    torch.set_num_threads(1)
    from socialdrive.marl.config import load_config
    from socialdrive.marl.ddqn import td_loss
    from socialdrive.marl.env import BatchedMARLEnv
    from socialdrive.marl.networks import make_q_network
    from socialdrive.marl.replay import make_replay

    cfg = load_config(profile="standard")
    env = BatchedMARLEnv(cfg)
    env.reset(seed=0)
    online = make_q_network("conv3d", env.obs_shape, device=device)
    # two copies held, as training holds the frozen (w-) and the target network: the same memory
    _frozen, target = copy.deepcopy(online), copy.deepcopy(online)
    opt = torch.optim.Adam(online.parameters(), lr=cfg.learner.lr)
    rng = np.random.default_rng(0)
    full = make_replay(cfg.learner.buffer_size, env.obs_shape, stacked=True, rng=rng, device=device)
    _fill_like_training(full, env.obs_shape, rng)
    for _ in range(2):
        loss = td_loss(
            online, target, full.sample(cfg.learner.batch_size, cfg.learner.rare_fraction), cfg.learner.gamma
        )
        opt.zero_grad()
        loss.backward()
        opt.step()
    return {
        "replay_buffer_mb": full.nbytes / 2**20,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }


def _train_timed(cfg, device):
    from socialdrive.marl.ddqn import train

    with tempfile.TemporaryDirectory() as tmp:
        t, c = time.perf_counter(), time.process_time()
        s = train(cfg, tmp, progress=False, log=lambda m: None, device=device)
        return s, time.perf_counter() - t, time.process_time() - c


def measure(quick: bool = False, device: str = "auto") -> dict:
    import numpy as np
    import torch

    torch.set_num_threads(1)
    from socialdrive.marl.config import load_config
    from socialdrive.marl.ddqn import gradient_step_macs, td_loss
    from socialdrive.marl.env import observation_shape, resolve_backend
    from socialdrive.marl.networks import make_q_network, multiply_accumulates, resolve_device
    from socialdrive.marl.replay import make_replay

    dev = resolve_device(device)
    reps = 20 if quick else 100
    out: dict = {"threads": 1, "device": str(dev)}
    for grid in ((128, 16), (512, 64)):
        cfg = load_config(overrides=[f"grid_w={grid[0]}", f"grid_h={grid[1]}"])
        shape = observation_shape(cfg)
        net = make_q_network("conv3d", shape, device=dev).eval()
        out[f"forward_ms_conv3d_{grid[0]}x{grid[1]}"] = _latency(
            net, torch.zeros(1, *shape, device=dev), reps if grid[0] == 128 else max(5, reps // 10)
        )
    cfg = load_config()
    shape = observation_shape(cfg)
    net = make_q_network("conv3d", shape, device=dev).eval()
    out["forward_ms_conv3d_128x16_per_agent_of_32"] = (
        _latency(net, torch.zeros(32, *shape, device=dev), max(5, reps // 4)) / 32
    )
    out["forward_ms_conv2d_128x16"] = _latency(
        make_q_network("conv2d", shape, device=dev).eval(), torch.zeros(1, *shape, device=dev), reps
    )
    mlp_cfg = load_config(overrides=["architecture=mlp"])
    mshape = observation_shape(mlp_cfg)
    out["forward_ms_mlp"] = _latency(
        make_q_network("mlp", mshape, device=dev).eval(), torch.zeros(1, *mshape, device=dev), reps
    )

    # gradient updates per second
    rng = np.random.default_rng(0)
    buf = make_replay(256, shape, stacked=True, rng=rng, device=dev)
    _fill_like_training(buf, shape, rng)
    online = make_q_network("conv3d", shape, device=dev)
    target = make_q_network("conv3d", shape, device=dev)
    opt = torch.optim.Adam(online.parameters(), lr=5e-4)
    n_upd = 5 if quick else 20
    clock = time.perf_counter if dev.type == "cuda" else time.process_time
    t = clock()
    for _ in range(n_upd):
        loss = td_loss(online, target, buf.sample(32, 0.25), 0.95)
        opt.zero_grad()
        loss.backward()
        opt.step()
    loss.item()  # waits for a GPU
    out["gradient_updates_per_s_batch32"] = n_upd / (clock() - t)
    out["macs_forward"] = multiply_accumulates(online, shape)["forward"]
    macs_per_sample = gradient_step_macs(online, shape, 1)  # a gradient step's, per mini-batch row
    out["macs_per_gradient_step"] = 32 * macs_per_sample
    out["gradient_step_gmacs_per_s"] = out["macs_per_gradient_step"] * out["gradient_updates_per_s_batch32"] / 1e9
    out["sgemm_gmacs_per_s"] = _sgemm_rate(dev)

    # Transitions per second in training's learning phase: a run of one batch of pre-fill
    # episodes and one that goes on learning, from the same seed (so the first is the second's
    # beginning); the difference is the learning episodes. A warm-up run first compiles (or
    # loads) the simulator's kernels.
    backend = resolve_backend("auto")
    learn = 8 if quick else 24

    def standard(n):
        return load_config(
            profile="standard",
            overrides=[
                f"episodes={n}",
                "prefill_episodes=8",
                "checkpoint_seconds=100000",
                f"checkpoint_episodes={n}",
                "num_envs=8",
                f"backend={backend}",
            ],
        )

    _train_timed(standard(8), dev)
    s1, _, cpu1 = _train_timed(standard(8), dev)
    tcfg = standard(8 + learn)
    s, wall, cpu = _train_timed(tcfg, dev)
    agents = tcfg.num_envs * tcfg.n_avs
    steps = s["env_steps"] - s1["env_steps"]
    out["train_wall_s"], out["train_cpu_s"] = wall, cpu
    out["train_backend"] = backend
    out["train_traffic"] = f"{tcfg.n_avs} AVs, {tcfg.n_hvs} HVs, {tcfg.num_envs} episodes at once, {tcfg.layout} layout"
    out["train_env_steps"] = int(steps)
    # per CPU-second (the run is single-threaded): what one free core would give
    out["train_agent_transitions_per_s"] = steps * agents / max(cpu - cpu1, 1e-9)
    out["train_episode_steps_per_s"] = steps * tcfg.num_envs / max(cpu - cpu1, 1e-9)
    out["train_grad_steps"] = int(s["grad_steps"] - s1["grad_steps"])
    out["train_prefill_agent_transitions_per_s"] = s1["env_steps"] * agents / cpu1
    # per agent transition of the learning phase: the gradient steps' share, then acting (every AV once)
    out["macs_per_agent_transition"] = (
        tcfg.updates_per_step * tcfg.batch_size * macs_per_sample / agents + out["macs_forward"]
    )
    out["train_agent_transitions_per_s_bound"] = out["sgemm_gmacs_per_s"] * 1e9 / out["macs_per_agent_transition"]

    # peak memory of a training's parts with a full replay buffer, in a fresh process (this one's
    # high-water mark already holds the timed training's own buffer)
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        out.update(pool.submit(_full_replay_peak, str(dev)).result())

    # projection for one paper-profile network: a pre-fill episode, then learning episodes
    # (the two runs share their first episodes, so the difference is the learning episodes alone;
    # the pre-fill estimate includes the set-up, an over-estimate of a small share)
    learn_eps = 1 if quick else 2

    def paper_run(n):
        return _train_timed(
            load_config(
                profile="paper",
                overrides=["prefill_episodes=2", f"episodes={n}", "checkpoint_seconds=100000", f"backend={backend}"],
            ),
            dev,
        )

    s1, w1, _ = paper_run(2)
    s2, w2, _ = paper_run(2 + learn_eps)
    prefill_step = w1 / max(1, s1["env_steps"])
    learn_step = max(w2 - w1, 1e-9) / max(1, s2["env_steps"] - s1["env_steps"])
    paper = load_config(profile="paper")
    steps = paper.duration  # 1 decision per second: full-length episodes (a trained policy's)
    out["paper_step_s_prefill"], out["paper_step_s_learning"] = prefill_step, learn_step
    out["paper_projected_wall_h"] = (
        paper.prefill_episodes * steps * prefill_step + (paper.episodes - paper.prefill_episodes) * steps * learn_step
    ) / 3600
    return out


def run(args) -> int:
    r = measure(quick=getattr(args, "quick", False), device=getattr(args, "device", "auto"))
    if getattr(args, "json", False):
        print(json.dumps({"benchmark": "marl", **r}, sort_keys=True))
        return 0
    print(f"marl (one CPU core, torch threads = 1; rates per CPU-second of this process; device {r['device']})")
    print(
        f"  Conv3D forward per agent: {r['forward_ms_conv3d_128x16']:.2f} ms at 128 x 16 (goal < 1 ms), "
        f"{r['forward_ms_conv3d_512x64']:.1f} ms at 512 x 64 (paper: 3.7 ms V100, 65.2 ms CPU); "
        f"{r['forward_ms_conv3d_128x16_per_agent_of_32']:.2f} ms at 128 x 16 with 32 agents at once"
    )
    print(f"  baselines: Conv2D {r['forward_ms_conv2d_128x16']:.2f} ms, MLP {r['forward_ms_mlp']:.3f} ms")
    print(f"  gradient updates (batch 32, 128 x 16): {r['gradient_updates_per_s_batch32']:.1f} /s")
    print(
        f"  training on the {r['train_backend']} backend ({r['train_traffic']}): "
        f"{r['train_agent_transitions_per_s']:.1f} agent transitions/s "
        f"in the learning phase ({r['train_episode_steps_per_s']:.1f} episode steps/s, {r['train_env_steps']} steps, "
        f"{r['train_grad_steps']} gradient steps), {r['train_prefill_agent_transitions_per_s']:.0f}/s in the pre-fill"
    )
    print(
        f"  compute fixed by the learning settings: {r['macs_per_gradient_step'] / 1e6:.0f} M multiply-adds per "
        f"gradient step, {r['macs_per_agent_transition'] / 1e6:.1f} M per agent transition; gradient steps run at "
        f"{r['gradient_step_gmacs_per_s']:.1f} G/s, a dense matrix product at {r['sgemm_gmacs_per_s']:.1f} G/s; "
        f"at that rate with nothing else to do, at most {r['train_agent_transitions_per_s_bound']:.0f} agent transitions/s"
    )
    print(
        f"  peak memory with a full 8,000-transition replay buffer ({r['replay_buffer_mb']:.0f} MB): "
        f"{r['peak_rss_mb']:.0f} MB (goal < 1024 MB)"
    )
    print(
        f"  one paper-profile network (10,000 episodes of 20 steps, 512 x 64) projected: "
        f"{r['paper_projected_wall_h']:.1f} h wall on this machine ({r['paper_step_s_learning']:.2f} s per "
        f"learning step, {r['paper_step_s_prefill']:.2f} s per pre-fill step)"
    )
    return 0
