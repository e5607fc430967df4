"""The fast backend: B episodes of a scenario stepped at once as arrays of shape (B, N).

``FastSimulator`` implements the ``traffic.state.BatchedSimulator`` interface (``reset(seed)``,
``step(actions)`` -> ``(TrafficState, StepInfo)``, auto-reset of ended slots with the next episode
index, final ``traffic.metrics.episode_metrics`` in ``StepInfo.episode_metrics``) with the
semantics of the highway backend (``traffic.envs`` on highway-env 1.12.1) written out in the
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
No Python loop runs over vehicles. Neighbour search and the collision pass have a numpy
reference implementation and compiled numba forms (``traffic.fast_numba``, used when numba is
installed; ``SOCIALDRIVE_FAST_KERNELS=numpy`` forces numpy) that compute the same bits.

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

import dataclasses
import math
from typing import Any, Mapping, Sequence

import numpy as np

from . import drivers
from . import fast_kernels as K
from . import fast_numba
from .params import FIELD_RANGES, DriverParamArrays, DriverParams
from .presets import AV_DRIVER_PARAMS, paper as paper_presets
from .scenarios import (END_ON_CRASH, LANE_END_CREEP_SPEED, LANE_END_MARGIN, MAIN_ROAD_START, SCENARIOS,
                        URGENT_MERGE_BRAKING, RoadLayout, VEHICLE_LENGTH, VEHICLE_WIDTH, check_av_target_speeds, check_choice, check_speed_floor, check_urgent_merge,
                        default_layout, initial_conditions, layout_defaults, mission_driver, mission_of,
                        resolve_behavior, resolve_seed, spread_to_equilibrium_gaps)
from .metrics import episode_metrics
from .state import (FASTER, LANE_LEFT, LANE_RIGHT, SLOWER, StepInfo, TrafficState,
                    check_actions, episode_rng)
from .trajectory import Trajectory

# IDMVehicle / MDPVehicle constants (highway_env.vehicle.behavior, controller).
ACC_MAX = 6.0                      # [m/s^2], raised per vehicle to max(6, max_accel)
LANE_CHANGE_DELAY = 1.0            # [s]
ON_LANE_MARGIN = 1.0               # [m], Road.neighbour_vehicles uses on_lane(margin=1)
OBSTACLE_LENGTH = 2.0              # [m], highway-env Obstacle (RoadObject.LENGTH, WIDTH)
OBSTACLE_WIDTH = 2.0

#: Scenario options besides the road (``RoadLayout``) options, with their defaults.
SIM_DEFAULTS: dict[str, Any] = {
    "simulation_frequency": 15,
    "policy_frequency": 1,
    "duration": None,                 # [s]; None: the layout's (dense 20, paper 18)
    "mission": "HV",
    # The mission HV's preset name | DriverParams | None (its own draw) | "auto": dense the
    # moderate preset, paper the authors' mission driver (scenarios.PAPER_MISSION_DRIVER).
    "mission_behavior": "auto",
    "av_target_speeds": None,         # [m/s] the AVs' FASTER / SLOWER grid; None: the layout's
    "speed_floor": 0.0,               # [m/s] no vehicle that has not crashed drives slower (10: the authors')
    "urgent_merge_distance": 0.0,     # [m] merge: within it of the lane end the merger forces in; 0 off
    "urgent_merge_braking": URGENT_MERGE_BRAKING,  # [m/s^2] ... accepting a follower braking up to this
    "end_on_mission_success": False,
    "end_on_crash": "all_avs",        # which crash ends an episode besides the mission vehicle's (END_ON_CRASH)
}
ROAD_OPTIONS = tuple(f for f in RoadLayout.__dataclass_fields__ if f != "scenario")
_FIELD = {name: k for k, name in enumerate(FIELD_RANGES)}


def default_kernels() -> str:
    """``"numba"`` when numba is installed, else ``"numpy"``; the environment variable
    ``SOCIALDRIVE_FAST_KERNELS=numpy`` forces the numpy reference path."""
    import os

    choice = os.environ.get("SOCIALDRIVE_FAST_KERNELS", "auto")
    check_choice("SOCIALDRIVE_FAST_KERNELS", choice, ("auto", "numpy", "numba"))
    if choice == "numba" and not fast_numba.AVAILABLE:
        raise ValueError("SOCIALDRIVE_FAST_KERNELS=numba but numba is not installed (pip install numba)")
    return "numba" if choice != "numpy" and fast_numba.AVAILABLE else "numpy"


def default_config() -> dict[str, Any]:
    """Every scenario option of the fast backend and its default (road options from ``RoadLayout``)."""
    return dict(SIM_DEFAULTS)


def _check_positive_int(name: str, value) -> int:
    if isinstance(value, bool) or not float(value).is_integer() or int(value) < 1:
        raise ValueError(f"{name}={value!r} must be an integer >= 1")
    return int(value)


class FastSimulator:
    """Vectorised simulator of B episodes of ``scenario`` (``"merge"`` | ``"exit"``).

    Parameters mirror ``traffic.make_simulator``: ``behavior`` is a preset name, ``"mixed"``, one
    ``DriverParams`` or a list with one per HV; ``presets`` the preset table (default: the
    paper's); ``record=True`` hands out each finished episode's ``Trajectory`` in
    ``StepInfo.trajectories``. ``config``: ``simulation_frequency`` (15 Hz),
    ``policy_frequency`` (1 Hz), ``duration`` (20 s), ``mission`` (``"HV"`` | ``"AV"``),
    ``av_target_speeds`` (20, 25, 30 m/s), ``end_on_mission_success`` (False) and the road options of ``RoadLayout`` (``lanes`` ...).
    """

    def __init__(self, scenario: str, behavior, num_envs: int = 1, n_avs: int = 4, n_hvs: int = 18,
                 seed: int | None = None, presets: Mapping[str, DriverParams] | None = None,
                 record: bool = False, slot_behaviors: Sequence | None = None, **config):
        check_choice("scenario", scenario, SCENARIOS)
        self.num_envs = _check_positive_int("num_envs", num_envs)
        unknown = set(config) - set(SIM_DEFAULTS) - set(ROAD_OPTIONS)
        if unknown:
            raise ValueError(f"unknown scenario option(s) {', '.join(sorted(unknown))}; accepted: "
                             f"{', '.join((*SIM_DEFAULTS, *ROAD_OPTIONS))}")
        self.config = {**SIM_DEFAULTS, **{k: v for k, v in config.items() if k in SIM_DEFAULTS}}
        self.layout = default_layout(scenario, **{k: v for k, v in config.items() if k in ROAD_OPTIONS})
        for k, v in layout_defaults(self.layout.layout).items():
            if self.config[k] is None:
                self.config[k] = v
        self.speed_floor = check_speed_floor(self.config["speed_floor"])
        check_choice("end_on_crash", self.config["end_on_crash"], END_ON_CRASH)
        self.scenario = scenario
        sim_f = _check_positive_int("simulation_frequency", self.config["simulation_frequency"])
        pol_f = _check_positive_int("policy_frequency", self.config["policy_frequency"])
        if sim_f % pol_f:
            raise ValueError(f"simulation_frequency={sim_f} must be a multiple of policy_frequency={pol_f}")
        duration = float(self.config["duration"])
        if not duration > 0 or not math.isfinite(duration):
            raise ValueError(f"duration={self.config['duration']!r} must be > 0 s")
        self.config["mission"] = mission_of(scenario, self.config["mission"])
        #: The AVs' meta-action target speeds [m/s] (evenly spaced; see ``traffic.scenarios``).
        self.target_speeds = np.array(check_av_target_speeds(self.config["av_target_speeds"]))
        self.config["av_target_speeds"] = tuple(self.target_speeds.tolist())
        self.urgent_distance, self.urgent_braking = check_urgent_merge(self.config["urgent_merge_distance"],
                                                                       self.config["urgent_merge_braking"])
        self.sim_dt = 1.0 / sim_f
        self.policy_dt = 1.0 / pol_f
        self.frames_per_step = sim_f // pol_f
        self.duration = duration
        self.max_steps = int(math.ceil(duration * pol_f - 1e-9))
        self.behavior = behavior
        self.presets = dict(presets) if presets is not None else paper_presets()
        self.av_params = AV_DRIVER_PARAMS
        self.record = bool(record)
        #: "numba" | "numpy": which implementation of the neighbour search and the collision
        #: pass runs (the same numbers either way; see ``traffic.fast_numba``).
        self.kernels = default_kernels()
        self._default_seed = seed
        # Check the counts and the behaviour now (a clear error before any episode runs).
        probe = np.random.default_rng(0)
        ic = initial_conditions(self.layout, n_avs, n_hvs, probe, mission=self.config["mission"])
        resolve_behavior(behavior, int(n_hvs), probe, self.presets)
        #: Optional HV behaviour per slot (a sweep runs many parameter sets in one batch); a slot
        #: keeps its behaviour across auto-resets. None: every slot drives ``behavior``.
        self.slot_behaviors = None if slot_behaviors is None else list(slot_behaviors)
        if self.slot_behaviors is not None:
            if len(self.slot_behaviors) != self.num_envs:
                raise ValueError(f"slot_behaviors must hold one behaviour per slot ({self.num_envs}), "
                                 f"got {len(self.slot_behaviors)}")
            for b in self.slot_behaviors:
                resolve_behavior(b, int(n_hvs), probe, self.presets)
        self.mission_params = self._mission_params()
        self.n_avs, self.n_hvs = int(n_avs), int(n_hvs)
        self.n_vehicles = self.n_avs + self.n_hvs
        self.is_av = ic.kind == "AV"
        self.is_mission = ic.is_mission.copy()
        self.mission_index = ic.mission_index
        self._build_road()
        self.seed: int | None = None
        self._next_episode = 0
        self._ready = False

    def _mission_params(self) -> DriverParams | None:
        return mission_driver(self.config["mission_behavior"], self.layout, self.presets)

    # -- road -------------------------------------------------------------------------------
    def _build_road(self) -> None:
        """Lanes 0..lanes-1 (main, continuous in x) and the auxiliary lane ``lanes`` with its x
        extent; static columns for the lane-end obstacle (merge)."""
        L = self.layout
        n_l = L.lanes + 1
        self.n_lanes = n_l
        self.lane_y = np.arange(n_l) * L.lane_width
        self.lane_x0 = np.zeros(n_l)
        self.lane_x1 = np.full(n_l, L.length)
        if L.scenario == "merge":
            self.lane_x0[L.aux_lane], self.lane_x1[L.aux_lane] = L.ramp_start, L.aux_end
            self.obstacles = np.array([[L.aux_end, L.aux_lane * L.lane_width]])
        else:
            self.lane_x0[L.aux_lane], self.lane_x1[L.aux_lane] = L.aux_start, L.ramp_end
            self.obstacles = np.zeros((0, 2))
        N, M = self.n_vehicles, len(self.obstacles)
        self.n_total = N + M
        self.length = np.r_[np.full(N, VEHICLE_LENGTH), np.full(M, OBSTACLE_LENGTH)]
        self.width = np.r_[np.full(N, VEHICLE_WIDTH), np.full(M, OBSTACLE_WIDTH)]
        self.diagonal = np.sqrt(self.length ** 2 + self.width ** 2)  # RoadObject.diagonal
        self.is_vehicle = np.r_[np.ones(N, bool), np.zeros(M, bool)]
        self._cols = np.arange(self.n_total)
        iu, ju = np.triu_indices(self.n_total, k=1)
        keep = self.is_vehicle[iu]          # obstacle-obstacle pairs never matter
        self._pairs = (iu[keep], ju[keep])
        # Only the exit's mission vehicle may change into the auxiliary lane (the merge's mission
        # vehicle starts there and never goes back): ``LaneMixin.may_enter``.
        self._may_enter_aux = self.is_mission & (L.scenario == "exit")
        self._mission_av = bool((self.is_av & self.is_mission).any())
        self._av_index = np.nonzero(self.is_av)[0]
        # Where the auxiliary lane exists (``ScenarioNetwork.aux_range``).
        self.aux_range = (L.ramp_start, L.aux_end) if L.scenario == "merge" else (L.aux_start, L.ramp_end)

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
        B, Nt, N = self.num_envs, self.n_total, self.n_vehicles
        f = lambda v=0.0: np.full((B, Nt), v, dtype=float)  # noqa: E731
        self.x, self.y, self.heading, self.speed = f(), f(), f(), f()
        self.lane = np.zeros((B, Nt), dtype=np.int64)
        self.target = np.zeros((B, Nt), dtype=np.int64)
        self.crashed = np.zeros((B, Nt), dtype=bool)
        self.present = np.zeros((B, Nt), dtype=bool)
        self.timer = f()
        self.target_speed = f(np.nan)
        self.impact_x, self.impact_y = f(), f()
        self.impact = np.zeros((B, Nt), dtype=bool)
        # Per object; the obstacle columns carry the AV parameters, as highway-env's vehicles
        # predict any entity without parameters with them (it only ever has speed 0).
        self.params = np.zeros((len(FIELD_RANGES), B, Nt))  # fields in FIELD_RANGES order
        self.acc_max = np.zeros((B, N))
        self.time = np.zeros(B)
        self.steps = np.zeros(B, dtype=np.int64)
        self.episode = np.zeros(B, dtype=np.int64)
        self.mission_done = np.zeros(B, dtype=bool)
        self.mission_time = np.full(B, np.nan)
        self.mission_decision_time = np.full(B, np.nan)
        self.mission_failed = np.zeros(B, dtype=bool)
        self._bb = np.repeat(np.arange(B), N)
        self._ii = np.tile(np.arange(N), B)
        T = self.max_steps + 1
        self._frames = {k: np.zeros((T, B, N)) for k in ("x", "y", "vx", "vy", "heading")}
        self._frames["lane"] = np.zeros((T, B, N), dtype=np.int64)
        self._frames["crashed"] = np.zeros((T, B, N), dtype=bool)
        self._frames["present"] = np.zeros((T, B, N), dtype=bool)
        starts = list(range(B)) if episodes is None else episodes
        for b, episode in enumerate(starts):
            self._start_episode(b, episode)
        self._next_episode = max(starts) + 1
        self._ready = True
        state = self._state()
        self._record_frame(state, np.arange(B))
        return state

    def _start_episode(self, b: int, episode: int) -> None:
        """Slot ``b`` starts episode ``episode`` of the run seed: the same draws, in the same
        order, as the highway backend (``initial_conditions`` then ``resolve_behavior``)."""
        rng = episode_rng(self.seed, episode)
        ic = initial_conditions(self.layout, self.n_avs, self.n_hvs, rng, mission=self.config["mission"])
        behavior = self.behavior if self.slot_behaviors is None else self.slot_behaviors[b]
        hv_params = list(resolve_behavior(behavior, self.n_hvs, rng, self.presets))
        if self.config["mission"] == "HV" and self.mission_params is not None:
            hv_params[ic.mission_index - self.n_avs] = self.mission_params
        spread_to_equilibrium_gaps(self.layout, ic, [self.av_params] * self.n_avs + hv_params)
        N, L = self.n_vehicles, self.layout
        lane_y = ic.lane * L.lane_width
        self.x[b, :N], self.y[b, :N], self.speed[b, :N] = ic.x, lane_y, ic.speed
        self.heading[b] = 0.0
        self.lane[b, :N] = ic.lane
        self.target[b, :N] = ic.lane
        self.crashed[b] = False
        self.present[b, :N] = True
        self.impact[b] = False
        self.impact_x[b] = self.impact_y[b] = 0.0
        M = len(self.obstacles)
        if M:
            self.x[b, N:], self.y[b, N:] = self.obstacles[:, 0], self.obstacles[:, 1]
            self.speed[b, N:] = 0.0
            self.lane[b, N:] = self.target[b, N:] = self._lane_number(self.x[b, N:], self.y[b, N:])
            self.present[b, N:] = True
        # IDMVehicle timer: (x + y) pi mod LANE_CHANGE_DELAY, from the starting position.
        self.timer[b] = 0.0
        self.timer[b, :N] = np.mod((ic.x + lane_y) * np.pi, LANE_CHANGE_DELAY)
        all_params = [self.av_params] * self.n_avs + list(hv_params) + [self.av_params] * M
        self.params[:, b] = np.array([[getattr(p, name) for p in all_params] for name in FIELD_RANGES])
        self.acc_max[b] = np.maximum(ACC_MAX, self.params[_FIELD["max_accel"], b, :N])
        # MDPVehicle: target speed = the allowed speed closest to the initial speed.
        ts = np.full(N, np.nan)
        ts[self.is_av] = self.target_speeds[_speed_to_index(ic.speed[self.is_av], self.target_speeds)]
        self.target_speed[b, :N] = ts
        self.time[b] = 0.0
        self.steps[b] = 0
        self.episode[b] = episode
        self.mission_done[b] = False
        self.mission_failed[b] = False
        self.mission_time[b] = np.nan
        self.mission_decision_time[b] = np.nan

    # -- lanes and neighbours -----------------------------------------------------------------
    def _lane_number(self, x, y):
        """The scenario lane of a position (``ScenarioNetwork.number_of``): the nearest lane
        centre, the auxiliary lane only within 5 m of its extent (else the rightmost main lane)."""
        L = self.layout
        n = K._clip(np.round(np.asarray(y) / L.lane_width), 0, L.lanes).astype(np.int64)
        aux = n == L.lanes
        if aux.any():
            lo, hi = self.aux_range
            n = np.where(aux & ~((x >= lo - 5.0) & (x <= hi + 5.0)), L.lanes - 1, n)
        return n

    def _membership(self):
        """(B, L, Nt) whether each object counts as on each lane for neighbour search:
        ``|y - lane y| <= w/2 + 1 m`` (highway-env's ``on_lane`` margin), present objects only.
        With the numba kernels: the x order of each slot's objects instead (``sort_by_x``),
        membership being tested as they search."""
        if self.kernels == "numba":
            return fast_numba.sort_by_x(self.x)
        half = self.layout.lane_width / 2.0 + ON_LANE_MARGIN
        on = np.abs(self.y[:, None, :] - self.lane_y[None, :, None]) <= half
        on &= self.present[:, None, :]
        return on

    def _neighbours(self, on, b, i, q):
        """Leader (nearest with x >= x_i) and follower (nearest with x < x_i) of vehicle ``i`` of
        slot ``b`` on lane ``q`` (flat index arrays of one length): columns, -1 for none."""
        if self.kernels == "numba":
            order, rank = on  # see _membership
            return fast_numba.neighbours(self.x, self.y, self.present, self.lane_y,
                                         self.layout.lane_width / 2.0 + ON_LANE_MARGIN,
                                         np.asarray(b, dtype=np.int64), np.asarray(i, dtype=np.int64),
                                         np.asarray(q, dtype=np.int64), order, rank)
        mask = on[b, q]                                   # (M, Nt)
        ds = self.x[b] - self.x[b, i][:, None]
        mask = mask & (self._cols[None, :] != i[:, None])
        ahead = mask & (ds >= 0.0)
        behind = mask & (ds < 0.0)
        front = np.argmin(np.where(ahead, ds, np.inf), axis=1)
        rear = np.argmax(np.where(behind, ds, -np.inf), axis=1)
        front = np.where(ahead.any(axis=1), front, -1)
        rear = np.where(behind.any(axis=1), rear, -1)
        return front, rear

    def _is_side_lane(self, lane, x, side):
        """Whether ``lane + side`` is a side lane of the section the vehicle is in
        (``RoadNetwork.side_lanes`` of its lane index; every such lane is reachable): main
        lanes among themselves everywhere, the auxiliary lane beside the rightmost main lane in
        the section ``aux_start <= x <= aux_end`` only."""
        L = self.layout
        cand = lane + side
        in_bc = (x >= L.aux_start) & (x <= L.aux_end)
        aux_in_bc = (x >= L.aux_start) if L.scenario == "merge" else (x <= L.aux_end)
        main = lane < L.lanes
        ok_main = main & (cand >= 0) & ((cand < L.lanes) | ((cand == L.lanes) & in_bc))
        ok_aux = (lane == L.lanes) & aux_in_bc & (side == -1)
        return ok_main | ok_aux

    def _param_rows(self, b, i) -> DriverParamArrays:
        """The parameters of objects (b, i) (index arrays of one shape), fields as arrays."""
        flat = self.params.reshape(len(FIELD_RANGES), -1)
        return DriverParamArrays(*np.take(flat, np.asarray(b) * self.n_total + np.asarray(i), axis=1))

    def _idm(self, b, ego, front, judge=None):
        """IDM acceleration of ``ego`` toward ``front`` (-1: free road) with the parameters of
        ``judge`` (default: the ego's own; the desired speed is always the ego's, as highway-env's
        ``IDMVehicle.acceleration``), as ``highway_vehicles.idm_of``: bumper-to-bumper gap
        (centre distance minus half of each length), approach rate = speed difference. No ego
        (-1) gives 0."""
        if self.kernels == "numba":
            ego = np.asarray(ego, dtype=np.int64)
            judge = np.maximum(ego, 0) if judge is None else np.asarray(judge, dtype=np.int64)
            v_e, gap, approach, rows, valid = fast_numba.idm_inputs(
                self.x, self.speed, self.length, self.params, np.asarray(b, dtype=np.int64),
                ego, np.asarray(front, dtype=np.int64), judge, self.n_vehicles, LANE_END_MARGIN,
                _FIELD["desired_speed"])
            acc = drivers.idm_acceleration(DriverParamArrays(*rows), v_e, gap, approach)
            return np.where(valid, acc, 0.0)
        valid = ego >= 0
        e = np.where(valid, ego, 0)
        has = front >= 0
        fr = np.where(has, front, 0)
        v_e = self.speed[b, e]
        gap = np.where(has, self.x[b, fr] - self.x[b, e] - 0.5 * (self.length[e] + self.length[fr]), np.inf)
        gap = np.where(fr >= self.n_vehicles, gap - LANE_END_MARGIN, gap)  # the lane end, seen closer
        approach = np.where(has, v_e - self.speed[b, fr], 0.0)
        rows = self._param_rows(b, e)
        if judge is not None:  # the judge's a, b, T0, d0, delta with the ego's own desired speed
            rows = dataclasses.replace(self._param_rows(b, judge), desired_speed=rows.desired_speed)
        acc = drivers.idm_acceleration(rows, v_e, gap, approach)
        return np.where(valid, acc, 0.0)

    # -- stepping -----------------------------------------------------------------------------
    def step(self, actions: np.ndarray | None = None) -> tuple[TrafficState, StepInfo]:
        """Advance every slot by one policy step; ended slots start their next episode."""
        if not self._ready:
            raise RuntimeError("call reset() before step()")
        actions = check_actions(actions, self.num_envs, self.n_avs)
        for frame in range(self.frames_per_step):
            if frame == 0 and actions is not None:
                self._meta_actions(actions)
            self._act(autopilot=actions is None)
            self._integrate()
            self._collide()
            self._after_sub_step(self.time + (frame + 1) * self.sim_dt)  # (B,) seconds
        self.time += self.policy_dt
        self.steps += 1
        B = self.num_envs
        mission_crashed = (self.crashed[:, :self.n_vehicles] & self.is_mission).any(axis=1)
        terminated = mission_crashed.copy()
        if self.n_avs:
            av = np.nonzero(self.is_av)[0]
            terminated |= (self.crashed[:, av] | ~self.present[:, av]).all(axis=1)
            if self.config["end_on_crash"] == "av":
                terminated |= self.crashed[:, av].any(axis=1)
        if self.config["end_on_crash"] == "any":
            terminated |= self.crashed[:, :self.n_vehicles].any(axis=1)
        if self.config["end_on_mission_success"]:
            terminated |= self.mission_done
        truncated = ~terminated & (self.steps >= self.max_steps)
        state = self._state()
        self._record_frame(state, np.arange(B))
        ended = np.nonzero(terminated | truncated)[0]
        final_state: list[TrafficState | None] = [None] * B
        metrics: list[dict[str, Any] | None] = [None] * B
        trajectories: list[Any] = [None] * B
        for b in ended:
            final_state[b] = state.slot(b)
            traj = self._trajectory(b)
            metrics[b] = episode_metrics(traj)
            if self.record:
                trajectories[b] = traj
            self._start_episode(b, self._next_episode)
            self._next_episode += 1
        if len(ended):
            state = self._state()
            self._record_frame(state, ended)
        return state, StepInfo(terminated=terminated, truncated=truncated, final_state=final_state,
                               episode_metrics=metrics, trajectories=trajectories if self.record else [])

    def _target_section(self, target, x):
        """(x0, x1, lanes) of the road section holding each target lane, as highway-env's
        ``follow_road`` advances it (to the next section once ``x > x1 - VEHICLE_LENGTH / 2``)."""
        L = self.layout
        lead = x + VEHICLE_LENGTH / 2.0
        aux = target == L.aux_lane
        if L.scenario == "merge":
            first_end = L.aux_start
            first_x0 = np.where(aux, L.ramp_start, MAIN_ROAD_START)
            first_n = np.where(aux, 1, L.lanes)
            third_x0, third_x1, third_n = L.aux_end, L.length, L.lanes
        else:
            first_end, first_x0, first_n = L.aux_start, MAIN_ROAD_START, L.lanes
            third_x0 = L.aux_end
            third_x1 = np.where(aux, L.ramp_end, L.length)
            third_n = np.where(aux, 1, L.lanes)
        in_first = lead <= first_end
        in_second = ~in_first & (lead <= L.aux_end)
        x0 = np.where(in_first, first_x0, np.where(in_second, L.aux_start, third_x0))
        x1 = np.where(in_first, first_end, np.where(in_second, L.aux_end, third_x1))
        n = np.where(in_first, first_n, np.where(in_second, L.lanes + 1, third_n))
        return x0, x1, n

    def _meta_actions(self, actions) -> None:
        """``MDPVehicle.act`` of each AV: FASTER/SLOWER move the speed index of the current
        speed by one; LANE_LEFT/RIGHT move the target lane by one within its road section when
        the new lane is reachable (a non-mission AV's move into the auxiliary lane is ignored)."""
        L = self.layout
        av = np.nonzero(self.is_av)[0]
        spd = self.speed[:, av]
        idx = _speed_to_index(spd, self.target_speeds)
        faster, slower = actions == FASTER, actions == SLOWER
        new_idx = np.clip(np.where(faster, idx + 1, idx - 1), 0, len(self.target_speeds) - 1)
        ts = self.target_speed[:, av]
        self.target_speed[:, av] = np.where(faster | slower, self.target_speeds[new_idx], ts)
        x, y = self.x[:, av], self.y[:, av]
        tgt = self._follow_road(self.target[:, av], x)
        step = np.where(actions == LANE_LEFT, -1, np.where(actions == LANE_RIGHT, 1, 0))
        x0, x1, n_sec = self._target_section(tgt, x)
        # Lane ids within the section: the single-lane ramps have id 0, other lanes their number.
        single = n_sec == 1
        cand = np.where(single, tgt, np.clip(tgt + step, 0, n_sec - 1))
        allowed = (cand != L.aux_lane) | single | self._may_enter_aux[av][None, :]
        reachable = ((np.abs(y - self.lane_y[cand]) <= 2.0 * L.lane_width)
                     & (x - x0 >= 0.0) & (x - x0 < x1 - x0 + VEHICLE_LENGTH))
        ok = (step != 0) & allowed & reachable & self.present[:, av]
        self.target[:, av] = np.where(ok, cand, tgt)

    def _follow_road(self, target, x):
        """``ControlledVehicle.follow_road``: the merge lane's continuation past its end is the
        rightmost main lane (the only lane after node c); every other lane keeps its number."""
        L = self.layout
        if L.scenario == "merge":
            return np.where((target == L.aux_lane) & (x > L.aux_end - VEHICLE_LENGTH / 2.0), L.lanes - 1, target)
        return target

    def _act(self, autopilot: bool) -> None:
        """``Road.act``: every vehicle's decisions (lane-change policy, steering, acceleration).

        Neighbour queries and IDM evaluations are batched: one query (and one IDM batch) for every
        vehicle's current lane together with the target lanes of changes in progress, one for all
        lane-change candidates; a change decided now reuses its candidate's IDM toward the new
        leader, which is what highway-env computes for the target lane after the decision."""
        if self.kernels == "numba":
            return self._act_fused(autopilot)
        B, N = self.num_envs, self.n_vehicles
        on = self._membership()
        lane = self.lane[:, :N]
        alive = self.present[:, :N] & ~self.crashed[:, :N]
        self.target[:, :N] = np.where(alive, self._follow_road(self.target[:, :N], self.x[:, :N]), self.target[:, :N])
        target = self.target[:, :N]
        cb, ci = np.nonzero(target != lane)
        b = np.concatenate([self._bb, cb])
        i = np.concatenate([self._ii, ci])
        front, rear = self._neighbours(on, b, i, np.concatenate([lane.ravel(), target[cb, ci]]))
        acc_all = self._idm(b, i, front)
        BN = B * N
        front_cur, rear_cur, acc_cur = front[:BN].reshape(B, N), rear[:BN].reshape(B, N), acc_all[:BN].reshape(B, N)
        acc_target = np.full((B, N), np.inf)
        acc_target[cb, ci] = acc_all[BN:]
        self._lane_change_policy(on, alive, front_cur, rear_cur, acc_cur, acc_target, autopilot)
        target = self.target[:, :N]
        steering = K.steering_control(self.y[:, :N], self.heading[:, :N], self.speed[:, :N], self.lane_y[target])
        # Longitudinal: IDM toward the current lane's leader, and the target lane's while changing.
        acc = self._longitudinal(lane, target, front_cur, acc_cur, acc_target)
        if self.n_avs and not autopilot:
            av = self.is_av
            acc[:, av] = K.speed_control(self.speed[:, :N][:, av], self.target_speed[:, :N][:, av])
        self._steering = steering
        self._acceleration = acc

    def _act_fused(self, autopilot: bool) -> None:
        """``_act`` with the compiled kernels: the candidate lane changes are selected first
        (they depend on timers and lanes only), so that one neighbour query and one IDM batch
        serve the current lanes, the target lanes of changes in progress and every candidate.
        The same decisions, in the same order, as ``_act`` / ``_lane_change_policy``."""
        B, N = self.num_envs, self.n_vehicles
        L = self.layout
        order_rank = fast_numba.sort_by_x(self.x)
        lane = self.lane[:, :N]
        alive = self.present[:, :N] & ~self.crashed[:, :N]
        self.target[:, :N] = np.where(alive, self._follow_road(self.target[:, :N], self.x[:, :N]), self.target[:, :N])
        old_target = self.target[:, :N].copy()
        cb, ci = np.nonzero(old_target != lane)
        kb, ki, sides, is_route = fast_numba.lane_change_candidates(
            lane, old_target, self.x, self.speed, self.timer, alive, self.is_av, self.is_mission,
            self._may_enter_aux, bool(autopilot and self._mission_av), LANE_CHANGE_DELAY, L.lanes,
            float(L.aux_start), float(L.aux_end), L.scenario == "merge", bool(L.hv_lane_changes))
        cand = lane[kb, ki] + sides
        BN, nc, m = B * N, len(cb), len(kb)
        front, rear = self._neighbours(order_rank, np.concatenate([self._bb, cb, kb]),
                                       np.concatenate([self._ii, ci, ki]),
                                       np.concatenate([lane.ravel(), old_target[cb, ci], cand]))
        front_cur, rear_cur = front[:BN].reshape(B, N), rear[:BN].reshape(B, N)
        new_pre, new_fol = front[BN + nc:], rear[BN + nc:]
        old_pre, old_fol = front_cur[kb, ki], rear_cur[kb, ki]
        # One IDM batch: current lanes, target lanes of changes in progress, then for the
        # candidates a'_ego, a_n, a'_n, a_o, a'_o judged with the deciding driver's parameters.
        acc_all = self._idm(np.concatenate([self._bb, cb] + [kb] * 5),
                            np.concatenate([self._ii, ci, ki, new_fol, new_fol, old_fol, old_fol]),
                            np.concatenate([front[:BN + nc], new_pre, new_pre, ki, ki, old_pre]),
                            judge=np.concatenate([self._ii, ci] + [ki] * 5))
        acc_cur = acc_all[:BN].reshape(B, N)
        acc_target = np.full((B, N), np.inf)
        acc_target[cb, ci] = acc_all[BN:BN + nc]
        new_target = old_target.copy()
        if m:
            a = acc_all[BN + nc:]
            a_ego_new, a_n, a_n_new, a_o, a_o_new = a[:m], a[m:2 * m], a[2 * m:3 * m], a[3 * m:4 * m], a[4 * m:]
            accept = np.asarray(drivers.mobil_accepts(self._param_rows(kb, ki), acc_cur[kb, ki], a_ego_new, a_n,
                                                      a_n_new, a_o, a_o_new), dtype=bool)
            accept = np.where(is_route, self._route_accepts(kb, ki, a_n_new, a_ego_new), accept)
            new_target[kb[accept], ki[accept]] = cand[accept]      # left first: right overrides
            acc_target[kb[accept], ki[accept]] = a_ego_new[accept]
        changing = alive & ~self.is_av[None, :] & (lane != old_target)
        if changing.any():
            self._abort(changing, lane, old_target, new_target)
        self.target[:, :N] = new_target
        target = new_target
        steering = K.steering_control(self.y[:, :N], self.heading[:, :N], self.speed[:, :N], self.lane_y[target])
        acc = self._longitudinal(lane, target, front_cur, acc_cur, acc_target)
        if self.n_avs and not autopilot:
            av = self._av_index
            acc[:, av] = K.speed_control(self.speed[:, av], self.target_speed[:, av])
        self._steering = steering
        self._acceleration = acc

    def _longitudinal(self, lane, target, front_cur, acc_cur, acc_target):
        """IDM toward the current lane's leader and, while changing lane, the smaller of that and
        the target lane's; clipped to ``+-acc_max``. Deadlock fix (``LANE_END_CREEP_SPEED``): the
        mission vehicle leaving the ending lane below the creep speed ignores the lane end."""
        changing = target != lane
        acc = np.where(changing, np.minimum(acc_cur, acc_target), acc_cur)
        m = self.mission_index
        if m < 0:
            return K._clip(acc, -self.acc_max, self.acc_max)
        creep = (changing[:, m] & (front_cur[:, m] >= self.n_vehicles)
                 & (self.speed[:, m] < LANE_END_CREEP_SPEED))
        if creep.any():
            acc[:, m] = np.where(creep, acc_target[:, m], acc[:, m])
        return K._clip(acc, -self.acc_max, self.acc_max)

    def _goal_direction(self, lane):
        """+1 / -1: the side the mission vehicle must move to; 0 on its goal lane."""
        L = self.layout
        if L.scenario == "merge":
            return np.where(lane == L.aux_lane, -1, 0)
        return np.where(lane < L.aux_lane, 1, 0)

    def _lane_change_policy(self, on, alive, front_cur, rear_cur, acc_cur, acc_target, autopilot: bool) -> None:
        """``DriverVehicle.change_lane_policy`` of every HV and the autopilot mission AV's route.

        Every ``LANE_CHANGE_DELAY`` of its timer a vehicle keeping its lane tries each side lane,
        left then right (a later acceptance overrides): MOBIL (``traffic.drivers.mobil_accepts``,
        every acceleration predicted with the deciding driver's parameters, a missing follower
        contributing 0), or for the mission vehicle off its goal lane the route rule (new
        follower ``a'_n > -b_safe`` and itself ``a'_ego > -b_safe``, also when stopped)."""
        N = self.n_vehicles
        L = self.layout
        lane = self.lane[:, :N]
        old_target = self.target[:, :N].copy()
        new_target = old_target.copy()
        keeping = lane == old_target
        hv = alive & ~self.is_av[None, :]
        due = keeping & (self.timer[:, :N] > LANE_CHANGE_DELAY)
        deciders = hv
        if autopilot and self._mission_av:
            deciders = hv.copy()
            deciders[:, self.mission_index] |= alive[:, self.mission_index]
        due &= deciders
        if due.any():
            # Work on the (few) vehicles whose timer fired.
            db, di = np.nonzero(due)
            self.timer[db, di] = 0.0
            lane_d, x_d = lane[db, di], self.x[db, di]
            mission = self.is_mission[di]
            direction = np.where(mission, self._goal_direction(lane_d), 0)
            route = direction != 0
            mobil = ~route & ~self.is_av[di] & (np.abs(self.speed[db, di]) >= 1.0) & bool(L.hv_lane_changes)
            if L.scenario == "exit":  # the exit's mission vehicle stays on the exit lane
                mobil &= ~(mission & (lane_d == L.aux_lane))
            picks, sides, flags = [], [], []
            for side in (-1, 1):  # left first: a later (right) acceptance overrides
                side_ok = self._is_side_lane(lane_d, x_d, side)
                ok_route = route & side_ok & (direction == side)
                # Only the exit's mission vehicle may change into the auxiliary lane.
                ok_mobil = mobil & side_ok & ((lane_d + side != L.aux_lane) | self._may_enter_aux[di])
                ok = ok_route | ok_mobil
                k = np.nonzero(ok)[0]
                picks.append(k)
                sides.append(np.full(len(k), side))
                flags.append(ok_route[k])
            k = np.concatenate(picks)
            if len(k):
                self._decide(on, db[k], di[k], np.concatenate(sides), np.concatenate(flags), lane,
                             front_cur, rear_cur, acc_cur, acc_target, new_target)
        changing = hv & ~keeping
        if changing.any():
            self._abort(changing, lane, old_target, new_target)
        self.target[:, :N] = new_target

    def _decide(self, on, b, i, sides, is_route, lane, front_cur, rear_cur, acc_cur, acc_target, new_target) -> None:
        """Evaluate every candidate change (b, i) -> lane + side at once: one neighbour query in
        the candidate lanes, one batch of IDM accelerations, then MOBIL or the route rule."""
        cand = lane[b, i] + sides
        new_pre, new_fol = self._neighbours(on, b, i, cand)
        old_pre, old_fol = front_cur[b, i], rear_cur[b, i]
        m = len(b)
        # a'_ego, a_n, a'_n, a_o, a'_o in one IDM call: (ego, leader) pairs stacked, every one
        # predicted with the deciding driver's parameters (highway-env's IDMVehicle.mobil: a
        # driver judges the followers by its own standards).
        egos = np.concatenate([i, new_fol, new_fol, old_fol, old_fol])
        leaders = np.concatenate([new_pre, new_pre, i, i, old_pre])
        a = self._idm(np.concatenate([b] * 5), egos, leaders, judge=np.concatenate([i] * 5))
        a_ego_new, a_n, a_n_new, a_o, a_o_new = a[:m], a[m:2 * m], a[2 * m:3 * m], a[3 * m:4 * m], a[4 * m:]
        a_ego = acc_cur[b, i]
        accept = np.asarray(drivers.mobil_accepts(self._param_rows(b, i), a_ego, a_ego_new, a_n, a_n_new,
                                                  a_o, a_o_new), dtype=bool)
        accept = np.where(is_route, self._route_accepts(b, i, a_n_new, a_ego_new), accept)
        # Left candidates come first, so a right acceptance written later overrides (fancy
        # assignment keeps the last write of a repeated index).
        new_target[b[accept], i[accept]] = cand[accept]
        acc_target[b[accept], i[accept]] = a_ego_new[accept]   # the IDM toward the new leader

    def _route_accepts(self, b, i, a_n_new, a_ego_new):
        """The mission vehicle's route rule: ``a'_n > -b_follower`` and ``a'_ego > -b_safe``, with
        ``b_follower = max(b_safe, urgent_merge_braking)`` near the merge lane's end (urgent merge)."""
        b_safe = self.params[_FIELD["safe_braking"], b, i]
        b_follower = b_safe
        if self.layout.scenario == "merge" and self.urgent_distance > 0:
            urgent = self.layout.aux_end - self.x[b, i] < self.urgent_distance
            b_follower = np.where(urgent, np.maximum(b_safe, self.urgent_braking), b_safe)
        return (a_n_new > -b_follower) & (a_ego_new > -b_safe)

    def _abort(self, changing, lane, old_target, new_target) -> None:
        """Abort a change in progress when another vehicle changing into the same lane is ahead
        within ``0 < d < d* + length`` (highway-env's rule). highway-env decides vehicle after
        vehicle, so vehicle i sees the decisions of the vehicles before it in the list: iterate
        to the fixed point of that (acyclic) dependence."""
        N = self.n_vehicles
        cb, ci = np.nonzero(changing)
        tgt = old_target[cb, ci]
        before = self._cols[None, :N] < ci[:, None]
        d = self.x[cb, :N] - self.x[cb, ci][:, None]
        v_i = self.speed[cb, ci][:, None]
        p = self._param_rows(cb[:, None], ci[:, None])
        d_star = drivers.desired_gap(p, v_i, v_i - self.speed[cb, :N]) + VEHICLE_LENGTH
        close = (d > 0) & (d < d_star) & self.present[cb, :N] & (self._cols[None, :N] != ci[:, None])
        close &= lane[cb] != tgt[:, None]
        abort = np.zeros(len(cb), dtype=bool)
        decided = new_target.copy()
        for _ in range(N):
            seen = np.where(before, decided[cb], old_target[cb])
            new_abort = (close & (seen == tgt[:, None])).any(axis=1)
            if np.array_equal(new_abort, abort):
                break
            abort = new_abort
            decided = new_target.copy()
            decided[cb[abort], ci[abort]] = lane[cb[abort], ci[abort]]
        new_target[cb[abort], ci[abort]] = lane[cb[abort], ci[abort]]

    def _integrate(self) -> None:
        """``IDMVehicle.step`` / ``Vehicle.step`` of every present vehicle; then its lane."""
        N = self.n_vehicles
        moving = self.present[:, :N]
        everyone = moving.all()
        views = tuple(a[:, :N] for a in (self.x, self.y, self.heading, self.speed))
        # Integrate in place when every vehicle is on the road (the usual case), else on copies.
        x, y, h, v = views if everyone else tuple(a.copy() for a in views)
        self.timer[:, :N] += self.sim_dt
        K.bicycle_step(x, y, h, v, self._steering, self._acceleration, self.crashed[:, :N], self.sim_dt,
                       self.speed_floor)
        # Pending impacts (from the previous collision check) move the vehicle and crash it.
        imp = self.impact[:, :N]
        if imp.any():
            x += np.where(imp, self.impact_x[:, :N], 0.0)
            y += np.where(imp, self.impact_y[:, :N], 0.0)
            self.crashed[:, :N] |= imp & moving
            self.impact[:, :N] = False
        if not everyone:
            for arr, new in zip(views, (x, y, h, v)):
                arr[...] = np.where(moving, new, arr)
        if self.kernels == "numba":
            return  # lanes are updated by fast_numba.after_sub_step (collisions do not read them)
        lanes = self._lane_number(self.x[:, :N], self.y[:, :N])
        self.lane[:, :N] = lanes if everyone else np.where(moving, lanes, self.lane[:, :N])

    def _collide(self) -> None:
        """``Road.step`` collisions: every pair (i < j) of present objects; an intersection crashes
        both, a predicted one within dt gives each half the separating translation (all of it
        against an obstacle), applied at the next step (which also marks the crash)."""
        Nt, N = self.n_total, self.n_vehicles
        dt = self.sim_dt
        if self.kernels == "numba":
            fast_numba.collide(self.x, self.y, np.cos(self.heading), np.sin(self.heading), self.speed, self.present,
                               self.length, self.width, self.diagonal, N, dt, self.crashed, self.impact,
                               self.impact_x, self.impact_y)
            return
        iu, ju = self._pairs
        dx, dy = self.x[:, ju] - self.x[:, iu], self.y[:, ju] - self.y[:, iu]
        reach = (self.diagonal[iu] + self.diagonal[ju]) / 2.0 + self.speed[:, iu] * dt
        # A cheap superset first (squared distances), then highway-env's exact pre-check
        # ``norm(p_j - p_i) > reach`` (numpy's norm, bit for bit) on the few candidates.
        cand = (dx * dx + dy * dy <= (np.abs(reach) + 1e-6) ** 2) & self.present[:, iu] & self.present[:, ju]
        if not cand.any():
            return
        pb, pk = np.nonzero(cand)
        dxc, dyc = dx[pb, pk], dy[pb, pk]
        keep = ~(np.sqrt(K.dot2(dxc, dyc, dxc, dyc)) > reach[pb, pk])
        if not keep.any():
            return
        pb, pk = pb[keep], pk[keep]
        a, c = iu[pk], ju[pk]
        vxa = self.speed[pb, a] * np.cos(self.heading[pb, a])
        vya = self.speed[pb, a] * np.sin(self.heading[pb, a])
        vxc = self.speed[pb, c] * np.cos(self.heading[pb, c])
        vyc = self.speed[pb, c] * np.sin(self.heading[pb, c])
        inter, will, tx, ty = K.rectangles_collide(
            self.x[pb, a], self.y[pb, a], self.heading[pb, a], self.length[a], self.width[a], vxa, vya,
            self.x[pb, c], self.y[pb, c], self.heading[pb, c], self.length[c], self.width[c], vxc, vyc, dt)
        self.crashed[pb[inter], a[inter]] = True
        self.crashed[pb[inter], c[inter]] = True
        if will.any():
            pb, a, c, tx, ty = pb[will], a[will], c[will], tx[will], ty[will]
            obstacle = ~self.is_vehicle[c]
            share = np.where(obstacle, 1.0, 0.5)
            # Vehicle a gets +share t, vehicle c (if a vehicle) gets -t/2.
            rows_b = np.concatenate([pb, pb[~obstacle]])
            rows_v = np.concatenate([a, c[~obstacle]])
            rows_tx = np.concatenate([share * tx, -0.5 * tx[~obstacle]])
            rows_ty = np.concatenate([share * ty, -0.5 * ty[~obstacle]])
            # Order of the writes in ScenarioRoad.step: vehicle pairs (i, j) row by row, then each
            # object against the vehicles in order; the last write of a vehicle's impact wins.
            pair_rank = np.where(obstacle, Nt * Nt + (c - N) * N + a, a * Nt + c)
            rank = np.concatenate([pair_rank, pair_rank[~obstacle]])
            o = np.argsort(rank, kind="stable")
            self.impact_x[rows_b[o], rows_v[o]] = rows_tx[o]
            self.impact_y[rows_b[o], rows_v[o]] = rows_ty[o]
            self.impact[rows_b[o], rows_v[o]] = True

    def _after_sub_step(self, t) -> None:
        """Vehicles past the end of their road leave (main: ``x > length``; exit ramp:
        ``x > ramp_end``); then the mission resolves, once: failed at the mission vehicle's crash,
        else success when merge: on a main lane past the merge section / exit: on the off-ramp."""
        L, N = self.layout, self.n_vehicles
        self._mission_decision(t)
        if self.kernels == "numba":
            fast_numba.after_sub_step(self.x, self.y, self.lane, self.present, self.crashed, self.mission_done,
                                      self.mission_failed, self.mission_time, t,
                                      N, L.lanes, float(L.lane_width), float(self.aux_range[0]), float(self.aux_range[1]),
                                      L.scenario == "exit", float(L.aux_end), float(L.length), float(L.ramp_end),
                                      self.mission_index)
            return
        x = self.x[:, :N]
        if x.max() > min(L.length, L.ramp_end if L.scenario == "exit" else L.length):
            on_ramp = (L.scenario == "exit") & (self.lane[:, :N] == L.aux_lane) & (x > L.aux_end)
            self.present[:, :N] &= ~(x > np.where(on_ramp, L.ramp_end, L.length))
        m = self.mission_index
        if m < 0:
            return
        running = ~self.mission_done & ~self.mission_failed
        if not running.any():
            return
        failed = running & self.crashed[:, m]
        on_aux = self.lane[:, m] == L.aux_lane
        reached = (self.x[:, m] > L.aux_end) & (on_aux if L.scenario == "exit" else ~on_aux)
        success = running & ~failed & reached
        self.mission_failed |= failed
        self.mission_time = np.where(success, t, self.mission_time)
        self.mission_done |= success

    def _mission_decision(self, t) -> None:
        """The first time the mission vehicle's target lane is on its goal's side (merge: a main
        lane; exit: the exit lane), as ``ScenarioEnv._after_sub_step`` records it."""
        m, L = self.mission_index, self.layout
        if m < 0:
            return
        target = self.target[:, m]
        decided = (target < L.aux_lane) if L.scenario == "merge" else (target == L.aux_lane)
        new = decided & np.isnan(self.mission_decision_time)
        if new.any():
            self.mission_decision_time = np.where(new, t, self.mission_decision_time)

    # -- reporting ----------------------------------------------------------------------------
    def _state(self) -> TrafficState:
        N = self.n_vehicles
        sl = np.s_[:, :N]
        speed = self.speed[sl].copy()
        heading = self.heading[sl].copy()
        present = self.present[sl].copy()
        lane = np.where(present, self.lane[sl], -1)
        return TrafficState(
            x=self.x[sl].copy(), y=self.y[sl].copy(), vx=speed * np.cos(heading), vy=speed * np.sin(heading),
            speed=speed, heading=heading, lane=lane, target_lane=np.where(present, self.target[sl], -1),
            present=present, crashed=self.crashed[sl].copy(), target_speed=self.target_speed[sl].copy(),
            is_av=self.is_av.copy(), is_mission=self.is_mission.copy(), time=self.time.copy(),
            mission_done=self.mission_done.copy(), mission_time=self.mission_time.copy(),
            episode=self.episode.copy(), layout=self.layout, length=VEHICLE_LENGTH, width=VEHICLE_WIDTH,
            mission_decision_time=self.mission_decision_time.copy())

    def _record_frame(self, state: TrafficState, slots) -> None:
        t = self.steps[slots]
        for name in ("x", "y", "vx", "vy", "heading", "lane", "crashed", "present"):
            self._frames[name][t, slots] = getattr(state, name)[slots]

    def _trajectory(self, b: int) -> Trajectory:
        """The finished episode of slot ``b`` (one frame per policy step), the highway backend's format."""
        T = int(self.steps[b]) + 1
        fr = {k: v[:T, b] for k, v in self._frames.items()}
        present = fr.pop("present")
        arrays = {k: np.where(present, fr[k], np.nan) for k in ("x", "y", "vx", "vy", "heading")}
        lane = np.where(present, fr["lane"], -1)
        # As traffic.recording.Recorder.build(final=True): success once done, else failed.
        status = "none" if not self.is_mission.any() else ("success" if self.mission_done[b] else "failed")
        return Trajectory(**arrays, lane=lane, crashed=fr["crashed"].copy(),
                          kind=np.where(self.is_av, "AV", "HV").astype(object), is_mission=self.is_mission.copy(),
                          dt=self.policy_dt, mission_status=status,
                          meta={"backend": "fast", "scenario": self.scenario, "seed": self.seed,
                                "episode": int(self.episode[b]),
                                "mission_decision_time": float(self.mission_decision_time[b])})

    def close(self) -> None:
        pass


def _speed_to_index(speed, ts):
    """``MDPVehicle.speed_to_index``: the index of the allowed target speed (``ts``, evenly spaced)
    closest to ``speed`` (numpy rounding)."""
    x = (np.asarray(speed, dtype=float) - ts[0]) / (ts[-1] - ts[0])
    return np.clip(np.round(x * (ts.size - 1)), 0, ts.size - 1).astype(np.int64)
