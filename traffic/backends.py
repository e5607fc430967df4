"""One batched interface over both backends: ``make_simulator(..., backend="highway" | "fast")``.

``backend="highway"`` runs B highway-env episodes (``traffic.envs``) one after another behind the
batched ``BatchedSimulator`` interface of ``traffic.state``; ``backend="fast"`` is the vectorised
simulator of ``traffic.fast``. Episode ``k`` of a run with seed ``S`` starts identically on both
(see the ``traffic.scenarios`` docstring), and a slot that ends takes the next unused episode index.
"""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from .metrics import episode_metrics
from .params import DriverParams
from .scenarios import SCENARIOS, check_choice, resolve_seed
from .state import StepInfo, TrafficState, check_actions

BACKENDS = ("highway", "fast")


def _check_num_envs(num_envs) -> int:
    if isinstance(num_envs, bool) or int(num_envs) != num_envs or int(num_envs) < 1:
        raise ValueError(f"num_envs={num_envs!r} must be an integer >= 1")
    return int(num_envs)


def stack_states(states: list[TrafficState]) -> TrafficState:
    """Concatenate batch-of-one states (same vehicles) along the batch axis."""
    first = states[0]
    if len(states) == 1:
        return first
    out = {}
    for name in first.__dataclass_fields__:
        v = getattr(first, name)
        if isinstance(v, np.ndarray) and name not in ("is_av", "is_mission"):
            v = np.concatenate([getattr(s, name) for s in states], axis=0)
        out[name] = v
    return TrafficState(**out)


class HighwaySimulator:
    """B highway-env episodes stepped one after another behind the batched interface.

    The reference backend: slow but exactly highway-env's vehicles and collisions. Each slot is a
    ``traffic.envs`` scenario env; its episode ``k`` is seeded with ``episode_rng(seed, k)``.
    Episode metrics are always computed (from a per-slot recording); ``record=True`` also hands the
    finished ``Trajectory`` out in ``StepInfo.trajectories``.
    """

    def __init__(self, scenario: str, behavior, num_envs: int = 1, n_avs: int = 4, n_hvs: int = 18,
                 seed: int | None = None, presets: Mapping[str, DriverParams] | None = None,
                 record: bool = False, **config):
        self.num_envs = _check_num_envs(num_envs)
        self.record = bool(record)
        self._default_seed = seed
        self.envs = [make_env(scenario, behavior, n_avs=n_avs, n_hvs=n_hvs, backend="highway",
                              presets=presets, **config) for _ in range(self.num_envs)]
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
        self._state = stack_states([env.traffic_state() for env in self.envs])
        return self._state

    def step(self, actions: np.ndarray | None = None) -> tuple[TrafficState, StepInfo]:
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        actions = check_actions(actions, self.num_envs, self.n_avs)
        B = self.num_envs
        terminated = np.zeros(B, dtype=bool)
        truncated = np.zeros(B, dtype=bool)
        final_state: list[TrafficState | None] = [None] * B
        metrics: list[dict[str, Any] | None] = [None] * B
        trajectories: list[Any] = [None] * B
        states = []
        for b, env in enumerate(self.envs):
            env.step(None if actions is None else tuple(int(x) for x in actions[b]))
            terminated[b], truncated[b] = env.episode_terminated, env.episode_truncated
            if terminated[b] or truncated[b]:
                final_state[b] = env.traffic_state()
                trajectory = env.trajectory()
                metrics[b] = episode_metrics(trajectory)
                if self.record:
                    trajectories[b] = trajectory
                env.reset(seed=self.seed, options={"episode": self._next_episode})
                self._next_episode += 1
            states.append(env.traffic_state())
        self._state = stack_states(states)
        return self._state, StepInfo(terminated=terminated, truncated=truncated, final_state=final_state,
                                     episode_metrics=metrics, trajectories=trajectories if self.record else [])

    def render(self, slot: int = 0):
        return self.envs[slot].render()

    def close(self) -> None:
        for env in self.envs:
            env.close()


def make_simulator(scenario: str, behavior, num_envs: int = 1, n_avs: int = 4, n_hvs: int = 18,
                   backend: str = "highway", seed: int | None = None,
                   presets: Mapping[str, DriverParams] | None = None, record: bool = False, **config):
    """A ``BatchedSimulator`` of ``num_envs`` episode slots of a scenario on a backend.

    ``behavior``: a preset name, ``"mixed"``, one DriverParams or a list with one per HV;
    ``config``: scenario options of ``traffic.envs`` (frequencies, duration, road options ...).

    >>> sim = make_simulator("merge", "moderate", n_avs=1, n_hvs=3, seed=0, duration=2)
    >>> state = sim.reset(); state.x.shape
    (1, 4)
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; accepted: {', '.join(BACKENDS)}")
    num_envs = _check_num_envs(num_envs)
    if backend == "highway":
        return HighwaySimulator(scenario, behavior, num_envs=num_envs, n_avs=n_avs, n_hvs=n_hvs, seed=seed,
                                presets=presets, record=record, **config)
    try:
        from .fast import FastSimulator
    except ImportError as exc:
        raise ValueError(f"backend 'fast' is not available ({exc}); use backend='highway'") from None
    return FastSimulator(scenario, behavior, num_envs=num_envs, n_avs=n_avs, n_hvs=n_hvs, seed=seed,
                         presets=presets, record=record, **config)


def make_env(scenario: str, behavior="moderate", n_avs: int = 4, n_hvs: int = 18, backend: str = "highway",
             seed: int | None = None, render_mode: str | None = None, **config):
    """A single-episode gymnasium env of ``scenario`` (``"merge"`` | ``"exit"``).

    ``behavior``: a preset name, ``"mixed"``, one DriverParams, or a list with one per HV;
    ``config``: any key of ``ScenarioEnv.default_config()`` (frequencies, duration, mission,
    presets, road options of ``RoadLayout`` ...). Unknown keys are a ``ValueError`` naming them.
    """
    from .envs import ENV_CLASSES, ScenarioEnv

    check_choice("scenario", scenario, SCENARIOS)
    check_choice("backend", backend, ("highway", "fast"))
    if render_mode is not None:
        check_choice("render_mode", render_mode, ScenarioEnv.metadata["render_modes"])
    if backend == "fast":
        if render_mode is not None:
            raise ValueError("the fast backend does not render; use backend='highway' for frames and GIFs")
        from .fast_env import FastScenarioEnv

        return FastScenarioEnv(scenario, behavior, n_avs=n_avs, n_hvs=n_hvs, seed=seed, **config)
    return ENV_CLASSES[scenario](config={"behavior": behavior, "n_avs": n_avs, "n_hvs": n_hvs, "seed": seed,
                                         **config}, render_mode=render_mode)
