"""The fast backend's state, written out: every array a sub-step reads or writes, in one place.

``FastState`` holds B episodes (slots) at once. Its dataclass fields are the one list of the
arrays: ``FastState.allocate`` builds every array from that list, ``clear_slot`` puts one slot
back to the fill values before a new episode is written into it. ``FastRoad`` is what stays fixed
during a run: the lane geometry, the lane-end obstacle and the role of each column (AV, mission
vehicle, object size). ``EpisodeFrames`` keeps each slot's running episode, one frame per policy
step, for its ``Trajectory``. The hot loops (``traffic.fast.paths``) take a ``FastState`` and a
``FastRoad`` and read nothing else; their compiled forms (``traffic.fast.numba_kernels``) take
the plain arrays.

Columns: the N vehicles first (AVs then HVs, the order of ``traffic.starts``), then the M static
objects (the on-ramp's lane-end obstacle: M = 1 on merge, 0 on exit); Nt = N + M. Shapes:

- ``(B, Nt)``: one row per slot, one column per object (an obstacle is present, has speed 0 and
  never moves);
- ``(B, N)``: vehicles only;
- ``(F, B, Nt)``: the driver parameters, the F fields in ``traffic.params.FIELD_RANGES`` order
  (row ``FIELD[name]``); the obstacle columns carry the AV parameters, as highway-env's
  vehicles predict any entity without parameters with them (it only ever has speed 0);
- ``(B,)``: one value per slot.

Units: metres, seconds, radians, m/s and m/s^2; x along the road, y across it (lane k's centre
line at ``k * lane_width``), heading 0 along the road.

>>> from socialdrive.traffic.options import ScenarioOptions
>>> from socialdrive.traffic.starts import episode_start
>>> import numpy as np
>>> options = ScenarioOptions.from_dict({"scenario": "merge", "n_avs": 1, "n_hvs": 4})
>>> road = FastRoad.build(options, episode_start(options, np.random.default_rng(0)).conditions)
>>> road.n_vehicles, road.n_total
(5, 6)
>>> state = FastState.allocate(num_envs=2, road=road)
>>> state.x.shape, state.acc_max.shape, state.params.shape, state.time.shape
((2, 6), (2, 5), (9, 2, 6), (2,))
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from ..params import FIELD_RANGES, DriverParamArrays
from ..scenarios import VEHICLE_LENGTH, VEHICLE_WIDTH, RoadLayout
from ..state import TrafficState
from . import kernels as K

#: Row of each driver parameter in ``FastState.params``.
FIELD = {name: k for k, name in enumerate(FIELD_RANGES)}
OBSTACLE_LENGTH = 2.0  # [m], highway-env Obstacle (RoadObject.LENGTH, WIDTH)
OBSTACLE_WIDTH = 2.0

# The axes of a ``FastState`` array (see the module docstring).
OBJECTS, VEHICLES, PARAMS, SLOTS = "(B, Nt)", "(B, N)", "(F, B, Nt)", "(B,)"


def _array(axes: str, dtype: Any, fill: Any) -> Any:
    """A ``FastState`` field: its axes, dtype and the value a new episode starts from."""
    return field(metadata={"axes": axes, "dtype": dtype, "fill": fill})


@dataclass(eq=False)
class FastState:
    """The arrays of B running episodes (see the module docstring for shapes and units)."""

    # -- (B, Nt): every object --------------------------------------------------------------------
    x: np.ndarray = _array(OBJECTS, float, 0.0)  # [m] centre
    y: np.ndarray = _array(OBJECTS, float, 0.0)  # [m] centre
    heading: np.ndarray = _array(OBJECTS, float, 0.0)  # [rad]
    speed: np.ndarray = _array(OBJECTS, float, 0.0)  # [m/s]
    lane: np.ndarray = _array(OBJECTS, np.int64, 0)  # lane number, set at the end of each sub-step
    target: np.ndarray = _array(OBJECTS, np.int64, 0)  # target lane of the lateral controller
    present: np.ndarray = _array(OBJECTS, bool, False)  # on the road (a vehicle past its road's end leaves)
    crashed: np.ndarray = _array(OBJECTS, bool, False)
    # [s] IDMVehicle.timer: MOBIL is consulted once it passes LANE_CHANGE_DELAY (then reset)
    timer: np.ndarray = _array(OBJECTS, float, 0.0)
    target_speed: np.ndarray = _array(OBJECTS, float, np.nan)  # [m/s] an AV's set point; NaN for the rest
    # A collision predicted within the sub-step: the translation [m] applied (and the crash marked)
    # by the next sub-step's kinematics, as highway-env's ``Vehicle.impact``.
    impact: np.ndarray = _array(OBJECTS, bool, False)
    impact_x: np.ndarray = _array(OBJECTS, float, 0.0)
    impact_y: np.ndarray = _array(OBJECTS, float, 0.0)
    # -- (F, B, Nt): driver parameters ------------------------------------------------------------
    params: np.ndarray = _array(PARAMS, float, 0.0)
    # -- (B, N): vehicles -------------------------------------------------------------------------
    acc_max: np.ndarray = _array(VEHICLES, float, 0.0)  # [m/s^2] the clip of the acceleration: max(6, max_accel)
    # The controls the decisions of a sub-step hand to its kinematics.
    steering: np.ndarray = _array(VEHICLES, float, 0.0)  # [rad]
    acceleration: np.ndarray = _array(VEHICLES, float, 0.0)  # [m/s^2]
    # -- (B,): slots ------------------------------------------------------------------------------
    time: np.ndarray = _array(SLOTS, float, 0.0)  # [s] since the episode's start
    steps: np.ndarray = _array(SLOTS, np.int64, 0)  # policy steps since the episode's start
    episode: np.ndarray = _array(SLOTS, np.int64, 0)  # episode index of the run seed
    mission_done: np.ndarray = _array(SLOTS, bool, False)
    mission_failed: np.ndarray = _array(SLOTS, bool, False)
    mission_time: np.ndarray = _array(SLOTS, float, np.nan)  # [s] of the mission's success
    mission_decision_time: np.ndarray = _array(SLOTS, float, np.nan)  # [s] target lane first on the goal's side

    @classmethod
    def allocate(cls, num_envs: int, road: FastRoad) -> FastState:
        """Every array of ``num_envs`` slots on ``road``, at its fill value."""
        B, N, Nt = num_envs, road.n_vehicles, road.n_total
        shapes = {OBJECTS: (B, Nt), VEHICLES: (B, N), PARAMS: (len(FIELD_RANGES), B, Nt), SLOTS: (B,)}
        return cls(
            **{
                f.name: np.full(shapes[f.metadata["axes"]], f.metadata["fill"], dtype=f.metadata["dtype"])
                for f in fields(cls)
            }
        )

    def clear_slot(self, b: int) -> None:
        """Slot ``b`` of every array back to its fill value (a new episode then writes its start)."""
        for f in fields(self):
            array = getattr(self, f.name)
            if f.metadata["axes"] == PARAMS:
                array[:, b] = f.metadata["fill"]
            else:
                array[b] = f.metadata["fill"]

    def param_rows(self, b, i) -> DriverParamArrays:
        """The parameters of objects (b, i) (index arrays of one shape), fields as arrays."""
        flat = self.params.reshape(len(FIELD_RANGES), -1)
        return DriverParamArrays(*np.take(flat, np.asarray(b) * self.params.shape[2] + np.asarray(i), axis=1))

    def traffic_state(self, road: FastRoad) -> TrafficState:
        """The vehicles' ``TrafficState`` (copies; lanes -1 for vehicles off the road)."""
        sl = np.s_[:, : road.n_vehicles]
        speed = self.speed[sl].copy()
        heading = self.heading[sl].copy()
        present = self.present[sl].copy()
        return TrafficState.from_speed_heading(
            speed,
            heading,
            x=self.x[sl].copy(),
            y=self.y[sl].copy(),
            lane=np.where(present, self.lane[sl], -1),
            target_lane=np.where(present, self.target[sl], -1),
            present=present,
            crashed=self.crashed[sl].copy(),
            target_speed=self.target_speed[sl].copy(),
            is_av=road.is_av.copy(),
            is_mission=road.is_mission.copy(),
            time=self.time.copy(),
            mission_done=self.mission_done.copy(),
            mission_time=self.mission_time.copy(),
            episode=self.episode.copy(),
            layout=road.layout,
            length=VEHICLE_LENGTH,
            width=VEHICLE_WIDTH,
            mission_decision_time=self.mission_decision_time.copy(),
        )


def _frame(dtype: Any) -> Any:
    return field(metadata={"dtype": dtype})


@dataclass(eq=False)
class EpisodeFrames:
    """The running episode of every slot, one frame per policy step: (T, B, N) arrays, T the most
    frames an episode has (its steps + 1); the fields are the ``TrafficState`` fields a
    ``Trajectory`` is built from."""

    x: np.ndarray = _frame(float)
    y: np.ndarray = _frame(float)
    vx: np.ndarray = _frame(float)
    vy: np.ndarray = _frame(float)
    heading: np.ndarray = _frame(float)
    lane: np.ndarray = _frame(np.int64)
    crashed: np.ndarray = _frame(bool)
    present: np.ndarray = _frame(bool)

    @classmethod
    def allocate(cls, frames: int, num_envs: int, n_vehicles: int) -> EpisodeFrames:
        shape = (frames, num_envs, n_vehicles)
        return cls(**{f.name: np.zeros(shape, dtype=f.metadata["dtype"]) for f in fields(cls)})

    def record(self, state: TrafficState, slots, steps) -> None:
        """Frame ``steps[k]`` of slot ``slots[k]`` from ``state``."""
        for f in fields(self):
            getattr(self, f.name)[steps, slots] = getattr(state, f.name)[slots]

    def episode(self, b: int, frames: int) -> dict[str, np.ndarray]:
        """The first ``frames`` frames of slot ``b``, by field (views)."""
        return {f.name: getattr(self, f.name)[:frames, b] for f in fields(self)}


def _fixed(a) -> np.ndarray:
    """``a`` as a read-only array: the road does not change during a run."""
    a = np.asarray(a)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class FastRoad:
    """The static part of a run: the road (main lanes 0..lanes-1 continuous in x, the auxiliary
    lane ``lanes`` over ``aux_range``), its lane-end obstacle, and what each column is. Arrays are
    read-only."""

    layout: RoadLayout
    lane_y: np.ndarray  # (lanes + 1,) [m] centre line of each lane, the auxiliary lane last
    aux_range: tuple[float, float]  # [m] x extent of the auxiliary lane (``ScenarioNetwork.aux_range``)
    obstacles: np.ndarray  # (M, 2) [m] (x, y) of each static object
    # -- (Nt,): every object
    length: np.ndarray  # [m]
    width: np.ndarray  # [m]
    diagonal: np.ndarray  # [m] RoadObject.diagonal
    is_vehicle: np.ndarray
    columns: np.ndarray  # 0..Nt-1
    # Object pairs (i < j) the collision pass checks: all but obstacle-obstacle pairs.
    pairs: tuple[np.ndarray, np.ndarray]
    # -- (N,): vehicles
    is_av: np.ndarray
    is_mission: np.ndarray
    # Only the exit's mission vehicle may change into the auxiliary lane (the merge's mission
    # vehicle starts there and never goes back): ``LaneMixin.may_enter``.
    may_enter_aux: np.ndarray
    swerve_at_ramp: np.ndarray  # the exiting HV under the exit rule ``swerve_at_ramp``
    av_index: np.ndarray  # (A,) the AVs' columns
    mission_index: int  # the mission vehicle's column, -1 without one
    mission_av: bool  # the mission vehicle is an AV

    @classmethod
    def build(cls, options, conditions) -> FastRoad:
        """The road of ``options`` (a ``traffic.ScenarioOptions``) with the vehicles' roles of
        ``conditions`` (``traffic.starts``' start of any episode: the roles never change)."""
        L = options.road
        aux_range = L.kind.aux_extent(L)
        # the on-ramp ends in a stopped obstacle at aux_end
        obstacles = np.array([[L.aux_end, L.aux_lane * L.lane_width]]) if L.kind.on_ramp else np.zeros((0, 2))
        is_av = conditions.kind == "AV"
        is_mission = conditions.is_mission.copy()
        N, M = len(is_av), len(obstacles)
        length = np.r_[np.full(N, VEHICLE_LENGTH), np.full(M, OBSTACLE_LENGTH)]
        width = np.r_[np.full(N, VEHICLE_WIDTH), np.full(M, OBSTACLE_WIDTH)]
        is_vehicle = np.r_[np.ones(N, bool), np.zeros(M, bool)]
        iu, ju = np.triu_indices(N + M, k=1)
        keep = is_vehicle[iu]  # obstacle-obstacle pairs never matter
        may_enter_aux = is_mission & L.kind.mission_may_enter_aux
        swerve = may_enter_aux & ~is_av & (options.resolved_exit_rule == "swerve_at_ramp")
        return cls(
            layout=L,
            lane_y=_fixed(np.arange(L.lanes + 1) * L.lane_width),
            aux_range=aux_range,
            obstacles=_fixed(obstacles),
            length=_fixed(length),
            width=_fixed(width),
            diagonal=_fixed(np.sqrt(length**2 + width**2)),
            is_vehicle=_fixed(is_vehicle),
            columns=_fixed(np.arange(N + M)),
            pairs=(_fixed(iu[keep]), _fixed(ju[keep])),
            is_av=_fixed(is_av),
            is_mission=_fixed(is_mission),
            may_enter_aux=_fixed(may_enter_aux),
            swerve_at_ramp=_fixed(swerve),
            av_index=_fixed(np.nonzero(is_av)[0]),
            mission_index=int(conditions.mission_index),
            mission_av=bool((is_av & is_mission).any()),
        )

    @property
    def n_vehicles(self) -> int:
        return len(self.is_av)

    @property
    def n_total(self) -> int:
        """Objects: the vehicles, then the obstacles."""
        return len(self.length)

    def lane_number(self, x, y):
        """The scenario lane of a position (``ScenarioNetwork.number_of``): the nearest lane
        centre, the auxiliary lane only within 5 m of its extent (else the rightmost main lane)."""
        L = self.layout
        n = K._clip(np.round(np.asarray(y) / L.lane_width), 0, L.lanes).astype(np.int64)
        aux = n == L.lanes
        if aux.any():
            lo, hi = self.aux_range
            n = np.where(aux & ~((x >= lo - 5.0) & (x <= hi + 5.0)), L.lanes - 1, n)
        return n

    def goal_direction(self, lane):
        """+1 / -1: the side the mission vehicle must move to; 0 on its goal lane."""
        return self.layout.kind.goal_direction(lane, self.layout.aux_lane)

    def is_side_lane(self, lane, x, side):
        """Whether ``lane + side`` is a side lane of the section the vehicle is in
        (``RoadNetwork.side_lanes`` of its lane index; every such lane is reachable): main
        lanes among themselves everywhere, the auxiliary lane beside the rightmost main lane in
        the section ``aux_start <= x <= aux_end`` only."""
        L = self.layout
        cand = lane + side
        in_bc = (x >= L.aux_start) & (x <= L.aux_end)
        aux_in_bc = L.kind.aux_in_section(x, L)
        main = lane < L.lanes
        ok_main = main & (cand >= 0) & ((cand < L.lanes) | ((cand == L.lanes) & in_bc))
        ok_aux = (lane == L.lanes) & aux_in_bc & (side == -1)
        return ok_main | ok_aux
