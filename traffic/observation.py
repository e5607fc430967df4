"""What both gymnasium envs of a scenario show their AVs (``traffic.highway.ScenarioEnv`` and
``traffic.fast.FastScenarioEnv``): the spaces, the per-AV kinematics observation, the plain per-AV
reward and the per-AV termination, all read from a ``TrafficState`` (slot 0).
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np
from gymnasium import spaces

from .state import ACTIONS, TrafficState

#: The env's per-AV reward options and their defaults (the marl package computes its own social
#: reward from the state; this one is the env's plain per-agent signal).
REWARD_DEFAULTS: dict[str, Any] = {
    "collision_reward": -1.0,
    "high_speed_reward": 0.4,
    "mission_reward": 1.0,
    "reward_speed_range": [20.0, 30.0],
}

#: Per-AV observation features, relative to the observing AV where it makes sense.
OBS_FEATURES = ("present", "dx", "dy", "dvx", "dvy", "is_av", "is_mission")


def kinematics_observation(state: TrafficState, n_avs: int) -> np.ndarray:
    """(n_avs, N, 7) float32 for slot 0 of ``state``: for each AV, every vehicle's presence,
    position and velocity relative to that AV, and whether it is an AV / the mission vehicle
    (absent rows are 0). Cheap numpy, unlike highway-env's pandas Kinematics observation."""
    obs = np.zeros((n_avs, state.n_vehicles, len(OBS_FEATURES)), dtype=np.float32)
    if not n_avs:
        return obs
    present = state.present[0]
    rel = np.stack([state.x[0], state.y[0], state.vx[0], state.vy[0]], axis=-1)
    obs[:, :, 0] = present
    obs[:, :, 1:5] = rel[None, :, :] - rel[:n_avs, None, :]
    obs[:, :, 5] = state.is_av
    obs[:, :, 6] = state.is_mission
    obs[:, ~present, :] = 0.0
    return obs


def agent_rewards(state: TrafficState, config: Mapping[str, Any], policy_dt: float) -> tuple[float, ...]:
    """Per-AV reward of slot 0: ``high_speed_reward`` times the speed mapped from
    ``reward_speed_range`` to [0, 1]; ``collision_reward`` once crashed; plus ``mission_reward``
    in the policy step where the mission AV succeeds. (The marl package computes its own social
    reward from the state; this one is the env's plain per-agent signal.)"""
    lo, hi = config["reward_speed_range"]
    t, t_mission = float(state.time[0]), float(state.mission_time[0])
    out = []
    for i in range(state.n_avs):
        r = config["high_speed_reward"] * float(np.clip((state.speed[0, i] - lo) / (hi - lo), 0.0, 1.0))
        if state.crashed[0, i]:
            r = config["collision_reward"]
        if state.is_mission[i] and t - policy_dt < t_mission <= t + 1e-9:
            r += config["mission_reward"]
        out.append(float(r))
    return tuple(out)


def agents_done(state: TrafficState) -> tuple[bool, ...]:
    """An AV is done when it crashed or left the road (slot 0)."""
    n = state.n_avs
    return tuple(bool(d) for d in (state.crashed[0, :n] | ~state.present[0, :n]))


def env_spaces(n_avs: int, n_hvs: int) -> tuple[spaces.Tuple, spaces.Box]:
    """(action space, observation space): one meta-action per AV; ``(n_avs, N, features)``."""
    action_space = spaces.Tuple([spaces.Discrete(len(ACTIONS))] * n_avs)
    observation_space = spaces.Box(-np.inf, np.inf, shape=(n_avs, n_avs + n_hvs, len(OBS_FEATURES)), dtype=np.float32)
    return action_space, observation_space


def mean_reward(rewards: Sequence[float]) -> float:
    """The scalar gymnasium reward: the mean of the per-AV rewards (0 without AVs)."""
    return float(np.mean(rewards)) if len(rewards) else 0.0
