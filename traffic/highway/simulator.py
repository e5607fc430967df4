"""The highway backend behind the batched interface: B highway-env episodes stepped one after another."""

from __future__ import annotations

from typing import Mapping

import numpy as np

from ..checks import check_choice, check_int
from ..kinds import scenario_type
from ..params import DriverParams
from ..scenarios import resolve_seed
from ..state import EpisodeEnds, StepInfo, TrafficState, check_actions
from .env import ScenarioEnv, env_class


class HighwaySimulator:
    """B highway-env episodes stepped one after another behind the batched interface.

    The reference backend: slow but exactly highway-env's vehicles and collisions. Each slot is a
    ``traffic.highway.ScenarioEnv``; its episode ``k`` is seeded with ``episode_rng(seed, k)``.
    Episode metrics are always computed (from a per-slot recording); ``record=True`` also hands the
    finished ``Trajectory`` out in ``StepInfo.trajectories``.
    """

    def __init__(
        self,
        scenario: str,
        behavior,
        num_envs: int = 1,
        n_avs: int = 4,
        n_hvs: int = 18,
        seed: int | None = None,
        presets: Mapping[str, DriverParams] | None = None,
        record: bool = False,
        render_mode: str | None = None,
        **config,
    ):
        scenario_type(scenario)
        if render_mode is not None:
            check_choice("render_mode", render_mode, ScenarioEnv.metadata["render_modes"])
        self.num_envs = check_int("num_envs", num_envs, low=1)
        self.record = bool(record)
        self._default_seed = seed
        self.envs = [
            env_class(scenario)(
                config={"behavior": behavior, "n_avs": n_avs, "n_hvs": n_hvs, "presets": presets, **config},
                render_mode=render_mode,
            )
            for _ in range(self.num_envs)
        ]
        env = self.envs[0]
        self.scenario = scenario
        self.n_avs = env.n_avs
        self.n_vehicles = env.n_vehicles
        self.layout = env.layout
        self.policy_dt = 1.0 / env.config["policy_frequency"]
        self.seed: int | None = None
        self._next_episode = 0
        self._state: TrafficState | None = None

    def reset(self, seed: int | None = None) -> TrafficState:
        """Start episodes 0..B-1 of ``seed`` (the constructor's seed, else a fresh one)."""
        self.seed = resolve_seed(self._default_seed if seed is None else seed)
        for b, env in enumerate(self.envs):
            env.reset(seed=self.seed, options={"episode": b})
        self._next_episode = self.num_envs
        self._state = TrafficState.stack([env.traffic_state() for env in self.envs])
        return self._state

    def step(self, actions: np.ndarray | None = None) -> tuple[TrafficState, StepInfo]:
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        actions = check_actions(actions, self.num_envs, self.n_avs)
        B = self.num_envs
        terminated = np.zeros(B, dtype=bool)
        truncated = np.zeros(B, dtype=bool)
        ends = EpisodeEnds(B, self.record)
        states = []
        for b, env in enumerate(self.envs):
            env.step(None if actions is None else tuple(int(x) for x in actions[b]))
            terminated[b], truncated[b] = env.episode_terminated, env.episode_truncated
            if terminated[b] or truncated[b]:
                ends.add(b, env.traffic_state(), env.trajectory())
                env.reset(seed=self.seed, options={"episode": self._next_episode})
                self._next_episode += 1
            states.append(env.traffic_state())
        self._state = TrafficState.stack(states)
        return self._state, ends.info(terminated, truncated)

    def render(self, slot: int = 0):
        return self.envs[slot].render()

    def close(self) -> None:
        for env in self.envs:
            env.close()
