"""The state every backend reports after each policy step, and the batched-simulator interface.

``TrafficState`` holds arrays of shape (B, N): B episodes stepped together, N vehicles each, in the
vehicle order of ``traffic.scenarios.initial_conditions`` (AVs first: ``av_i`` is vehicle i).
Consumers (metrics, ``marl``'s VelocityMap, SVO reward and safety prioritizer, trajectories) read
only this, never a simulator object, so they work the same on every backend.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any, Callable, Protocol

import numpy as np

from .metrics import episode_metrics
from .scenarios import RoadLayout

#: The AV meta-actions (paper, equation action_space), as in highway-env's DiscreteMetaAction.
ACTIONS = ("LANE_LEFT", "IDLE", "LANE_RIGHT", "FASTER", "SLOWER")
LANE_LEFT, IDLE, LANE_RIGHT, FASTER, SLOWER = range(5)


#: TrafficState fields per vehicle, shared by every slot (no batch axis).
SHARED_FIELDS = ("is_av", "is_mission")


@dataclass
class TrafficState:
    """Batched state after a policy step. Per vehicle (B, N) unless noted.

    x, y [m]; vx, vy, speed [m/s]; heading [rad]; lane: current lane index (-1 absent);
    target_lane: lane being changed to (== lane when keeping); present: on the road;
    crashed: has crashed in this episode; is_av, is_mission: (N,) bools;
    time: (B,) seconds since the episode's start; mission_done: (B,) the mission succeeded;
    mission_time: (B,) time of success (NaN before); episode: (B,) index of the episode each
    slot is running (episode seeds derive from it, so outcomes do not depend on B).
    target_speed: (B, N) the AVs' meta-action target speed (NaN for HVs).
    mission_decision_time: (B,) the first time [s] the mission vehicle's target lane was on its
    goal's side (merge: a main lane; exit: the exit lane), NaN before: the authors' "decision".
    """

    x: np.ndarray
    y: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    speed: np.ndarray
    heading: np.ndarray
    lane: np.ndarray
    target_lane: np.ndarray
    present: np.ndarray
    crashed: np.ndarray
    target_speed: np.ndarray
    is_av: np.ndarray
    is_mission: np.ndarray
    time: np.ndarray
    mission_done: np.ndarray
    mission_time: np.ndarray
    episode: np.ndarray
    layout: RoadLayout
    length: float = 5.0
    width: float = 2.0
    mission_decision_time: np.ndarray | None = None

    @classmethod
    def from_speed_heading(cls, speed: np.ndarray, heading: np.ndarray, **rest: Any) -> "TrafficState":
        """The state whose velocity components follow from each vehicle's speed and heading,
        ``vx = v cos(heading)``, ``vy = v sin(heading)`` (the kinematic bicycle model both backends
        integrate); ``rest``: every other field."""
        return cls(vx=speed * np.cos(heading), vy=speed * np.sin(heading), speed=speed, heading=heading, **rest)

    @property
    def num_envs(self) -> int:
        return self.x.shape[0]

    @property
    def n_vehicles(self) -> int:
        return self.x.shape[1]

    @property
    def n_avs(self) -> int:
        return int(self.is_av.sum())

    def map_slots(self, fn: Callable[[str, np.ndarray], np.ndarray]) -> "TrafficState":
        """A state whose per-slot arrays (batch axis first: every array field but ``is_av`` and
        ``is_mission``, which every slot shares) are ``fn(name, array)``; the rest as here. The
        one place that walks the fields: selecting, stacking or replacing slots all go through it
        (e.g. ``state.map_slots(lambda name, a: a[[0, 2]])`` is the sub-batch of slots 0 and 2).
        """
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray) and f.name not in SHARED_FIELDS:
                v = fn(f.name, v)
            out[f.name] = v
        return TrafficState(**out)

    def slot(self, b: int) -> "TrafficState":
        """The state of episode slot ``b`` as a batch of one."""
        return self.map_slots(lambda _, v: v[b : b + 1].copy())

    @staticmethod
    def stack(states: "list[TrafficState]") -> "TrafficState":
        """Concatenate states of the same vehicles along the batch axis."""
        if len(states) == 1:
            return states[0]
        return states[0].map_slots(lambda name, _: np.concatenate([getattr(s, name) for s in states], axis=0))


@dataclass
class StepInfo:
    """What ``step`` reports besides the state.

    terminated: (B,) the episode ended (mission vehicle crashed, all AVs crashed, or the
    mission resolved and the scenario says so); truncated: (B,) the time limit was reached.
    Slots that ended were reset in place: ``state`` already shows the new episode, and
    ``final_state[b]`` / ``episode_metrics[b]`` / ``trajectories[b]`` hold the finished one
    (None for slots still running; trajectories only when recording).
    """

    terminated: np.ndarray
    truncated: np.ndarray
    final_state: list[TrafficState | None]
    episode_metrics: list[dict[str, Any] | None]
    trajectories: list[Any] = field(default_factory=list)


class EpisodeEnds:
    """The episodes that end in one batched step, collected slot by slot into its ``StepInfo``:
    each ended slot's final state, its ``episode_metrics`` and (when recording) its Trajectory.
    Both backends report their episode ends through it, so they hand out the same fields."""

    def __init__(self, num_envs: int, record: bool):
        self.record = record
        self.final_state: list[TrafficState | None] = [None] * num_envs
        self.metrics: list[dict[str, Any] | None] = [None] * num_envs
        self.trajectories: list[Any] = [None] * num_envs

    def add(self, b: int, final_state: TrafficState, trajectory) -> None:
        """Slot ``b``'s episode ended in ``final_state``, recorded as ``trajectory``."""
        self.final_state[b] = final_state
        self.metrics[b] = episode_metrics(trajectory)
        if self.record:
            self.trajectories[b] = trajectory

    def info(self, terminated: np.ndarray, truncated: np.ndarray) -> StepInfo:
        """The step's ``StepInfo`` (trajectories only when recording)."""
        return StepInfo(
            terminated=terminated,
            truncated=truncated,
            final_state=self.final_state,
            episode_metrics=self.metrics,
            trajectories=self.trajectories if self.record else [],
        )


class BatchedSimulator(Protocol):
    """The one interface of both backends (``traffic.make_simulator(..., backend=...)``).

    ``reset(seed)`` starts episodes 0..B-1 of that seed; ``step(actions)`` takes AV meta-actions
    of shape (B, n_avs) (ints in 0..4; ``None``: every AV drives with the scripted IDM
    autopilot) and returns ``(TrafficState, StepInfo)``, auto-resetting ended slots with the next
    episode index.
    """

    num_envs: int
    n_avs: int
    n_vehicles: int
    layout: RoadLayout
    policy_dt: float

    def reset(self, seed: int | None = None) -> TrafficState: ...

    def step(self, actions: np.ndarray | None) -> tuple[TrafficState, StepInfo]: ...


def check_actions(actions, num_envs: int, n_avs: int) -> np.ndarray | None:
    """Validate a batch of AV meta-actions: shape (num_envs, n_avs), integers in 0..4 (``None``
    passes: the AVs drive with the autopilot). Returns them as int64."""
    if actions is None:
        return None
    a = np.asarray(actions)
    if a.shape != (num_envs, n_avs):
        raise ValueError(f"actions must have shape (num_envs, n_avs) = ({num_envs}, {n_avs}), got {a.shape}")
    if a.size and (not np.issubdtype(a.dtype, np.integer) or a.min() < 0 or a.max() >= len(ACTIONS)):
        raise ValueError(f"actions must be integers in 0..{len(ACTIONS) - 1} ({', '.join(ACTIONS)})")
    return a.astype(np.int64)


def episode_rng(seed: int, episode: int) -> np.random.Generator:
    """The generator of episode ``episode`` of run ``seed``: the same on every backend and for
    every batch size, so a seed fixes each episode's start."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(episode)]))
