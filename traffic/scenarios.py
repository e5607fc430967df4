"""Scenario definitions shared by every backend: road layout, initial conditions, behaviours.

Both backends build the same road from a ``RoadLayout`` and start an episode from the same
``initial_conditions(...)`` for a seed, so a seed means the same start on either backend.

Coordinates: ``x`` along the highway [m]; lanes are straight, lane ``i`` is centred at
``y = i * lane_width`` (lane 0 leftmost, as in highway-env). The auxiliary lane has index
``lanes`` (below the rightmost main lane):

- ``merge`` (f_m): the on-ramp runs at the auxiliary lane's y from ``ramp_start`` to
  ``aux_start`` (no lane change possible there), then runs beside the rightmost main lane until
  it ends at ``aux_end``, where a vehicle that has not merged meets the lane end (a stopped
  obstacle for IDM). Success: the mission vehicle is on a main lane with x > ``aux_end``.
- ``exit`` (f_e): the exit lane runs beside the rightmost main lane from ``aux_start`` to
  ``aux_end``, then continues as the off-ramp up to ``ramp_end``. Success: the mission vehicle
  is on the auxiliary lane with x > ``aux_end``.

Layouts (scenario option ``layout``, ``LAYOUTS``): ``dense`` (the default of runs trained before
the option existed: 3 lanes, vehicles in random slots of the spawn window) and ``paper`` (the
authors' public configuration, ``PAPER_ROADS``: one HV platoon behind the AVs in the rightmost
main lane, spread to equilibrium gaps, the mission vehicle beside the platoon with its own driver
``PAPER_MISSION_DRIVER``, HVs keeping their lane, 18 s, AV target speeds 10 / 22.5 / 35 m/s).

Only the mission vehicle may change into the auxiliary lane; lane changes between it and the
rightmost main lane are possible for ``aux_start <= x <= aux_end`` only. The mission fails on a
crash of the mission vehicle or at the episode's end.

Semantics both backends implement (the highway backend, ``traffic.highway``, is the reference):

- Episode ``k`` of a run with seed ``S`` draws, from ``rng = traffic.state.episode_rng(S, k)``
  and in this order, ``initial_conditions(layout, n_avs, n_hvs, rng, mission)`` and then
  ``resolve_behavior(behavior, n_hvs, rng, presets)`` (one DriverParams per HV, HV order; the
  mission HV takes its own entry). Nothing else of an episode is random. Slots that end in the
  same step take the next unused episode indices in increasing slot order.
- Lanes for neighbour search: a vehicle counts as on lane ``i`` when ``|y - i w| <= w/2 + 1 m``
  (highway-env's ``on_lane`` margin), so a vehicle half-way through a lane change is seen in
  both lanes. Main lanes are continuous in x (no section boundaries); the auxiliary lane exists
  for ``ramp_start <= x <= aux_end`` (merge) / ``aux_start <= x <= ramp_end`` (exit). The merge
  lane end is a stopped obstacle (length 2 m, highway-env's ``Obstacle``) centred at
  ``(aux_end, aux y)``. Gaps are bumper to bumper: centre distance minus the mean of the two lengths.
- HV longitudinal: ``traffic.drivers.idm_acceleration`` with the HV's own DriverParams toward
  the nearest leader of its lane (free road: ``gap = inf``); during a lane change the minimum of
  the commands toward the leaders of the current and the target lane; clipped to
  ``+-max(6, max_accel)`` m/s^2 (highway-env's ``ACC_MAX`` raised where a preset needs it).
  A vehicle never exceeds 40 m/s (highway-env's ``MAX_SPEED``) and never drives backwards (speed
  clamped at >= 0 after each step; option ``speed_floor``: no vehicle that has not crashed below
  it, 10 m/s in the authors' fork). The lane-end obstacle is seen ``LANE_END_MARGIN`` (2 m) closer
  than it is. Deadlock fix: the mission vehicle changing away from the ending lane below
  ``LANE_END_CREEP_SPEED`` (1 m/s) uses only the target lane's leader, so from a standstill it
  steers into its gap instead of being held at 0 m/s by the lane end (where it cannot steer).
- HV lateral (MOBIL): every ``LANE_CHANGE_DELAY = 1 s`` of the vehicle's own timer (started at
  ``(x + y) pi mod 1``, as highway-env), when not already changing lane and moving (> 1 m/s), each
  side lane in the order left then right (a later accepted lane overrides an earlier one, as
  highway-env) is tried with ``traffic.drivers.mobil_accepts``. CHANGED (was: each vehicle with
  its own parameters): every acceleration in it is predicted with the DECIDING driver's
  parameters, the ego's own for ``a_ego`` and the followers' ``a_n, a'_n, a_o, a'_o`` alike, as
  highway-env's ``IDMVehicle.mobil`` does (``self.acceleration(ego_vehicle=follower, ...)``): a
  driver judges gaps by its own standards, it does not know the follower's. CHANGED: except the
  desired speed, which is the follower's own (``IDMVehicle.acceleration`` reads
  ``ego_vehicle.target_speed``); before, a merger wanting 25 m/s judged every follower at 28 m/s
  as braking and never merged. A missing follower
  contributes 0. A change in progress is aborted when another vehicle changing
  into the same target lane is ahead with ``0 < centre distance < d* + length``.
  Non-mission HVs never consider the auxiliary lane. Approach rate = speed difference.
- Mission vehicle (an HV). CHANGED: the option ``mission_behavior`` (a preset name, a
  DriverParams, or None) defaults to ``"moderate"``: after ``resolve_behavior`` (the draw itself is
  unchanged, so the generator is consumed identically) the mission HV's entry is replaced by the
  moderate preset (of ``presets`` when given), so the traffic's behaviour is what varies between
  domains; ``mission_behavior=None`` keeps its own draw (it then drives like its traffic, and a
  conservative mission driver, needing gaps of > 100 m, almost never merges).
  Longitudinally an IDM driver with its DriverParams; laterally it
  follows its route: while not on its goal lane (merge: the rightmost main lane, reached from the
  ramp; exit: rightmost main lane, then the auxiliary lane within ``aux_start..aux_end``) it
  considers only the side lane toward the goal and changes when both safety criteria hold:
  new follower ``a'_n > -b_safe`` and itself ``a'_ego > -b_safe`` (no incentive term; both with
  the mission driver's parameters, as for MOBIL), also when
  stopped (a merging vehicle halted at the lane end takes a gap once one opens); it never moves
  away from the goal (after merging it never re-enters the auxiliary lane; on the exit lane it
  stays). Once the merge succeeded it drives as a normal HV. Urgent merge (options
  ``urgent_merge_distance`` d, default 0 = off, and ``urgent_merge_braking`` b_u, default
  12 m/s^2): on merge, while ``aux_end - x < d`` the new-follower criterion becomes
  ``a'_n > -max(b_safe, b_u)``: near the lane end the merger forces its way in and the follower
  has to brake hard (as drivers do at the end of a ramp), instead of waiting at the lane end.
- AVs: highway-env ``MDPVehicle`` semantics (target speeds ``av_target_speeds``, default
  highway-env's 20, 25, 30 m/s, evenly spaced because ``MDPVehicle.speed_to_index`` rounds
  linearly; speed control ``(v_target - v)/0.6 s``; lateral controller of ``ControlledVehicle``). Without actions they
  drive the autopilot: IDM with Table 3's moderate preset (``presets.AV_DRIVER_PARAMS``, whatever
  presets the HVs drive), no lane changes (a mission AV on autopilot
  changes lanes with the route rule, moderate parameters). A non-mission AV's lane-change action
  into the auxiliary lane is ignored. Per-AV reward, termination (crashed or left) and info.
- Collisions: overlapping vehicle rectangles (highway-env). A crashed vehicle brakes to a stop
  (acceleration = -speed) and stays on the road as an obstacle. A vehicle past the end of its
  road (main: ``x > length``; exit ramp: ``x > ramp_end``) leaves (``present`` False).
- Mission decision (the authors' success rule): the first sub-step time at which the mission
  vehicle's target lane is on its goal's side (merge: a main lane; exit: the exit lane),
  ``TrafficState.mission_decision_time``; ``traffic.metrics`` counts a mission as failed without
  one or with one in the last ``MISSION_DECISION_MARGIN`` (3 s) of the episode.
- Episode end: terminated when the mission vehicle crashes or, with AVs, when every AV has
  crashed or left (option ``end_on_crash``: ``"av"`` any AV's crash, ``"any"`` any vehicle's
  crash) (and at mission success if the config ``end_on_mission_success`` is True; default
  False); truncated when ``time >= duration``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Mapping, Sequence

import numpy as np

from . import presets as _presets
from .checks import check_choice, check_keys
from .kinds import SCENARIO_TYPES, Scenario, scenario_type
from .params import DriverParams

#: The scenarios (``traffic.kinds``: one class each).
SCENARIOS = tuple(SCENARIO_TYPES)
#: The roads: ``highway`` (no mission vehicle, for driving without a mission) runs on the merge road.
ROAD_SCENARIOS = tuple(dict.fromkeys(k.road for k in SCENARIO_TYPES.values()))  # the roads they run on
#: Road and start layouts (scenario option ``layout``): ``dense`` (this project's first layout:
#: 3 lanes, vehicles in random slots over 50-350 m) and ``paper`` (the authors' public
#: configuration: one platoon per lane, see ``paper_layout``). Runs trained before the option
#: existed used ``dense``.
LAYOUTS = ("dense", "paper")
BEHAVIORS = ("aggressive", "moderate", "conservative", "mixed")
VEHICLE_LENGTH = 5.0  # [m], highway-env's Vehicle.LENGTH
VEHICLE_WIDTH = 2.0  # [m]
#: The AVs' meta-action target speeds [m/s]: highway-env's ``MDPVehicle.DEFAULT_TARGET_SPEEDS``.
#: With this grid an AV cannot drive slower than 20 m/s, so traffic that slows below that (the
#: conservative preset does) is hit from behind whatever the AV does; ``(0, 5, ..., 30)`` lets it stop.
AV_TARGET_SPEEDS = (20.0, 25.0, 30.0)
#: The AVs' target speeds in the ``paper`` layout [m/s]: the authors' three longitudinal actions
#: (slower / idle / faster) with target speeds 10 / 22.5 / 35 m/s.
PAPER_AV_TARGET_SPEEDS = (10.0, 22.5, 35.0)
#: The driver of the ``paper`` layout's mission vehicle, in every preset (the authors' merging
#: vehicle: T0 0.5 s, d0 0.5 m, a 3, b 5, b_safe 2 m/s^2, desired speed 25 m/s; on exit their exit
#: vehicle: a 9, b 12, b_safe 12 m/s^2). Chosen by ``mission_behavior="auto"`` (the default).
PAPER_MISSION_DRIVER = _presets.driver_table(
    {  # Table 3's columns, then desired_speed
        "merge": (0.0, 0.2, 2.0, 0.5, 0.5, 3.0, 5.0, 25.0),
        "exit": (0.0, 0.0, 12.0, 0.5, 0.5, 9.0, 12.0, 25.0),
    },
    (*_presets.TABLE3_FIELDS, "desired_speed"),
)
#: The lane end (merge): a driver treats the lane-end obstacle as LANE_END_MARGIN metres closer
#: than it is, so it stops at least that far short of it (with its d0 on top). Part of the
#: deadlock fix (``LANE_END_CREEP_SPEED``): the kinematic bicycle model needs forward motion to
#: move sideways, and from a standstill with 2 m of room a car steers out of the lane (about 1.5 m
#: of travel), from 0.5 m it touches the obstacle.
LANE_END_MARGIN = 2.0
#: [m/s] Deadlock fix: a mission vehicle that has decided to leave the ending lane (its target lane
#: is a main lane) and drives slower than this no longer brakes for the lane end: it accelerates
#: toward its gap (IDM toward the target lane's leader only). Before, the smaller of the two
#: lanes' IDM commands held a merger stopped at the lane end at 0 m/s, where it cannot steer,
#: until the episode ended. 1 m/s is highway-env's threshold for "moving" in lane changes.
LANE_END_CREEP_SPEED = 1.0
#: The authors' ``paper``-layout failure rule: a mission decision within this many seconds of the
#: episode's end counts as a failure [s].
MISSION_DECISION_MARGIN = 3.0
#: [m] Where the main lanes begin: behind x = 0, so that vehicles that ``spread_to_equilibrium_gaps``
#: moved back are on a road whose lanes they can reach (highway-env's ``is_reachable_from``).
MAIN_ROAD_START = -1000.0
#: The urgent merge's default braking bound [m/s^2] for the new follower (the aggressive preset's b_safe).
URGENT_MERGE_BRAKING = 12.0


def default_av_target_speeds(layout: str) -> tuple[float, ...]:
    """The AVs' target speeds when the option ``av_target_speeds`` is not given (None)."""
    return PAPER_AV_TARGET_SPEEDS if check_choice("layout", layout, LAYOUTS) == "paper" else AV_TARGET_SPEEDS


@dataclass(frozen=True)
class RoadLayout:
    scenario: str
    lanes: int = 3
    lane_width: float = 4.0
    length: float = 1200.0  # main road, x in [0, length]
    aux_start: float = 300.0  # auxiliary lane becomes adjacent to the rightmost main lane
    aux_end: float = 400.0  # merge: the merge lane ends; exit: the off-ramp begins
    ramp_start: float = 120.0  # merge: the on-ramp's first x
    ramp_end: float = 600.0  # exit: the off-ramp's last x
    spawn_start: float = 50.0  # main-lane vehicles start with x in [spawn_start, spawn_end]
    spawn_end: float = 350.0
    spawn_spacing: float = 25.0  # minimum centre-to-centre spacing of starting vehicles [m]
    spawn_speed: tuple[float, float] = (20.0, 26.0)  # uniform range of starting speeds [m/s]
    mission_x: float = 0.0  # mission vehicle's starting x (0: scenario default)
    mission_speed: float = 20.0
    # -- the ``paper`` layout's start (see ``paper_conditions``; unused by ``dense``) --
    layout: str = "dense"  # "dense" | "paper" (LAYOUTS)
    av_spawn_x: float = 102.0  # the rearmost AV's nominal x [m]
    av_spawn_spacing: float = 30.0  # nominal centre spacing of the AVs [m]
    av_spawn_speed: float = 30.0  # [m/s]
    spawn_jitter: float = 2.0  # uniform +- jitter of every non-mission vehicle's x [m]
    mission_x_jitter: float = 3.0  # uniform +- jitter of the mission vehicle's x [m]
    mission_speed_jitter: float = 2.0  # uniform +- jitter of its speed [m/s]
    hv_lane_changes: bool = True  # HVs other than the mission vehicle change lanes (MOBIL); paper: no

    def __post_init__(self):
        scenario_type(self.scenario)
        check_choice("layout", self.layout, LAYOUTS)
        if int(self.lanes) != self.lanes or not 1 <= self.lanes <= 6:
            raise ValueError(f"lanes={self.lanes!r} is outside its accepted range 1..6")
        if not self.lane_width > 0:
            raise ValueError(f"lane_width={self.lane_width!r} must be > 0 m")
        if not (0 <= self.spawn_start < self.spawn_end <= self.length):
            raise ValueError("spawn window must satisfy 0 <= spawn_start < spawn_end <= length")
        if not self.aux_start < self.aux_end < self.length:
            raise ValueError("auxiliary lane must satisfy aux_start < aux_end < length")
        if self.spawn_spacing < VEHICLE_LENGTH:
            raise ValueError(f"spawn_spacing={self.spawn_spacing!r} must be >= the vehicle length {VEHICLE_LENGTH} m")

    @property
    def aux_lane(self) -> int:
        return self.lanes

    @property
    def kind(self) -> Scenario:
        """The scenario object of this road (``traffic.kinds``)."""
        return scenario_type(self.scenario)

    @property
    def mission_start(self) -> tuple[float, int]:
        """(x, lane) where the mission vehicle starts."""
        return self.kind.mission_start(self)

    @property
    def platoon_lane(self) -> int:
        """``paper``: the lane of the HV platoon and the AVs (the rightmost main lane)."""
        return self.lanes - 1

    @property
    def lane_capacity(self) -> int:
        """How many vehicles fit in the spawn window of one main lane."""
        return int((self.spawn_end - self.spawn_start) // self.spawn_spacing) + 1

    def to_dict(self) -> dict:
        return asdict(self)


#: The ``paper`` layout's road and start per scenario (the authors' public configuration; their
#: on-ramp's curve (100-220 m) is straightened: no lane change is possible on it either way).
#: merge: 1 main lane to 1430 m; on-ramp from 0 m, the parallel merge lane 220-330 m, lane end at
#: 330 m; the HV platoon at 0-91 m (9.1 m apart, 25 m/s) behind 4 AVs from 102 m (30 m apart,
#: 30 m/s); the merger on the ramp at 92 +- 3 m, 25 +- 2 m/s.
#: exit: 2 main lanes to 1165 m, a 35 m exit lane (130-165 m) then the off-ramp (its 150 m radius
#: quarter circle straightened, 235 m); the HV platoon at 0-80 m on the right lane, the AVs from
#: 90 m (12.5 m apart, 30 m/s), the exiting vehicle on the left lane at 74 +- 1 m, 25 m/s.
#: As in the authors' configs, the HVs keep their lane (``hv_lane_changes``): only the mission
#: vehicle changes lanes.
_PAPER_ROAD_TABLE = {  # field: (merge, exit); None keeps RoadLayout's default (exit has no on-ramp)
    "lanes": (1, 2),
    "length": (1430.0, 1165.0),
    "ramp_start": (0.0, None),
    "aux_start": (220.0, 130.0),
    "aux_end": (330.0, 165.0),
    "ramp_end": (600.0, 400.0),
    "spawn_start": (0.0, 0.0),
    "spawn_end": (91.0, 80.0),
    "spawn_spacing": (9.1, 80.0 / 11),
    "spawn_speed": ((25.0, 25.0), (25.0, 25.0)),
    "mission_x": (92.0, 74.0),
    "mission_speed": (25.0, 25.0),
    "av_spawn_x": (102.0, 90.0),
    "av_spawn_spacing": (30.0, 12.5),
    "av_spawn_speed": (30.0, 30.0),
    "spawn_jitter": (2.0, 2.0),
    "mission_x_jitter": (3.0, 1.0),
    "mission_speed_jitter": (2.0, 0.0),
    "hv_lane_changes": (False, False),
}
PAPER_ROADS = {
    road: {field: values[k] for field, values in _PAPER_ROAD_TABLE.items() if values[k] is not None}
    for k, road in enumerate(("merge", "exit"))
}
#: [m/s] The ``paper`` layout's speed floor: the authors' fork holds every moving vehicle at >= 10 m/s
#: (``kinematics.py``), so a boxed-in merger cannot wait at the lane end: it hits it, a crash.
PAPER_SPEED_FLOOR = 10.0
#: The ``paper`` layout's default traffic and episode (the authors': 11 HVs + 1 mission vehicle,
#: 4 AVs, 18 s).
PAPER_COUNTS = {"n_hvs": 12, "n_avs": 4, "duration": 18.0}


#: ``mixed`` traffic's default HV count range (the mission HV included).
MIXED_HV_RANGE = "8-14"


def default_hv_count(layout: str, traffic: str | None = None) -> int | str:
    """The HV count when none is given: dense 18, paper the authors' 12 (11 + the merger), mixed
    traffic ``MIXED_HV_RANGE``."""
    check_choice("layout", layout, LAYOUTS)
    if traffic == "mixed":
        return MIXED_HV_RANGE
    return PAPER_COUNTS["n_hvs"] if layout == "paper" else 18


def default_layout(scenario: str, **overrides) -> RoadLayout:
    """The road of ``scenario`` for ``overrides["layout"]`` (default ``"dense"``), with the other
    ``overrides`` (RoadLayout fields) on top. ``highway`` has the merge road (nobody on the ramp)."""
    kind = scenario_type(scenario)
    check_keys("road option", overrides, [f for f in RoadLayout.__dataclass_fields__ if f != "scenario"])
    layout = check_choice("layout", overrides.get("layout", "dense"), LAYOUTS)
    defaults = PAPER_ROADS[kind.road] if layout == "paper" else SCENARIO_TYPES[kind.road].dense_road
    return RoadLayout(scenario=kind.name, **{**defaults, **overrides})


def layout_defaults(layout: str) -> dict:
    """Options whose default depends on the layout: ``duration`` [s], ``av_target_speeds`` and
    ``speed_floor`` [m/s]."""
    check_choice("layout", layout, LAYOUTS)
    return {
        "duration": PAPER_COUNTS["duration"] if layout == "paper" else 20.0,
        "av_target_speeds": default_av_target_speeds(layout),
        "speed_floor": PAPER_SPEED_FLOOR if layout == "paper" else 0.0,
    }


@dataclass
class InitialConditions:
    """Arrays (N,) in vehicle order: AVs first (``av_i`` is vehicle ``i``), then HVs.
    The mission vehicle is ``av_0`` when the mission vehicle is an AV, else vehicle ``n_avs``;
    ``mission_index`` is -1 without one (mission ``"none"``)."""

    x: np.ndarray
    lane: np.ndarray
    speed: np.ndarray
    kind: np.ndarray  # "AV" | "HV"
    is_mission: np.ndarray  # bool
    mission_index: int
    #: bool (N,): on the road from the start (``mixed`` traffic draws the HV count; the others
    #: start absent). None: everyone.
    present: np.ndarray | None = None

    def __post_init__(self):
        if self.present is None:
            self.present = np.ones(len(self.x), dtype=bool)


def _check_counts(n_avs, n_hvs, mission: str) -> tuple[int, int, int]:
    """(n_avs, n_hvs, mission_index); mission ``"none"``: no mission vehicle (index -1)."""
    check_choice("mission", mission, MISSIONS)
    n_avs, n_hvs = int(n_avs), int(n_hvs)
    if n_avs < 0 or n_hvs < 0:
        raise ValueError(f"n_avs={n_avs} and n_hvs={n_hvs} must be >= 0")
    if mission == "AV" and n_avs == 0:
        raise ValueError("mission='AV' needs n_avs >= 1")
    if mission == "HV" and n_hvs == 0:
        raise ValueError("mission='HV' needs n_hvs >= 1 (the mission vehicle is an HV)")
    return n_avs, n_hvs, {"AV": 0, "HV": n_avs, "none": -1}[mission]


def vehicle_kinds(n_avs: int, n_hvs: int) -> np.ndarray:
    """``InitialConditions.kind`` in vehicle order: the AVs first, then the HVs."""
    return np.array(["AV"] * n_avs + ["HV"] * n_hvs, dtype=object)


#: The mission vehicle: an HV (vehicle ``n_avs``), an AV (``av_0``), or none (scenario ``highway``).
MISSIONS = ("HV", "AV", "none")


def mission_of(scenario: str, mission: str) -> str:
    """The mission option of ``scenario``: ``highway`` has none, whatever ``mission`` says."""
    check_choice("mission", mission, MISSIONS)
    return mission if scenario_type(scenario).has_mission else "none"


def paper_conditions(
    layout: RoadLayout, n_avs: int, n_hvs: int, rng: np.random.Generator, mission: str = "HV"
) -> InitialConditions:
    """The ``paper`` layout's start (the authors' public configuration), before
    ``spread_to_equilibrium_gaps``: on the platoon lane (the rightmost main lane) the AVs ahead,
    the rearmost at ``av_spawn_x`` then every ``av_spawn_spacing`` metres at ``av_spawn_speed``;
    behind them the HVs, the frontmost at ``spawn_end`` then every ``spawn_spacing`` metres
    backwards at ``spawn_speed[0]``; every x with a uniform jitter of ``+-spawn_jitter``. The
    mission vehicle at ``mission_start`` + U(+-mission_x_jitter), speed ``mission_speed`` +
    U(+-mission_speed_jitter). Draws, in this order: the mission's x and speed jitters, then one
    jitter per other vehicle in vehicle order.
    """
    n_avs, n_hvs, mission_index = _check_counts(n_avs, n_hvs, mission)
    n = n_avs + n_hvs
    u = rng.uniform(-1.0, 1.0, size=2)
    others = [i for i in range(n) if i != mission_index]
    jitter = rng.uniform(-1.0, 1.0, size=len(others)) * layout.spawn_jitter
    x, speed = np.empty(n), np.empty(n)
    lane = np.full(n, layout.platoon_lane, dtype=np.int64)
    k_av = k_hv = 0
    for k, i in enumerate(others):
        if i < n_avs:
            x[i], speed[i] = layout.av_spawn_x + k_av * layout.av_spawn_spacing, layout.av_spawn_speed
            k_av += 1
        else:
            x[i], speed[i] = layout.spawn_end - k_hv * layout.spawn_spacing, layout.spawn_speed[0]
            k_hv += 1
        x[i] += jitter[k]
    is_mission = np.zeros(n, dtype=bool)
    if mission_index >= 0:
        mx, mlane = layout.mission_start
        x[mission_index] = mx + u[0] * layout.mission_x_jitter
        speed[mission_index] = layout.mission_speed + u[1] * layout.mission_speed_jitter
        lane[mission_index] = mlane
        is_mission[mission_index] = True
    kind = vehicle_kinds(n_avs, n_hvs)
    return InitialConditions(x=x, lane=lane, speed=speed, kind=kind, is_mission=is_mission, mission_index=mission_index)


def spread_to_equilibrium_gaps(layout: RoadLayout, ic: InitialConditions, params: Sequence[DriverParams]) -> None:
    """``paper`` layout: move vehicles (in place) so that each starts at least its equilibrium gap
    ``d0 + v T0`` (bumper to bumper, with its own ``params``, one per vehicle in vehicle order)
    behind its leader in the same lane. The rearmost AV of a lane (else its frontmost vehicle)
    stays where it is: vehicles ahead of it move forward, those behind it move back, so the
    platoon keeps its order and the AVs still start at ``av_spawn_x`` (the authors' platoon,
    9.1 m apart at 25 m/s, would otherwise start every HV braking hard). x may become negative
    (the main lanes begin at ``MAIN_ROAD_START``). ``dense`` starts are left as they are (runs
    were trained on them)."""
    if layout.layout != "paper":
        return
    is_av = ic.kind == "AV"

    def gap(follower: int) -> float:
        p = params[follower]
        return VEHICLE_LENGTH + p.min_gap + ic.speed[follower] * p.time_headway

    for lane in np.unique(ic.lane):
        members = np.nonzero(ic.lane == lane)[0]
        members = members[np.argsort(-ic.x[members], kind="stable")]  # front to back
        avs = np.flatnonzero(is_av[members])
        anchor = int(avs[-1]) if avs.size else 0
        for k in range(anchor - 1, -1, -1):  # forward of the anchor: the leader moves ahead
            lead, follower = members[k], members[k + 1]
            ic.x[lead] = max(ic.x[lead], ic.x[follower] + gap(follower))
        for k in range(anchor + 1, len(members)):  # behind it: the follower moves back
            lead, follower = members[k - 1], members[k]
            ic.x[follower] = min(ic.x[follower], ic.x[lead] - gap(follower))


def initial_conditions(
    layout: RoadLayout, n_avs: int, n_hvs: int, rng: np.random.Generator, mission: str = "HV"
) -> InitialConditions:
    """Draw a start for one episode.

    The mission vehicle starts at ``layout.mission_start``. The other vehicles take distinct
    slots of ``spawn_spacing`` on the main lanes of the spawn window, with a uniform jitter of
    +-20 % of the spacing and speeds uniform in ``spawn_speed``; AVs take random slots.
    More vehicles than the slots is a ``ValueError`` naming the capacity.
    """
    n_avs, n_hvs, mission_index = _check_counts(n_avs, n_hvs, mission)
    if layout.layout == "paper":
        return paper_conditions(layout, n_avs, n_hvs, rng, mission)
    n = n_avs + n_hvs
    n_main = n - 1 if mission_index >= 0 else n
    mx, mlane = layout.mission_start if mission_index >= 0 else (np.inf, -1)
    # Slots on the main lanes, minus those too close to the mission vehicle in its own lane.
    xs = layout.spawn_start + layout.spawn_spacing * np.arange(layout.lane_capacity)
    slots = [
        (lane, x)
        for lane in range(layout.lanes)
        for x in xs
        if not (lane == mlane and abs(x - mx) < layout.spawn_spacing)
    ]
    if n_main > len(slots):
        raise ValueError(
            f"{n} vehicles do not fit: the {layout.kind.road} road's spawn window holds at most "
            f"{len(slots) + 1} (n_avs + n_hvs); lower n_hvs/n_avs or widen the window"
        )
    chosen = rng.choice(len(slots), size=n_main, replace=False)
    jitter = rng.uniform(-0.2, 0.2, size=n_main) * layout.spawn_spacing
    speeds = rng.uniform(*layout.spawn_speed, size=n_main)
    others = [i for i in range(n) if i != mission_index]
    x = np.empty(n)
    lane = np.empty(n, dtype=np.int64)
    speed = np.empty(n)
    order = rng.permutation(n_main)  # which slot goes to which vehicle (AVs get random slots)
    for k, vehicle in enumerate(others):
        lane_k, x_k = slots[chosen[order[k]]]
        x[vehicle] = x_k + jitter[order[k]]
        lane[vehicle] = lane_k
        speed[vehicle] = speeds[order[k]]
    kind = vehicle_kinds(n_avs, n_hvs)
    is_mission = np.zeros(n, dtype=bool)
    if mission_index >= 0:
        x[mission_index], lane[mission_index], speed[mission_index] = mx, mlane, layout.mission_speed
        is_mission[mission_index] = True
    return InitialConditions(x=x, lane=lane, speed=speed, kind=kind, is_mission=is_mission, mission_index=mission_index)


def resolve_seed(seed) -> int:
    """A run seed: the given one, or a fresh one from the OS when ``None`` (record it to repeat the run)."""
    if seed is None:
        return int(np.random.SeedSequence().generate_state(1)[0])
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or int(seed) < 0:
        raise ValueError(f"seed={seed!r} must be a non-negative integer or None")
    return int(seed)


Behavior = str | DriverParams | Sequence[DriverParams]


def resolve_behavior(
    behavior: Behavior, n_hvs: int, rng: np.random.Generator, presets: Mapping[str, DriverParams] | None = None
) -> list[DriverParams]:
    """One DriverParams per HV from a preset name, ``"mixed"`` (each HV draws a preset
    uniformly), one DriverParams for all, or a list with one per HV."""
    table = dict(presets) if presets is not None else _presets.paper()
    if isinstance(behavior, DriverParams):
        return [behavior] * n_hvs
    if isinstance(behavior, str):
        if behavior == "mixed":
            return [table[name] for name in mixed_presets(table, n_hvs, rng)]
        if behavior not in table:
            raise ValueError(f"unknown behavior {behavior!r}; accepted: {', '.join((*table, 'mixed'))}")
        return [table[behavior]] * n_hvs
    behavior = list(behavior)
    if len(behavior) != n_hvs or not all(isinstance(b, DriverParams) for b in behavior):
        raise ValueError(f"behavior list must hold one DriverParams per HV ({n_hvs}), got {len(behavior)} items")
    return behavior


def mixed_presets(table: Mapping[str, DriverParams], n_hvs: int, rng: np.random.Generator) -> list[str]:
    """``mixed`` traffic: the preset name each of ``n_hvs`` HVs draws, uniformly among Table 3's
    names that ``table`` has (one draw of ``rng`` for all)."""
    names = [name for name in _presets.NAMES if name in table]
    return [names[i] for i in rng.integers(0, len(names), size=n_hvs)]


def mission_driver(
    choice, layout: RoadLayout, presets: Mapping[str, DriverParams] | None = None
) -> DriverParams | None:
    """The mission HV's driver from the option ``mission_behavior``: a preset name (of ``presets``,
    default the paper's Table 3), a DriverParams, None (its own draw: it drives like its
    traffic), or ``"auto"``: the moderate preset in the ``dense`` layout, the authors' mission
    driver (``PAPER_MISSION_DRIVER``) in the ``paper`` layout."""
    if choice is None or isinstance(choice, DriverParams):
        return choice
    table = dict(presets) if presets is not None else _presets.paper()
    if choice == "auto":
        return (
            PAPER_MISSION_DRIVER[layout.kind.road]
            if layout.layout == "paper"
            else table.get("moderate", _presets.paper()["moderate"])
        )
    if not isinstance(choice, str) or choice not in table:
        raise ValueError(
            f"unknown mission_behavior {choice!r}; accepted: auto, {', '.join(table)}, a DriverParams or None"
        )
    return table[choice]
