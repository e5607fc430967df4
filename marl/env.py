"""Multi-agent environments over the batched simulators of ``traffic``.

- ``BatchedMARLEnv``: B episodes x A agents in arrays, the training env (fast backend when
  available). Observations are VelocityMap stacks (or kinematic features for the MLP baseline),
  rewards the SVO reward of ``marl.reward``, and it exposes the safety scores of
  ``marl.safety`` for the current state.
- ``parallel_env(...)``: the same for one episode as a PettingZoo ``ParallelEnv`` (agents
  ``av_0`` .. ``av_{n-1}``, dict observations/actions/rewards/terminations/truncations/infos).

An agent whose vehicle crashed is terminated (its transitions end there); the episode ends when
the simulator says so (terminated: mission vehicle crashed or every AV crashed; truncated: time
limit). Everything is read from ``traffic.state.TrafficState``; nothing here knows a backend.
"""

from __future__ import annotations

import functools
import importlib.util
from typing import Any

import numpy as np

from socialdrive.traffic.state import ACTIONS, IDLE, TrafficState

from .config import TrainConfig, end_on_crash, from_dict
from .reward import svo_reward
from .safety import safety_scores
from .velocity_map import FrameStack, kinematic_features, render


def fast_backend_available() -> bool:
    try:
        return importlib.util.find_spec("socialdrive.traffic.fast") is not None
    except (ImportError, ValueError):
        return False


def resolve_backend(backend: str) -> str:
    if backend == "auto":
        return "fast" if fast_backend_available() else "highway"
    return backend


def run_scenario(cfg: TrainConfig, testing: bool = False):
    """``cfg.scenario_options`` (the training scenario), with the termination rule of evaluation
    episodes when ``testing``."""
    opts = cfg.scenario_options
    return opts.replace(end_on_crash=end_on_crash(cfg, True)) if testing else opts


def scenario_options(cfg: TrainConfig, testing: bool = False) -> dict[str, Any]:
    """The simulator options a run's config sets besides the scenario, behaviour, counts and
    duration (both backends take them); ``testing``: for evaluation episodes."""
    opts = run_scenario(cfg, testing)
    return {
        k: getattr(opts, k)
        for k in (
            "layout",
            "av_target_speeds",
            "urgent_merge_distance",
            "urgent_merge_braking",
            "end_on_crash",
            "traffic",
            "speed_floor",
            "driver_spread",
            "gap_scale",
            "exit_rule",
        )
    }


def agent_phis(cfg: TrainConfig) -> np.ndarray:
    """Per-agent SVO angles of the mode: AV_S all phi*, AV_E all 0, SAA only av_0 altruistic."""
    phi = np.full(cfg.scenario_options.n_avs, cfg.reward.phi)
    if cfg.mode == "AV_E":
        phi[:] = 0.0
    elif cfg.mode == "SAA":
        phi[1:] = 0.0
    return phi


def observation_shape(cfg: TrainConfig) -> tuple[int, ...]:
    if cfg.learner.architecture == "mlp":
        return (1 + cfg.learner.k_nearest, 7)
    return cfg.observation.shape


def merge_final(state: TrafficState, finals: list) -> TrafficState:
    """``state`` with the rows of ended slots replaced by their final states."""
    ended = [(b, fin) for b, fin in enumerate(finals) if fin is not None]
    if not ended:
        return state

    def merged(name, v):
        v = v.copy()
        for b, fin in ended:
            v[b] = getattr(fin, name)[0]
        return v

    return state.map_slots(merged)


class BatchedMARLEnv:
    """B episode slots x A agents. ``reset(seed) -> obs``; ``step(actions (B, A)) -> (obs, reward,
    done, info)`` with ``done`` (B, A) agent-terminal flags for the transition (crash or episode
    terminated), ``info["bootstrap_obs"]`` the next observation of each transition (the final
    one for slots that ended, the new episode's first in ``obs``), ``info["ended"]`` (B,),
    ``info["alive"]`` (B, A) which agents were acting before the step, ``info["episode_metrics"]``,
    ``info["reward_terms"]``."""

    def __init__(
        self,
        cfg: TrainConfig,
        num_envs: int | None = None,
        backend: str | None = None,
        record: bool = False,
        simulator=None,
        render_mode: str | None = None,
        testing: bool = False,
    ):
        self.cfg = cfg
        self.backend = resolve_backend(backend or cfg.simulation.backend)
        if simulator is None:
            from socialdrive import traffic
            from socialdrive.traffic import presets as _presets

            opts = run_scenario(cfg, testing)
            if cfg.simulation.presets:  # the file's per-field spread, if any, is the drivers' heterogeneity
                doc = _presets.read(cfg.simulation.presets)
                opts = opts.replace(presets=doc["presets"], preset_spread=doc["spread"] or None)
            # The options left at None (the layout's road) are not passed: the backends fill them.
            extra = {k: v for k, v in opts.to_dict().items() if v is not None}
            scenario, behavior, presets = extra.pop("scenario"), extra.pop("behavior"), extra.pop("presets", None)
            if render_mode is not None:  # frames come from highway-env's renderer
                self.backend = "highway"
                extra["render_mode"] = render_mode
            simulator = traffic.make_simulator(
                scenario,
                behavior,
                num_envs=num_envs or cfg.simulation.num_envs,
                backend=self.backend,
                seed=cfg.run.seed,
                presets=presets,
                record=record,
                **extra,
            )
        self.sim = simulator
        grid = getattr(simulator, "target_speeds", None)
        if grid is not None and tuple(np.asarray(grid, dtype=float)) != tuple(cfg.scenario_options.av_target_speeds):
            raise ValueError(
                f"the simulator's av_target_speeds {tuple(grid)} differ from the config's "
                f"{cfg.scenario_options.av_target_speeds} (the safety prioritizer plans on the config's)"
            )
        self.num_envs, self.n_agents = self.sim.num_envs, self.sim.n_avs
        self.agents_index = np.arange(self.n_agents)
        self.vm, self.svo, self.safety = cfg.observation, cfg.reward, cfg.safety
        self.phi = agent_phis(cfg)
        self.kinematic = cfg.learner.architecture == "mlp"
        self.obs_shape = observation_shape(cfg)
        self.stack = FrameStack(self.num_envs, self.n_agents, self.vm)
        self.state: TrafficState | None = None
        self.alive = np.ones((self.num_envs, self.n_agents), dtype=bool)

    # -- observation ---------------------------------------------------------------------------
    def _observe(self, state: TrafficState, reset_slots=None) -> np.ndarray:
        if self.kinematic:
            return kinematic_features(state, self.vm, self.agents_index, self.cfg.learner.k_nearest)
        if reset_slots is not None:
            self.stack.reset(reset_slots)
        return self.stack.push(render(state, self.vm, self.agents_index)).copy()

    def reset(self, seed: int | None = None) -> np.ndarray:
        self.state = self.sim.reset(seed)
        self.alive[:] = ~self.state.crashed[:, : self.n_agents]
        return self._observe(self.state, reset_slots=None if self.kinematic else np.arange(self.num_envs))

    def safety_scores(self) -> np.ndarray:
        """(B, A, 5) time-to-collision scores of each meta-action in the current state."""
        return safety_scores(self.state, self.safety, self.vm, self.agents_index)

    def step(self, actions: np.ndarray):
        prev = self.state
        actions = np.where(self.alive, np.asarray(actions, dtype=np.int64), IDLE)
        state, sinfo = self.sim.step(actions)
        ended = sinfo.terminated | sinfo.truncated
        post = merge_final(state, sinfo.final_state)
        terms = svo_reward(prev, post, self.svo, self.vm, self.agents_index, phi=self.phi)
        crashed = post.crashed[:, : self.n_agents]
        done = crashed | sinfo.terminated[:, None]
        alive_before = self.alive.copy()
        if self.kinematic:
            bootstrap = kinematic_features(post, self.vm, self.agents_index, self.cfg.learner.k_nearest)
            obs = kinematic_features(state, self.vm, self.agents_index, self.cfg.learner.k_nearest)
        else:
            bootstrap = self.stack.push(render(post, self.vm, self.agents_index)).copy()
            if ended.any():
                idx = np.flatnonzero(ended)
                self.stack.stack[idx] = 0.0
                self.stack.stack[idx, :, :, -1] = render(_rows(state, idx), self.vm, self.agents_index)
            obs = self.stack.stack.copy() if ended.any() else bootstrap
        self.alive = alive_before & ~crashed
        self.alive[ended] = ~state.crashed[ended][:, : self.n_agents]
        self.state = state
        info = {
            "ended": ended,
            "terminated": sinfo.terminated,
            "truncated": sinfo.truncated,
            "alive": alive_before,
            "bootstrap_obs": bootstrap,
            "episode_metrics": sinfo.episode_metrics,
            "final_state": sinfo.final_state,
            "reward_terms": terms,
            "post_state": post,
            "trajectories": getattr(sinfo, "trajectories", []),
        }
        return obs, terms["total"].astype(np.float32), done, info

    def render_frame(self, slot: int = 0):
        return self.sim.render(slot)

    def close(self) -> None:
        close = getattr(self.sim, "close", None)
        if close:
            close()


def _rows(state: TrafficState, idx) -> TrafficState:
    """The sub-batch of slots ``idx``."""
    return state.map_slots(lambda name, v: v[idx])


# ---------------------------------------------------------------------------------------------
# PettingZoo ParallelEnv
# ---------------------------------------------------------------------------------------------
from gymnasium import spaces  # noqa: E402
from pettingzoo import ParallelEnv  # noqa: E402


class SocialDriveParallelEnv(ParallelEnv):
    """One episode of a scenario as a PettingZoo ParallelEnv.

    Observations: float32 VelocityMap stacks (channels, frames, H, W) in [0, 1] (kinematic
    features for ``architecture="mlp"``); actions: ``Discrete(5)`` meta-actions (``ACTIONS``);
    rewards: the SVO reward; infos: ``safety_scores`` (5,) of the new state, the reward terms,
    and at the end the episode metrics.
    """

    metadata = {"name": "socialdrive_v0", "render_modes": ["rgb_array"], "is_parallelizable": True}

    def __init__(self, cfg: TrainConfig, render_mode: str | None = None, simulator=None):
        self.cfg = cfg
        self.render_mode = render_mode
        self._env = BatchedMARLEnv(cfg, num_envs=1, simulator=simulator, render_mode=render_mode)
        self.possible_agents = [f"av_{i}" for i in range(cfg.scenario_options.n_avs)]
        self.agents: list[str] = []
        shape = self._env.obs_shape
        if self._env.kinematic:
            box = spaces.Box(-np.inf, np.inf, shape=shape, dtype=np.float32)
        else:
            box = spaces.Box(0.0, 1.0, shape=shape, dtype=np.float32)
        self._obs_spaces = {a: box for a in self.possible_agents}
        self._act_spaces = {a: spaces.Discrete(len(ACTIONS)) for a in self.possible_agents}
        self._seed: int | None = None
        self._episode = 0

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent):
        return self._obs_spaces[agent]

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent):
        return self._act_spaces[agent]

    def _infos(self, scores, extra=None):
        infos = {}
        for i, a in enumerate(self.possible_agents):
            if a in self.agents:
                infos[a] = {"safety_scores": scores[0, i].copy(), **(extra or {})}
        return infos

    def reset(self, seed=None, options=None):
        # The simulator's episode indices give distinct episodes on repeated resets of one seed.
        if seed is not None:
            self._seed, self._episode = int(seed), 0
        elif self._seed is None:
            self._seed = int(np.random.SeedSequence().generate_state(1)[0])
        obs = self._env.reset(seed=self._seed + self._episode)
        self._episode += 1
        self.agents = [a for i, a in enumerate(self.possible_agents) if self._env.alive[0, i]]
        scores = self._env.safety_scores()
        return ({a: obs[0, i] for i, a in enumerate(self.possible_agents) if a in self.agents}, self._infos(scores))

    def step(self, actions):
        acts = np.full((1, self.cfg.scenario_options.n_avs), IDLE, dtype=np.int64)
        for i, a in enumerate(self.possible_agents):
            if a in actions and a in self.agents:
                acts[0, i] = int(actions[a])
        obs, reward, done, info = self._env.step(acts)
        ended = bool(info["ended"][0])
        next_obs = info["bootstrap_obs"]
        observations, rewards, terminations, truncations = {}, {}, {}, {}
        for i, a in enumerate(self.possible_agents):
            if a not in self.agents:
                continue
            observations[a] = next_obs[0, i]
            rewards[a] = float(reward[0, i])
            terminations[a] = bool(done[0, i])
            truncations[a] = bool(info["truncated"][0]) and not terminations[a]
        post = info["post_state"]
        scores = safety_scores(post, self._env.safety, self._env.vm, self._env.agents_index)
        extra = {}
        if ended and info["episode_metrics"][0] is not None:
            extra["episode_metrics"] = info["episode_metrics"][0]
        infos = self._infos(scores, extra)
        for i, a in enumerate(self.possible_agents):
            if a in infos:
                terms = info["reward_terms"]
                infos[a].update({k: float(terms[k][0, i]) for k in ("ego", "coop", "symp")})
        if ended:
            self.agents = []
        else:
            self.agents = [a for a in self.agents if not terminations[a]]
        return observations, rewards, terminations, truncations, infos

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return self._env.render_frame(0)

    def close(self):
        self._env.close()


def parallel_env(
    scenario: str = "merge",
    behavior: str = "aggressive",
    n_avs: int = 4,
    n_hvs: int = 18,
    render_mode: str | None = None,
    simulator=None,
    **config,
) -> SocialDriveParallelEnv:
    """The PettingZoo ParallelEnv of a scenario; ``config``: any ``TrainConfig`` key (``mode``,
    ``phi``, ``theta``, ``safe_th``, ``architecture``, grid keys, ``backend``, ``duration`` ...).

    >>> env = parallel_env("merge", "aggressive", n_avs=2, n_hvs=6)
    >>> obs, infos = env.reset(seed=0)
    >>> sorted(obs), obs["av_0"].shape  # (channels, frames, H, W): the CPU grid
    (['av_0', 'av_1'], (5, 10, 16, 128))
    >>> env.close()
    """
    cfg = from_dict({"scenario": scenario, "behavior": behavior, "n_avs": n_avs, "n_hvs": n_hvs, **config})
    return SocialDriveParallelEnv(cfg, render_mode=render_mode, simulator=simulator)
