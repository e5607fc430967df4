"""Evaluation of a trained run: greedy policy with the safety prioritizer in test mode.

``evaluate(run, ...)`` plays N episodes (episode indices 0..N-1 of a seed, so the result does not
depend on how many are stepped together) and summarises them with ``traffic.metrics.summarize``:
the keys of ``socialdrive simulate --json`` (crash_rate, mission_failure_rate,
distance_travelled_av, ... each with ``_ci``) plus the prioritizer's interventions.
``render_gif(run, path)`` writes one episode on the highway backend as a GIF.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import torch

from socialdrive.traffic.checks import check_int
from socialdrive.traffic.defaults import EVAL_SEED
from socialdrive.traffic.state import TrafficState

from .config import TrainConfig, from_dict
from .env import BatchedMARLEnv, observation_shape, scenario_options
from .networks import make_network, on_device, resolve_device
from .run import MODEL, BadCheckpoint, load_model
from .safety import prioritize_agents
from .velocity_map import FrameStack, kinematic_features, render


class GreedyPolicy:
    """A run's network acting greedily, with the prioritizer (``safe_th``; 0 disables) in test
    mode: among the safe actions the one with the highest Q (or policy logit), none safe: the
    highest safety score."""

    def __init__(
        self,
        run: str | Path,
        safe_th: float | None = None,
        threads: int = 1,
        coordination: str | None = None,
        device: str = "auto",
    ):
        torch.set_num_threads(threads)
        self.device = resolve_device(device)
        state, cfg = load_model(run)
        self.cfg = cfg
        self.safe_th = cfg.safety.safe_th if safe_th is None else float(safe_th)
        self.coordination = cfg.safety.coordination if coordination is None else coordination
        self.net = make_network(cfg.learner, observation_shape(cfg))
        try:
            self.net.load_state_dict(state)
        except (RuntimeError, TypeError, AttributeError) as exc:
            detail = " ".join(line.strip() for line in str(exc).splitlines() if line.strip())
            raise BadCheckpoint(
                f"{Path(run) / MODEL}: does not match the architecture in its config.json "
                f"({detail[:240] or type(exc).__name__})"
            ) from None
        self.net = on_device(self.net, self.device).eval()
        self.vm = cfg.observation
        self.safety = dataclasses.replace(cfg.safety, safe_th=self.safe_th) if self.safe_th > 0 else None

    def scores(self, obs: np.ndarray) -> np.ndarray:
        """Q values (or policy logits) (M, 5) of observations (M, ...), all in one forward pass."""
        with torch.inference_mode():
            out = self.net(torch.from_numpy(np.ascontiguousarray(obs, dtype=np.float32)).to(self.device))
            return (out[0] if isinstance(out, tuple) else out).cpu().numpy()

    def act(self, obs: np.ndarray, state: TrafficState, agents=None):
        """obs (B, A, ...) -> (actions (B, A), intervened (B, A))."""
        B, A = obs.shape[:2]
        q = self.scores(obs.reshape(B * A, *obs.shape[2:])).reshape(B, A, 5)
        proposed = q.argmax(axis=2)
        if self.safety is None:
            return proposed, np.zeros((B, A), dtype=bool)
        actions, hit, _ = prioritize_agents(
            state, proposed, q, self.safety, self.vm, agents, 0.0, coordination=self.coordination
        )
        return actions, hit


def evaluate(
    run: str | Path,
    scenario: str | None = None,
    behavior: str | None = None,
    episodes: int = 100,
    safe_th: float | None = None,
    backend: str | None = None,
    seed: int = EVAL_SEED,
    num_envs: int = 8,
    n_avs: int | None = None,
    n_hvs: int | None = None,
    progress: bool = False,
    presets: str | None = None,
    coordination: str | None = None,
    layout: str | None = None,
    device: str = "auto",
    episodes_out: str | None = None,
    scenario_changes: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Summary of ``episodes`` greedy episodes (episodes 0..N-1 of ``seed``, default ``EVAL_SEED``,
    the studies' evaluation seed). ``presets``: a presets
    JSON file the HVs drive (default: the run's own); ``layout``: the road (default: the run's).
    ``device``: where the network runs (auto: CUDA when present; a model trained on either loads
    on either). ``episodes_out``: a ``.parquet`` / ``.csv`` file for one row per episode
    (``traffic.metrics.episode_table``). ``scenario_changes``: other scenario options of the test
    traffic by their flat names (``traffic``, ``speed_floor``, ``driver_spread`` ...)."""
    from socialdrive.traffic.metrics import check_episodes_out, episode_table, summarize, write_episode_table

    episodes = check_int("episodes", episodes, low=1)
    if episodes_out is not None:
        check_episodes_out(episodes_out)
    policy = GreedyPolicy(run, safe_th, coordination=coordination, device=device)
    changes = {
        k: v
        for k, v in (
            ("scenario", scenario),
            ("behavior", behavior),
            ("n_avs", n_avs),
            ("n_hvs", n_hvs),
            ("presets", presets),
            ("layout", layout),
        )
        if v is not None
    }
    changes.update({k: v for k, v in (scenario_changes or {}).items() if v is not None})
    if "layout" in changes and "traffic" not in changes:
        changes["traffic"] = None  # the other layout's own start rule
    cfg: TrainConfig = from_dict(
        {
            **policy.cfg.to_dict(),
            **changes,
            "seed": seed,
            "safe_th": policy.safe_th,
            "num_envs": min(num_envs, episodes),
        }
    )
    env = BatchedMARLEnv(cfg, backend=backend or cfg.simulation.backend, testing=True)
    obs = env.reset(seed=seed)
    results: dict[int, dict] = {}
    interventions = np.zeros(0)
    per_slot = np.zeros(env.num_envs)
    episode_of = env.state.episode.copy()
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=episodes, desc="evaluate", unit="ep")
    inter_by_ep: dict[int, float] = {}
    while len(results) < episodes:
        actions, hit = policy.act(obs, env.state)
        per_slot += (hit & env.alive).sum(axis=1)
        obs, _, _, info = env.step(actions)
        for b in np.flatnonzero(info["ended"]):
            ep = int(episode_of[b])
            if ep < episodes and info["episode_metrics"][b] is not None:
                results[ep] = info["episode_metrics"][b]
                inter_by_ep[ep] = per_slot[b]
                if bar is not None:
                    bar.update(1)
            per_slot[b] = 0
        episode_of = env.state.episode.copy()
    if bar is not None:
        bar.close()
    env.close()
    ordered = [results[k] for k in sorted(results)]
    if episodes_out is not None:
        write_episode_table(episode_table(ordered, seed), episodes_out)
    summary = summarize(ordered)
    interventions = np.array([inter_by_ep[k] for k in sorted(results)])
    kinds: dict[str, int] = {}
    for m in ordered:  # episodes in which each kind of collision happened (AV-HV, HV-M, ...)
        for k in set(m.get("collided_kinds") or ()):
            kinds[k] = kinds.get(k, 0) + 1
    av_crash = [any("AV" in k for k in (m.get("collided_kinds") or ())) for m in ordered]
    summary.update(
        {
            "collided_kinds_episodes": dict(sorted(kinds.items())),
            "av_involved_crash_rate": float(np.mean(av_crash)) if ordered else float("nan"),
            "checkpoint": str(run),
            "scenario": cfg.scenario_options.scenario,
            "behavior": cfg.scenario_options.behavior,
            "layout": cfg.scenario_options.layout,
            "traffic": cfg.scenario_options.resolved_traffic,
            "speed_floor": cfg.scenario_options.resolved_speed_floor,
            "n_hvs": cfg.scenario_options.n_hvs,
            "presets": cfg.simulation.presets or None,
            "safe_th": policy.safe_th,
            "safety_coordination": policy.coordination,
            "backend": env.backend,
            "seed": seed,
            "interventions_per_episode": float(interventions.mean()),
        }
    )
    return summary


def render_gif(
    run: str | Path,
    path: str | Path,
    scenario: str | None = None,
    behavior: str | None = None,
    safe_th: float | None = None,
    seed: int = 0,
    episode: int = 0,
    fps: float = 5.0,
    presets: str | None = None,
    layout: str | None = None,
    scenario_changes: dict[str, Any] | None = None,
) -> Path:
    """One greedy episode on the highway backend, written as a GIF (HVs of ``presets``, default the
    run's own presets file; ``layout``: the road, default the run's; ``scenario_changes``: other
    scenario options by their flat names, as ``evaluate``)."""
    from socialdrive.traffic import make_env
    from socialdrive.traffic import presets as tp
    from socialdrive.traffic.highway import render_episode

    policy = GreedyPolicy(run, safe_th)
    cfg = policy.cfg
    presets = presets or cfg.simulation.presets
    changes = {k: v for k, v in (scenario_changes or {}).items() if v is not None}
    if layout is not None:
        changes = {"traffic": None, **changes, "layout": layout}
    if changes:
        cfg = from_dict({**cfg.to_dict(), **changes})
    extra = {"duration": cfg.scenario_options.duration} if cfg.scenario_options.duration is not None else {}
    env = make_env(
        scenario or cfg.scenario_options.scenario,
        behavior or cfg.scenario_options.behavior,
        n_avs=cfg.scenario_options.n_avs,
        n_hvs=cfg.scenario_options.n_hvs,
        backend="highway",
        render_mode="rgb_array",
        **scenario_options(cfg, testing=True),
        presets=tp.load(presets) if presets else None,
        **extra,
    )
    stack = FrameStack(1, cfg.scenario_options.n_avs, policy.vm)
    agents = np.arange(cfg.scenario_options.n_avs)

    def act(obs, info):
        state: TrafficState = env.traffic_state()
        if state.time[0] <= 1e-9:
            stack.reset()
        if cfg.learner.architecture == "mlp":
            o = kinematic_features(state, policy.vm, agents, cfg.learner.k_nearest)
        else:
            o = stack.push(render(state, policy.vm, agents))
        actions, _ = policy.act(o, state, agents)
        return tuple(int(a) for a in actions[0])

    try:
        return render_episode(env, path, seed=seed, episode=episode, fps=fps, policy=act)
    finally:
        env.close()
