"""The single-episode gymnasium env of a scenario on the fast backend.

``traffic.make_env(scenario, behavior, backend="fast", ...)`` returns this: the same spaces,
observation, per-agent rewards and terminations (``traffic.observation``),
and infos as the highway backend's ``ScenarioEnv``, stepping a ``FastSimulator``
with one slot. It does not render (use the highway backend for frames and GIFs).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from ..checks import check_keys
from ..observation import REWARD_DEFAULTS, agent_rewards, agents_done, env_spaces, kinematics_observation, mean_reward
from ..scenarios import resolve_seed
from ..state import TrafficState
from ..trajectory import Trajectory
from .simulator import FastSimulator


class FastScenarioEnv(gym.Env):
    metadata = {"render_modes": []}

    def __init__(
        self, scenario: str, behavior="moderate", n_avs: int = 4, n_hvs: int = 18, seed: int | None = None, **config
    ):
        # The per-agent reward options; the rest are scenario options for the simulator.
        self.config = {k: config.pop(k, v) for k, v in REWARD_DEFAULTS.items()}
        self.sim = FastSimulator(
            scenario, behavior, num_envs=1, n_avs=n_avs, n_hvs=n_hvs, seed=seed, record=True, **config
        )
        self.scenario, self.n_avs, self.n_vehicles = scenario, self.sim.n_avs, self.sim.n_vehicles
        self.layout, self.policy_dt = self.sim.layout, self.sim.policy_dt
        self.action_space, self.observation_space = env_spaces(self.n_avs, self.sim.n_hvs)
        self._default_seed, self.run_seed, self.episode = seed, None, -1
        self._state: TrafficState | None = None
        self._trajectory: Trajectory | None = None
        self._ended = True

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start episode ``options["episode"]`` of run ``seed`` (as ``ScenarioEnv.reset``)."""
        options = dict(options or {})
        check_keys("reset option", options, ("episode",))
        super().reset(seed=seed)
        if seed is not None:
            self.run_seed, episode = resolve_seed(seed), options.get("episode", 0)
        else:
            if self.run_seed is None:
                self.run_seed = resolve_seed(self._default_seed)
            episode = options.get("episode", self.episode + 1)
        self.episode = int(episode)
        self._state = self.sim.reset(self.run_seed, episodes=[self.episode])
        self._trajectory, self._ended = None, False
        return kinematics_observation(self._state, self.n_avs), self._info(self._state, (0.0,) * self.n_avs)

    def step(self, action=None):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        if self._ended:
            raise RuntimeError("the episode has ended; call reset()")
        actions = None if action is None else np.asarray(action).reshape(1, -1)
        state, info = self.sim.step(actions)
        terminated, truncated = bool(info.terminated[0]), bool(info.truncated[0])
        if info.final_state[0] is not None:  # the slot was reset in place: report the finished episode
            state, self._trajectory, self._ended = info.final_state[0], info.trajectories[0], True
        self._state = state
        rewards = agent_rewards(state, self.config, self.policy_dt)
        obs = kinematics_observation(state, self.n_avs)
        reward = mean_reward(rewards)
        return obs, reward, terminated, truncated and not terminated, self._info(state, rewards)

    def _info(self, state: TrafficState, rewards) -> dict[str, Any]:
        # As the highway env: "failed" as soon as the mission vehicle crashes; an episode that runs
        # out of time still reads "running" here (its metrics count it as failed).
        status = (
            "success"
            if state.mission_done[0]
            else ("failed" if state.crashed[0, state.is_mission].any() else "running")
        )
        return {
            "agents_rewards": tuple(rewards),
            "agents_terminated": agents_done(state),
            "mission_status": status,
            "crashed": bool(state.crashed.any()),
            "time": float(state.time[0]),
            "seed": self.run_seed,
            "episode": self.episode,
        }

    def traffic_state(self) -> TrafficState:
        """The current ``TrafficState`` (B = 1; after the last step, the finished episode's)."""
        if self._state is None:
            raise RuntimeError("call reset() before traffic_state()")
        return self._state

    def trajectory(self) -> Trajectory | None:
        """The finished episode's ``Trajectory`` (None while it runs)."""
        return self._trajectory
