"""A figure of one VelocityMap observation, channel by channel (``socialdrive show-observation``):
rows are the 5 channels, columns the oldest, a middle and the newest frame of the stack."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

from socialdrive.traffic.checks import check_int

from .figures import save_figure


def show_observation(
    out: str | Path,
    scenario: str = "merge",
    behavior: str = "aggressive",
    agent: int = 0,
    steps: int = 5,
    seed: int = 0,
    backend: str = "highway",
    overrides: Sequence[str] = (),
) -> Path:
    """Step a one-episode MARL env ``steps`` policy steps (the AVs idle, autopilot) and plot av_``agent``'s
    observation into ``out`` (PNG, atomically). ``overrides``: ``KEY=VALUE`` config keys (the
    VelocityMap's grid, extents, frames, alpha, beta, v0)."""
    import matplotlib.pyplot as plt
    import numpy as np

    from socialdrive.marl.config import load_config
    from socialdrive.marl.env import BatchedMARLEnv
    from socialdrive.marl.velocity_map import CHANNELS
    from socialdrive.traffic.state import IDLE

    cfg = load_config(
        overrides=[f"scenario={scenario}", f"behavior={behavior}", "num_envs=1", f"seed={seed}", *overrides]
    )
    check_int("--agent", agent, low=0, high=cfg.scenario_options.n_avs - 1)
    check_int("--steps", steps, low=0)
    env = BatchedMARLEnv(cfg, num_envs=1, backend=backend)
    obs = env.reset(seed=seed)
    for _ in range(steps):
        obs, _, _, info = env.step(np.full((1, cfg.scenario_options.n_avs), IDLE))
        if info["ended"][0]:
            break
    o = obs[0, agent]  # (C, F, H, W)
    frames = sorted({0, o.shape[1] // 2, o.shape[1] - 1})
    fig, axes = plt.subplots(
        len(CHANNELS), len(frames), figsize=(4.2 * len(frames), 1.1 * len(CHANNELS) + 0.8), squeeze=False
    )
    along, across = cfg.observation.extent[0], cfg.observation.extent[1]
    behind = along * cfg.observation.see_behind
    for r, name in enumerate(CHANNELS):
        for c, f in enumerate(frames):
            ax = axes[r, c]
            ax.imshow(
                o[r, f],
                vmin=0,
                vmax=1,
                cmap="viridis",
                aspect="auto",
                interpolation="nearest",
                extent=(-behind, along - behind, across / 2, -across / 2),
            )
            ax.set_yticks([])
            if r == 0:
                ax.set_title(
                    f"frame t{f - (o.shape[1] - 1):+d}" if f != o.shape[1] - 1 else "frame t (newest)", fontsize=9
                )
            if c == 0:
                ax.set_ylabel(name, fontsize=9)
            if r == len(CHANNELS) - 1:
                ax.set_xlabel("x relative to the ego [m]", fontsize=8)
    fig.suptitle(
        f"VelocityMap of av_{agent}, {cfg.scenario_options.scenario}/{cfg.scenario_options.behavior}, after {steps} steps; "
        f"grid {cfg.observation.resolution[0]} x {cfg.observation.resolution[1]} over {along:g} m x {across:g} m",
        fontsize=9,
    )
    fig.tight_layout()
    env.close()
    return save_figure(fig, out, dpi=100, tight=False)
