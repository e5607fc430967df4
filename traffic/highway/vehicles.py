"""highway-env vehicles of the scenarios: human drivers parameterised by ``DriverParams`` and AVs.

``DriverVehicle`` is a highway-env ``IDMVehicle`` whose IDM acceleration and MOBIL decision are
``traffic.drivers.idm_acceleration`` / ``mobil_accepts`` with its own parameters (per instance,
not highway-env's class attributes). ``ScenarioAV`` is a highway-env ``MDPVehicle`` taking the 5
meta-actions, with a scripted IDM autopilot when no action is given. The rules they implement are
listed in the ``traffic.scenarios`` docstring.
"""

from __future__ import annotations

import numpy as np
from highway_env import utils
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.controller import MDPVehicle
from highway_env.vehicle.kinematics import Vehicle

from ..drivers import desired_gap, idm_acceleration, mobil_accepts
from ..params import DriverParams
from ..presets import AV_DRIVER_PARAMS
from ..scenarios import LANE_END_CREEP_SPEED, LANE_END_MARGIN, URGENT_MERGE_BRAKING


def params_of(vehicle) -> DriverParams:
    return getattr(vehicle, "params", None) or AV_DRIVER_PARAMS


def idm_of(ego, front, params: DriverParams | None = None) -> float:
    """IDM acceleration of ``ego`` behind ``front`` (None: free road) with its own parameters, or
    as a driver with ``params`` predicts it (``params`` with the ego's own desired speed).

    The gap is bumper to bumper (centre distance along x minus half of each length), toward the
    lane-end obstacle ``LANE_END_MARGIN`` shorter; the approach rate is the speed difference.
    A missing ego (no follower) gives 0."""
    if ego is None:
        return 0.0
    if front is None:
        gap, approach = np.inf, 0.0
    else:
        gap = front.position[0] - ego.position[0] - (ego.LENGTH + front.LENGTH) / 2.0
        if not isinstance(front, Vehicle):  # the lane end
            gap = gap - LANE_END_MARGIN
        approach = ego.speed - front.speed
    own = params_of(ego)
    if params is not None and params.desired_speed != own.desired_speed:
        # A driver judging another vehicle uses its own a, b, T0, d0, delta but the other's desired
        # speed (highway-env's IDMVehicle.acceleration: ``ego_vehicle.target_speed``).
        params = params.replace(desired_speed=own.desired_speed)
    return float(idm_acceleration(params or own, ego.speed, gap, approach))


class LaneMixin:
    """Scenario lane numbers (0..lanes-1 main, ``lanes`` auxiliary) and the route rule."""

    is_mission = False
    #: The mission vehicle's scenario (``traffic.kinds``; None for the others). Not named ``goal``: highway-env (1.12.2 on) sets
    #: ``Vehicle.goal = None`` in its constructor for its own goal-conditioned envs.
    mission_goal = None
    #: Urgent merge (scenario options ``urgent_merge_distance`` / ``urgent_merge_braking``): within
    #: this distance [m] of the merge lane's end x ``merge_end`` the merging driver accepts a new
    #: follower braking up to ``urgent_braking`` [m/s^2]. 0: off.
    urgent_distance = 0.0
    urgent_braking = URGENT_MERGE_BRAKING
    #: Exit rule ``swerve_at_ramp`` (the authors' route): from the ramp's start this exiting driver
    #: heads for the ramp from whatever lane it is in (``follow_road``).
    swerve_at_ramp = False
    merge_end = float("inf")
    #: [m/s] scenario option ``speed_floor``: the slowest a vehicle that has not crashed drives.
    speed_floor = 0.0

    @property
    def lane_number(self) -> int:
        return self.road.network.lane_number(self.lane_index)

    @property
    def target_lane_number(self) -> int:
        return self.road.network.lane_number(self.target_lane_index)

    def may_enter(self, lane_index) -> bool:
        """Only the exit's mission vehicle may change into the auxiliary lane (the merge's mission
        vehicle starts there and never goes back)."""
        is_aux = self.road.network.lane_number(lane_index) == self.road.network.n_main
        return not is_aux or (self.is_mission and self.mission_goal.mission_may_enter_aux)

    def follow_road(self) -> None:
        """highway-env's ``follow_road``; under the exit rule ``swerve_at_ramp``, once the front of
        the vehicle reaches the ramp's start (``aux_end``, as ``follow_road`` advances a section) the
        target is the ramp, from any lane, without a safety check (the authors' route rule)."""
        super().follow_road()
        lay = self.road.network.layout
        if (
            self.swerve_at_ramp
            and self.position[0] > lay.aux_end - self.LENGTH / 2.0
            and self.target_lane_number != self.road.network.n_main
        ):
            self.target_lane_index = self.road.network.index_of(self.road.network.n_main, self.position[0])

    def at_exit_goal(self) -> bool:
        """The exit's mission vehicle on the exit lane stays there."""
        return self.is_mission and self.mission_goal.stays_on_goal() and self.goal_direction() == 0

    def goal_direction(self) -> int:
        """+1 / -1: the side the mission vehicle must move to; 0 when on its goal lane."""
        if self.mission_goal is None:
            return 0
        return int(self.mission_goal.goal_direction(self.lane_number, self.road.network.n_main))

    def route_accepts(self, lane_index) -> bool:
        """Route rule of the mission vehicle: toward the goal only, when both safety criteria hold
        (new follower ``a'_n > -b_safe`` and itself ``a'_ego > -b_safe``, both predicted with the
        mission driver's own parameters), no incentive term. Near the merge lane's end (urgent
        merge) the follower's bound is ``max(b_safe, urgent_braking)``."""
        direction = self.goal_direction()
        if direction == 0 or np.sign(self.road.network.lane_number(lane_index) - self.lane_number) != direction:
            return False
        new_front, new_rear = self.road.neighbour_vehicles(self, lane_index)
        p = params_of(self)
        b_follower = p.safe_braking
        if self.merge_end - self.position[0] < self.urgent_distance:  # set on the merge's mission vehicle only
            b_follower = max(b_follower, self.urgent_braking)
        return idm_of(new_rear, self, p) > -b_follower and idm_of(self, new_front) > -p.safe_braking

    def mission_lane_change(self) -> bool:
        """Try the route rule toward the goal; True when it applies (the goal is not reached yet)."""
        if self.goal_direction() == 0:
            return False
        # Unlike other vehicles, the mission vehicle may also change lane when stopped: a merging
        # vehicle halted at the lane end must still be able to take a gap once one opens.
        for lane_index in self.road.network.side_lanes(self.lane_index):
            if self.road.network.get_lane(lane_index).is_reachable_from(self.position) and self.route_accepts(
                lane_index
            ):
                self.target_lane_index = lane_index
        return True

    def drive_idm(self, acc_max: float) -> None:
        """Steer toward the target lane and apply IDM toward the leader of the current lane (and,
        while changing, of the target lane: the smaller of the two), clipped to ``+-acc_max``:
        highway-env's ``IDMVehicle.act`` without its decision part."""
        steering = np.clip(
            self.steering_control(self.target_lane_index), -self.MAX_STEERING_ANGLE, self.MAX_STEERING_ANGLE
        )
        front, _ = self.road.neighbour_vehicles(self, self.lane_index)
        acc = idm_of(self, front)
        if self.lane_number != self.target_lane_number:
            target_front, _ = self.road.neighbour_vehicles(self, self.target_lane_index)
            acc_target = idm_of(self, target_front)
            # Deadlock fix (scenarios.LANE_END_CREEP_SPEED): leaving the ending lane nearly stopped,
            # the mission vehicle no longer brakes for the lane end and moves into its gap.
            creep = (
                self.is_mission
                and front is not None
                and not isinstance(front, Vehicle)
                and self.speed < LANE_END_CREEP_SPEED
            )
            acc = acc_target if creep else min(acc, acc_target)
        acc = float(np.clip(acc, -acc_max, acc_max))
        Vehicle.act(self, {"steering": float(steering), "acceleration": acc})

    def step(self, dt: float) -> None:
        """highway-env's step, then no driving backwards (nor, with ``speed_floor``, slower than
        it unless crashed): ``traffic.fast.kernels.bicycle_step`` does the same."""
        super().step(dt)
        floor = 0.0 if self.crashed else self.speed_floor
        if self.speed < floor:
            self.speed = floor

    def on_state_update(self) -> None:
        if self.road:
            self.lane_index = self.road.network.get_closest_lane_index(self.position)
            self.lane = self.road.network.get_lane(self.lane_index)
            if self.road.record_history:
                self.history.appendleft(self.create_from(self))


class DriverVehicle(LaneMixin, IDMVehicle):
    """A human driver: highway-env's IDM/MOBIL vehicle with per-instance ``DriverParams``.

    Longitudinal: ``idm_acceleration`` toward the leader of its lane (and of the target lane while
    changing, the smaller of the two), clipped to ``+-max(ACC_MAX, max_accel)``. Lateral: every
    ``LANE_CHANGE_DELAY`` s, ``mobil_accepts`` on each side lane (the mission vehicle: the route
    rule), with highway-env's abort of a change when someone else is merging into the same gap.
    """

    def __init__(
        self,
        road,
        position,
        params: DriverParams,
        heading: float = 0.0,
        speed: float = 0.0,
        is_mission: bool = False,
        goal: str | None = None,
        **kwargs,
    ):
        super().__init__(road, position, heading=heading, speed=speed, target_speed=params.desired_speed, **kwargs)
        # Our own attributes are set after highway-env's constructor, so none of its can shadow them.
        self.params = params
        self.is_mission = bool(is_mission)
        self.mission_goal = goal
        # highway-env's hard clip is 6 m/s^2; a preset with a larger acc_max needs more.
        self.ACC_MAX = max(IDMVehicle.ACC_MAX, params.max_accel)
        self.COMFORT_ACC_MAX = params.max_accel
        self.COMFORT_ACC_MIN = -params.comfort_decel

    def acceleration(self, ego_vehicle, front_vehicle=None, rear_vehicle=None) -> float:
        return idm_of(ego_vehicle, front_vehicle)

    def desired_gap(self, ego_vehicle, front_vehicle=None, projected: bool = True) -> float:
        """highway-env's d* measured centre to centre: IDM d* plus a vehicle length."""
        return (
            float(desired_gap(params_of(ego_vehicle), ego_vehicle.speed, ego_vehicle.speed - front_vehicle.speed))
            + ego_vehicle.LENGTH
        )

    def act(self, action=None):
        if self.crashed:
            return
        self.follow_road()
        if self.enable_lane_change:
            self.change_lane_policy()
        self.drive_idm(self.ACC_MAX)

    def change_lane_policy(self) -> None:
        target = self.target_lane_number
        if self.lane_number != target:
            # A change in progress: abort it when another vehicle changing into the same lane is
            # just ahead (highway-env's rule, with the scenario lane numbers).
            for v in self.road.vehicles:
                if (
                    v is not self
                    and isinstance(v, LaneMixin)
                    and v.lane_number != target
                    and v.target_lane_number == target
                ):
                    d = v.position[0] - self.position[0]
                    if 0 < d < self.desired_gap(self, v):
                        self.target_lane_index = self.lane_index
                        break
            return
        if not utils.do_every(self.LANE_CHANGE_DELAY, self.timer):
            return
        self.timer = 0
        if self.is_mission and (self.mission_lane_change() or self.at_exit_goal()):
            return
        if not self.road.network.layout.hv_lane_changes:
            return
        for lane_index in self.road.network.side_lanes(self.lane_index):
            if not self.may_enter(lane_index):
                continue
            if not self.road.network.get_lane(lane_index).is_reachable_from(self.position):
                continue
            if abs(self.speed) < 1:
                continue
            if self.mobil(lane_index):
                self.target_lane_index = lane_index

    def mobil(self, lane_index) -> bool:
        """MOBIL (``traffic.drivers.mobil_accepts``). The followers' accelerations are predicted with
        this driver's own parameters, as highway-env's ``IDMVehicle.mobil`` does: a driver judges a
        gap by its own standards, not by the follower's (unknown to it). An aggressive driver thus
        expects the others to accept the short gaps it would accept itself."""
        new_front, new_rear = self.road.neighbour_vehicles(self, lane_index)
        old_front, old_rear = self.road.neighbour_vehicles(self)
        p = self.params
        return bool(
            mobil_accepts(
                p,
                a_ego=idm_of(self, old_front),
                a_ego_new=idm_of(self, new_front),
                a_new_follower=idm_of(new_rear, new_front, p),
                a_new_follower_new=idm_of(new_rear, self, p),
                a_old_follower=idm_of(old_rear, self, p),
                a_old_follower_new=idm_of(old_rear, old_front, p),
            )
        )


class ScenarioAV(LaneMixin, MDPVehicle):
    """An autonomous vehicle: highway-env's ``MDPVehicle`` (meta-actions, target speeds 20/25/30).

    With ``autopilot`` set (no action this policy step) it drives with IDM and the moderate
    preset and keeps its lane; a mission AV on autopilot changes lanes with the route rule.
    A non-mission AV's lane change into the auxiliary lane is ignored.
    """

    LANE_CHANGE_DELAY = IDMVehicle.LANE_CHANGE_DELAY

    def __init__(
        self,
        road,
        position,
        heading: float = 0.0,
        speed: float = 0.0,
        is_mission: bool = False,
        goal: str | None = None,
        **kwargs,
    ):
        super().__init__(road, position, heading=heading, speed=speed, **kwargs)
        self.is_mission = bool(is_mission)
        self.mission_goal = goal
        self.params = AV_DRIVER_PARAMS
        self.autopilot = True
        self.timer = (np.sum(self.position) * np.pi) % self.LANE_CHANGE_DELAY

    def act(self, action=None):
        if action is None and self.autopilot:
            self._autopilot()
            return
        if action in ("LANE_LEFT", "LANE_RIGHT"):
            _from, _to, _id = self.target_lane_index
            n_lanes = len(self.road.network.graph[_from][_to])
            new = (_from, _to, int(np.clip(_id + (1 if action == "LANE_RIGHT" else -1), 0, n_lanes - 1)))
            if not self.may_enter(new):
                action = None  # holds the current target, like IDLE
        super().act(action)

    def _autopilot(self) -> None:
        if self.crashed:
            return
        self.follow_road()
        if (
            self.is_mission
            and self.lane_number == self.target_lane_number
            and utils.do_every(self.LANE_CHANGE_DELAY, self.timer)
        ):
            self.timer = 0
            self.mission_lane_change()
        self.drive_idm(IDMVehicle.ACC_MAX)

    def step(self, dt: float) -> None:
        self.timer += dt
        super().step(dt)
