"""``socialdrive show-observation``: a figure of one VelocityMap observation, channel by channel
(rows: the 5 channels; columns: the oldest, a middle and the newest frame of the stack).

    socialdrive show-observation --scenario merge --behavior aggressive --steps 5 --out obs.png
"""
from __future__ import annotations

import io


def add_arguments(parser):
    parser.add_argument("--scenario", choices=("merge", "exit"), default="merge")
    parser.add_argument("--behavior", default="aggressive")
    parser.add_argument("--agent", type=int, default=0, help="which AV's observation (av_K)")
    parser.add_argument("--steps", type=int, default=5, help="policy steps (autopilot) before the snapshot")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--backend", choices=("auto", "fast", "highway"), default="highway")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="VelocityMap keys: grid_w, grid_h, extent_along, extent_across, see_behind, "
                             "frames, vm_alpha, vm_beta, vm_v0")
    parser.add_argument("--out", required=True, metavar="FILE.png")


def run(args) -> int:
    import numpy as np
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from marl.config import load_config
    from marl.env import BatchedMARLEnv
    from traffic.atomic import atomic_write
    from marl.velocity_map import CHANNELS
    from traffic.state import IDLE

    cfg = load_config(overrides=[f"scenario={args.scenario}", f"behavior={args.behavior}", "num_envs=1",
                                 f"seed={args.seed}", *args.overrides])
    if not 0 <= args.agent < cfg.n_avs:
        raise ValueError(f"--agent {args.agent} must be in 0..{cfg.n_avs - 1}")
    if args.steps < 0:
        raise ValueError(f"--steps {args.steps} must be >= 0")
    env = BatchedMARLEnv(cfg, num_envs=1, backend=args.backend)
    obs = env.reset(seed=args.seed)
    for _ in range(args.steps):
        obs, _, _, info = env.step(np.full((1, cfg.n_avs), IDLE))
        if info["ended"][0]:
            break
    o = obs[0, args.agent]                                         # (C, F, H, W)
    frames = sorted({0, o.shape[1] // 2, o.shape[1] - 1})
    fig, axes = plt.subplots(len(CHANNELS), len(frames), figsize=(4.2 * len(frames), 1.1 * len(CHANNELS) + 0.8),
                             squeeze=False)
    along, across = cfg.extent_along, cfg.extent_across
    behind = along * cfg.see_behind
    for r, name in enumerate(CHANNELS):
        for c, f in enumerate(frames):
            ax = axes[r, c]
            ax.imshow(o[r, f], vmin=0, vmax=1, cmap="viridis", aspect="auto", interpolation="nearest",
                      extent=(-behind, along - behind, across / 2, -across / 2))
            ax.set_yticks([])
            if r == 0:
                ax.set_title(f"frame t{f - (o.shape[1] - 1):+d}" if f != o.shape[1] - 1 else "frame t (newest)",
                             fontsize=9)
            if c == 0:
                ax.set_ylabel(name, fontsize=9)
            if r == len(CHANNELS) - 1:
                ax.set_xlabel("x relative to the ego [m]", fontsize=8)
    fig.suptitle(f"VelocityMap of av_{args.agent}, {cfg.scenario}/{cfg.behavior}, after {args.steps} steps; "
                 f"grid {cfg.grid_w} x {cfg.grid_h} over {along:g} m x {across:g} m", fontsize=9)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    atomic_write(args.out, buf.getvalue())
    env.close()
    print(f"wrote {args.out}")
    return 0
