"""The fast backend: B episodes of a scenario stepped at once as arrays of shape (B, N).

``FastSimulator`` implements the ``traffic.state.BatchedSimulator`` interface (``reset(seed)``,
``step(actions)`` -> ``(TrafficState, StepInfo)``, auto-reset of ended slots with the next episode
index, final ``traffic.metrics.episode_metrics`` in ``StepInfo.episode_metrics``) with the
semantics of the highway backend (``traffic.highway`` on highway-env 1.12.1) written out in the
``traffic.scenarios`` docstring. Episode k of seed S starts from ``initial_conditions`` and
``resolve_behavior`` drawn from ``episode_rng(S, k)`` in the highway backend's order, so a seed
means the same start on both backends, and an episode's outcome depends neither on B nor on its
slot. Per simulation step (``1 / simulation_frequency`` s), in highway-env's order:

1. AV meta-actions (first sub-step of a policy step only): ``MDPVehicle.act``.
2. Decisions of every vehicle (``Road.act``): HV lane-change policy (abort rule; MOBIL through
   ``traffic.drivers.mobil_accepts`` every ``LANE_CHANGE_DELAY`` of the vehicle's timer; the
   mission vehicle's route), steering toward the target lane, IDM acceleration
   (``traffic.drivers.idm_acceleration``) toward the leader of the current lane and, while
   changing lane, of the target lane; AVs with actions track their target speed.
3. Kinematics (``Vehicle.step``: bicycle model, explicit Euler), pending impacts, lanes.
4. Collisions: separating-axis test of every pair of rectangles (``Road.step``), vehicles
   leaving the road, the mission's resolution.

Decisions are vectorised over every (slot, vehicle) at once: one neighbour query for all
current lanes (a vehicle half-way through a lane change counts in both lanes, as highway-env's
``on_lane`` margin makes it), one batch of IDM evaluations, one for the lane-change candidates.
No Python loop runs over vehicles. The hot loops (neighbour search, IDM inputs, lane-change
candidates, collisions, the end of a sub-step) have a numpy reference implementation and
compiled numba forms (``traffic.fast.paths``, chosen once per simulator: numba when installed,
``SOCIALDRIVE_NUMBA=0`` forces numpy) that compute the same bits; the decision rules that use
them are ``traffic.fast.decisions``. Every array they read or write is a field of one
``traffic.fast.state.FastState`` (``FastSimulator.state``); what stays fixed during a run (lane
geometry, the lane-end obstacle, each column's role) is its ``FastRoad`` (``FastSimulator.road``).

Agreement: with the same seed and actions the two backends produce the same trajectories step
by step (positions to ~1e-15 m). The last bits differ only where ``traffic.drivers`` squares a
numpy scalar (``x ** 2`` goes through ``pow``) on the highway side but an array (``x * x``) here;
that rounding difference can, rarely, flip a discrete decision many seconds later.

>>> sim = FastSimulator("merge", "moderate", num_envs=2, n_avs=1, n_hvs=4, seed=0, duration=2)
>>> state = sim.reset()
>>> state.x.shape
(2, 5)
>>> state, info = sim.step(None)
>>> state.time.tolist()
[1.0, 1.0]
"""

from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np

from ..checks import check_int
from ..option_checks import av_crash_ends, mission_crash_ends
from ..options import ScenarioOptions
from ..params import FIELD_RANGES, DriverParams
from ..presets import AV_DRIVER_PARAMS
from ..presets import paper as paper_presets
from ..scenarios import resolve_behavior, resolve_seed
from ..starts import episode_start
from ..state import EpisodeEnds, StepInfo, TrafficState, check_actions, episode_rng
from ..trajectory import Trajectory
from . import kernels as K
from .decisions import DecisionRules, speed_to_index
from .paths import LANE_CHANGE_DELAY, make_kernels
from .state import FIELD, EpisodeFrames, FastRoad, FastState

# IDMVehicle / MDPVehicle constants (highway_env.vehicle.behavior, controller).
ACC_MAX = 6.0  # [m/s^2], raised per vehicle to max(6, max_accel)


class FastSimulator(DecisionRules):
    """Vectorised simulator of B episodes of ``scenario`` (``"merge"`` | ``"exit"``).

    Parameters mirror ``traffic.make_simulator``: ``behavior`` is a preset name, ``"mixed"``, one
    ``DriverParams`` or a list with one per HV; ``presets`` the preset table (default: the
    paper's); ``record=True`` hands out each finished episode's ``Trajectory`` in
    ``StepInfo.trajectories``; ``config``: the other ``traffic.ScenarioOptions`` (frequencies,
    duration, mission, road options ...), validated there; ``FastSimulator.from_options`` takes a
    ``ScenarioOptions`` directly. ``kernels``: ``"numpy"`` | ``"numba"`` (default: numba when
    installed and not switched off, ``traffic.fast.paths.default_kernels``).
    """

    def __init__(
        self,
        scenario: str,
        behavior="moderate",
        num_envs: int = 1,
        n_avs: int = 4,
        n_hvs: int = 18,
        seed: int | None = None,
        presets: Mapping[str, DriverParams] | None = None,
        record: bool = False,
        slot_behaviors: Sequence | None = None,
        kernels: str | None = None,
        **config,
    ):
        options = ScenarioOptions.from_dict(
            {"scenario": scenario, "behavior": behavior, "n_avs": n_avs, "n_hvs": n_hvs, "presets": presets, **config}
        )
        self._setup(options, num_envs, seed, record, slot_behaviors, kernels)

    @classmethod
    def from_options(
        cls,
        options: ScenarioOptions,
        num_envs: int = 1,
        seed: int | None = None,
        record: bool = False,
        slot_behaviors: Sequence | None = None,
        kernels: str | None = None,
    ) -> "FastSimulator":
        """The simulator of ``options`` (a ``traffic.ScenarioOptions``)."""
        sim = cls.__new__(cls)
        sim._setup(options, num_envs, seed, record, slot_behaviors, kernels)
        return sim

    def _setup(self, options: ScenarioOptions, num_envs, seed, record, slot_behaviors, kernels) -> None:
        self.options = options
        self.num_envs = check_int("num_envs", num_envs, low=1)
        self.scenario = options.scenario
        self.layout = options.road
        self.speed_floor = options.resolved_speed_floor
        self.mission = options.resolved_mission
        #: The AVs' meta-action target speeds [m/s] (evenly spaced; see ``traffic.scenarios``).
        self.target_speeds = np.array(options.resolved_av_target_speeds)
        self.urgent_distance, self.urgent_braking = options.urgent_merge_distance, options.urgent_merge_braking
        sim_f, pol_f = options.simulation_frequency, options.policy_frequency
        self.sim_dt = 1.0 / sim_f
        self.policy_dt = 1.0 / pol_f
        self.frames_per_step = sim_f // pol_f
        self.duration = options.resolved_duration
        self.max_steps = int(math.ceil(self.duration * pol_f - 1e-9))
        self.behavior = options.behavior
        self.presets = dict(options.presets) if options.presets is not None else paper_presets()
        self.av_params = AV_DRIVER_PARAMS
        self.record = bool(record)
        #: The implementation of the hot loops, chosen once (``traffic.fast.paths``: numpy or
        #: numba, the same numbers either way).
        self.kernels = make_kernels(kernels)
        self._default_seed = seed
        n_avs, n_hvs = options.n_avs, options.max_hvs
        probe = np.random.default_rng(0)
        ic = episode_start(options, probe).conditions
        #: Optional HV behaviour per slot (a sweep runs many parameter sets in one batch); a slot
        #: keeps its behaviour across auto-resets. None: every slot drives ``behavior``.
        self.slot_behaviors = None if slot_behaviors is None else list(slot_behaviors)
        if self.slot_behaviors is not None:
            if len(self.slot_behaviors) != self.num_envs:
                raise ValueError(
                    f"slot_behaviors must hold one behaviour per slot ({self.num_envs}), got {len(self.slot_behaviors)}"
                )
            for b in self.slot_behaviors:
                resolve_behavior(b, n_hvs, probe, self.presets)
        self.mission_params = options.mission_params()
        self.n_avs, self.n_hvs = n_avs, n_hvs
        self.n_vehicles = self.n_avs + self.n_hvs
        #: What stays fixed during the run: the road, its lane-end obstacle and each column's role
        #: (``traffic.fast.state.FastRoad``; every episode starts the same vehicles in the same roles).
        self.road = FastRoad.build(options, ic)
        #: The arrays of the B running episodes (``traffic.fast.state.FastState``); ``reset`` starts them.
        self.state = FastState.allocate(self.num_envs, self.road)
        # Each slot's frames of its running episode; only frames 0..steps of a slot are ever read,
        # and a new episode writes its frame 0 at its start.
        self._frames = EpisodeFrames.allocate(self.max_steps + 1, self.num_envs, self.n_vehicles)
        # Every (slot, vehicle) pair as two flat index arrays, for the batched neighbour and IDM queries.
        self._slot_of = np.repeat(np.arange(self.num_envs), self.n_vehicles)
        self._vehicle_of = np.tile(np.arange(self.n_vehicles), self.num_envs)
        self.seed: int | None = None
        self._next_episode = 0
        self._ready = False

    # -- episodes -----------------------------------------------------------------------------
    def reset(self, seed: int | None = None, episodes: Sequence[int] | None = None) -> TrafficState:
        """Start episodes 0..B-1 of ``seed`` (the constructor's seed, else a fresh one), or slot
        ``b`` at episode ``episodes[b]`` (indices >= 0; slots with different ``slot_behaviors``
        may replay the same episode); auto-resets then continue after the largest."""

        if episodes is not None:
            episodes = [int(e) for e in episodes]
            if len(episodes) != self.num_envs or min(episodes) < 0:
                raise ValueError(f"episodes must hold {self.num_envs} episode indices >= 0, got {episodes!r}")
        self.seed = resolve_seed(self._default_seed if seed is None else seed)
        starts = list(range(self.num_envs)) if episodes is None else episodes
        for b, episode in enumerate(starts):  # every slot: each array is written afresh
            self._start_episode(b, episode)
        self._next_episode = max(starts) + 1
        self._ready = True
        return self._observe(np.arange(self.num_envs))

    def _start_episode(self, b: int, episode: int) -> None:
        """Slot ``b`` starts episode ``episode`` of the run seed: the same draws, in the same
        order, as the highway backend (``initial_conditions`` then ``resolve_behavior``)."""
        behavior = None if self.slot_behaviors is None else self.slot_behaviors[b]
        start = episode_start(self.options, episode_rng(self.seed, episode), behavior)
        ic, hv_params = start.conditions, start.hv_params
        s, road, N = self.state, self.road, self.n_vehicles
        # Every array of the slot to its fill value (heading 0, no crash, no impact, timers 0,
        # mission open, time 0 ...), then the episode's start.
        s.clear_slot(b)
        lane_y = ic.lane * self.layout.lane_width
        s.x[b, :N], s.y[b, :N], s.speed[b, :N] = ic.x, lane_y, ic.speed
        s.lane[b, :N] = ic.lane
        s.target[b, :N] = ic.lane
        s.present[b, :N] = ic.present
        M = len(road.obstacles)
        if M:
            s.x[b, N:], s.y[b, N:] = road.obstacles[:, 0], road.obstacles[:, 1]
            s.lane[b, N:] = s.target[b, N:] = road.lane_number(s.x[b, N:], s.y[b, N:])
            s.present[b, N:] = True
        # IDMVehicle timer: (x + y) pi mod LANE_CHANGE_DELAY, from the starting position.
        s.timer[b, :N] = np.mod((ic.x + lane_y) * np.pi, LANE_CHANGE_DELAY)
        all_params = [self.av_params] * self.n_avs + list(hv_params) + [self.av_params] * M
        s.params[:, b] = np.array([[getattr(p, name) for p in all_params] for name in FIELD_RANGES])
        s.acc_max[b] = np.maximum(ACC_MAX, s.params[FIELD["max_accel"], b, :N])
        # MDPVehicle: target speed = the allowed speed closest to the initial speed.
        ts = np.full(N, np.nan)
        ts[road.is_av] = self.target_speeds[speed_to_index(ic.speed[road.is_av], self.target_speeds)]
        s.target_speed[b, :N] = ts
        s.episode[b] = episode

    # -- stepping -----------------------------------------------------------------------------
    def step(self, actions: np.ndarray | None = None) -> tuple[TrafficState, StepInfo]:
        """Advance every slot by one policy step; ended slots start their next episode."""
        if not self._ready:
            raise RuntimeError("call reset() before step()")
        actions = check_actions(actions, self.num_envs, self.n_avs)
        s, road = self.state, self.road
        for frame in range(self.frames_per_step):
            if frame == 0 and actions is not None:
                self._meta_actions(actions)
            self._act(autopilot=actions is None)
            self._integrate()
            self._collide()
            self._after_sub_step(s.time + (frame + 1) * self.sim_dt)  # (B,) seconds
        s.time += self.policy_dt
        s.steps += 1
        B, N = self.num_envs, self.n_vehicles
        end = self.options.end_on_crash
        terminated = np.zeros(B, dtype=bool)
        if mission_crash_ends(end):
            terminated |= (s.crashed[:, :N] & road.is_mission).any(axis=1)
        if self.n_avs:
            av = road.av_index
            terminated |= (s.crashed[:, av] | ~s.present[:, av]).all(axis=1)
            if av_crash_ends(end):
                terminated |= s.crashed[:, av].any(axis=1)
        if end == "any":
            terminated |= s.crashed[:, :N].any(axis=1)
        if self.options.end_on_mission_success:
            terminated |= s.mission_done
        truncated = ~terminated & (s.steps >= self.max_steps)
        state = self._observe(np.arange(B))
        ended = np.nonzero(terminated | truncated)[0]
        ends = EpisodeEnds(B, self.record)
        for b in ended:
            ends.add(b, state.slot(b), self._trajectory(b))
            self._start_episode(b, self._next_episode)
            self._next_episode += 1
        if len(ended):
            state = self._observe(ended)
        return state, ends.info(terminated, truncated)

    def _integrate(self) -> None:
        """``IDMVehicle.step`` / ``Vehicle.step`` of every present vehicle; then its lane."""
        s, N = self.state, self.n_vehicles
        moving = s.present[:, :N]
        everyone = moving.all()
        views = tuple(a[:, :N] for a in (s.x, s.y, s.heading, s.speed))
        # Integrate in place when every vehicle is on the road (the usual case), else on copies.
        x, y, h, v = views if everyone else tuple(a.copy() for a in views)
        s.timer[:, :N] += self.sim_dt
        # Pending impacts (from the previous collision check) move the vehicle and crash it.
        imp = s.impact[:, :N]
        K.bicycle_step(
            x,
            y,
            h,
            v,
            s.steering,
            s.acceleration,
            s.crashed[:, :N],
            self.sim_dt,
            self.speed_floor,
            crashing=imp & moving,
        )
        if imp.any():
            x += np.where(imp, s.impact_x[:, :N], 0.0)
            y += np.where(imp, s.impact_y[:, :N], 0.0)
            s.crashed[:, :N] |= imp & moving
            s.impact[:, :N] = False
        if not everyone:
            for arr, new in zip(views, (x, y, h, v)):
                arr[...] = np.where(moving, new, arr)
        # Lanes are updated at the end of the sub-step (``kernels.end_sub_step``; collisions do not
        # read them).

    def _collide(self) -> None:
        """``Road.step``'s collision pass (``kernels.collide``)."""
        self.kernels.collide(self.state, self.road, self.sim_dt)

    def _after_sub_step(self, t) -> None:
        """The mission decision, then lanes, vehicles leaving the road and the mission's
        resolution (``kernels.end_sub_step``)."""
        self._mission_decision(t)
        self.kernels.end_sub_step(self.state, self.road, t)

    def _mission_decision(self, t) -> None:
        """The first time the mission vehicle's target lane is on its goal's side (merge: a main
        lane; exit: the exit lane), as ``ScenarioEnv._after_sub_step`` records it."""
        s, m, L = self.state, self.road.mission_index, self.layout
        if m < 0:
            return
        decided = L.kind.decided(s.target[:, m], L.aux_lane)
        new = decided & np.isnan(s.mission_decision_time)
        if new.any():
            s.mission_decision_time[...] = np.where(new, t, s.mission_decision_time)

    # -- reporting ----------------------------------------------------------------------------
    def _observe(self, slots) -> TrafficState:
        """The ``TrafficState`` now, recorded as the current frame of each of ``slots``."""
        state = self.state.traffic_state(self.road)
        self._frames.record(state, slots, self.state.steps[slots])
        return state

    def _trajectory(self, b: int) -> Trajectory:
        """The finished episode of slot ``b`` (one frame per policy step), the highway backend's format."""
        s, road = self.state, self.road
        fr = self._frames.episode(b, int(s.steps[b]) + 1)
        present = fr.pop("present")
        arrays = {k: np.where(present, fr[k], np.nan) for k in ("x", "y", "vx", "vy", "heading")}
        lane = np.where(present, fr["lane"], -1)
        # As traffic.recording.Recorder.build(final=True): success once done, else failed.
        status = "none" if not road.is_mission.any() else ("success" if s.mission_done[b] else "failed")
        return Trajectory(
            **arrays,
            lane=lane,
            crashed=fr["crashed"].copy(),
            kind=np.where(road.is_av, "AV", "HV").astype(object),
            is_mission=road.is_mission.copy(),
            dt=self.policy_dt,
            mission_status=status,
            meta={
                "backend": "fast",
                "scenario": self.scenario,
                "seed": self.seed,
                "episode": int(s.episode[b]),
                "mission_decision_time": float(s.mission_decision_time[b]),
            },
        )

    def close(self) -> None:
        pass
