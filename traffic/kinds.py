"""The scenarios as objects: one class per scenario (merge, exit, highway) owning what makes it
that scenario, in a registry (``SCENARIO_TYPES``). Both backends, the envs, the observation and
the commands ask the scenario object; no other module tests a scenario's name.

Every scenario runs on a straight multi-lane road with an auxiliary lane (index ``lanes``) beside
the rightmost main lane. What differs (the ``traffic.scenarios`` docstring has the semantics):

- the road: ``on_ramp`` (merge: the auxiliary lane comes in from ``ramp_start`` and ends at
  ``aux_end`` in a lane-end obstacle) or an off-ramp (exit: it begins at ``aux_start`` and goes on
  as the ramp to ``ramp_end``), ``aux_extent``;
- the start: ``mission_start`` and the authors' platoon details (``platoon_offsets``,
  ``platoon_resolves_gaps``, ``authors_mission_x``, ``mixed_mission_x``);
- the mission rule: ``goal_direction``, ``on_goal``, ``decided``, ``reached``,
  ``mission_may_enter_aux``, ``has_exit_rule``;
- the end rule: ``road_end`` (where a vehicle leaves), ``follow_road`` (which lane a target lane
  continues into).

Adding a scenario is a subclass here and its entry in ``SCENARIO_TYPES``:

>>> scenario_type("merge").decided(np.array([0, 1]), aux_lane=1).tolist()
[True, False]
>>> scenario_type("highway").has_mission, scenario_type("highway").road
(False, 'merge')
"""

from __future__ import annotations

import numpy as np

from .checks import check_choice

#: [m] ``mixed`` exit: the exiting vehicle starts this far upstream of the exit lane's start (on the
#: left lane), with room to change into the right lane and then the exit lane.
MIXED_EXIT_UPSTREAM = 250.0
#: The authors' exit start (``_vehicles_exit_highway``): the exiting vehicle on the left lane at
#: 68 + U(0, 1) m (their 73-74 m in every 150th episode is left out).
AUTHORS_EXIT_MISSION_X = (68.0, 69.0)


class Scenario:
    """A scenario: its road, start, mission rule and end rule (module docstring). Arrays in, arrays out."""

    name = ""
    #: the road it runs on (``scenarios.PAPER_ROADS`` and the dense defaults are per road)
    road = ""
    has_mission = True
    #: merge: the auxiliary lane is an on-ramp ending in an obstacle; exit: an off-ramp
    on_ramp = True
    #: the mission vehicle may change into the auxiliary lane (exit only: the merger starts there)
    mission_may_enter_aux = False
    #: the exit rule (``swerve_at_ramp`` / ``lane_change``) applies
    has_exit_rule = False
    #: the authors' platoon: running offsets per vehicle, safe gaps resolved (merge); their exit is as drawn
    platoon_offsets = True
    platoon_resolves_gaps = True
    authors_mission_x: tuple[float, float] | None = None
    #: ``dense`` road defaults of this scenario (the paper layout's are ``scenarios.PAPER_ROADS``)
    dense_road: dict = {}

    def aux_extent(self, L) -> tuple[float, float]:
        """(x0, x1) where the auxiliary lane exists."""
        return (L.ramp_start, L.aux_end) if self.on_ramp else (L.aux_start, L.ramp_end)

    def aux_in_section(self, x, L):
        """Whether the auxiliary lane at ``x`` lies in the section beside the main lanes
        (``aux_start..aux_end``; an on-ramp from its start, an off-ramp up to its end)."""
        return (x >= L.aux_start) if self.on_ramp else (x <= L.aux_end)

    def mission_start(self, L) -> tuple[float, int]:
        """(x, lane) where the mission vehicle starts (``mission_x`` 0: the scenario's default)."""
        raise NotImplementedError

    def mixed_mission_x(self, L) -> float:
        """The centre of the mission vehicle's start window under ``mixed`` traffic."""
        return self.mission_start(L)[0]

    def goal_direction(self, lane, n_main):
        """+1 / -1: the side the mission vehicle must move to; 0 on its goal lane."""
        raise NotImplementedError

    def on_goal(self, lane, aux_lane):
        """Whether the mission vehicle is on its goal's side (merge: a main lane; exit: the exit lane)."""
        raise NotImplementedError

    def decided(self, target_lane, aux_lane):
        """The authors' mission decision: the target lane is on the goal's side."""
        return self.on_goal(target_lane, aux_lane)

    def reached(self, x, on_aux, L):
        """Mission success: past the merge section on a main lane / on the off-ramp."""
        raise NotImplementedError

    def stays_on_goal(self) -> bool:
        """Once on its goal lane the mission vehicle makes no other lane change (exit: the exit lane)."""
        return False

    def road_end(self, x, on_aux_lane, L):
        """[m] Where each vehicle leaves the road (main: ``length``)."""
        return np.full(np.shape(x), L.length)

    def follow_road(self, target, x, L, vehicle_length):
        """The lane each target lane continues into as the vehicle's front passes a section end."""
        return target


class Merge(Scenario):
    """f_m: the mission vehicle merges from an on-ramp that ends at ``aux_end``."""

    name = road = "merge"

    def mission_start(self, L):
        return (L.mission_x or L.aux_start - 80.0, L.aux_lane)

    def goal_direction(self, lane, n_main):
        return np.where(np.asarray(lane) == n_main, -1, 0)

    def on_goal(self, lane, aux_lane):
        return np.asarray(lane) < aux_lane

    def reached(self, x, on_aux, L):
        return (np.asarray(x) > L.aux_end) & ~np.asarray(on_aux)

    def follow_road(self, target, x, L, vehicle_length):
        # the merge lane's continuation past its end is the rightmost main lane
        return np.where((target == L.aux_lane) & (x > L.aux_end - vehicle_length / 2.0), L.lanes - 1, target)


class Exit(Scenario):
    """f_e: the mission vehicle leaves by the exit lane (``aux_start..aux_end``) and the off-ramp."""

    name = road = "exit"
    on_ramp = False
    mission_may_enter_aux = True
    has_exit_rule = True
    platoon_offsets = False
    platoon_resolves_gaps = False
    authors_mission_x = AUTHORS_EXIT_MISSION_X
    dense_road = {"aux_start": 400.0, "aux_end": 500.0, "ramp_end": 650.0}

    def mission_start(self, L):
        return (L.mission_x or L.spawn_start + 100.0, 0)

    def mixed_mission_x(self, L):
        return L.aux_start - MIXED_EXIT_UPSTREAM

    def goal_direction(self, lane, n_main):
        return np.where(np.asarray(lane) < n_main, 1, 0)

    def on_goal(self, lane, aux_lane):
        return np.asarray(lane) == aux_lane

    def reached(self, x, on_aux, L):
        return (np.asarray(x) > L.aux_end) & np.asarray(on_aux)

    def stays_on_goal(self) -> bool:
        return True

    def road_end(self, x, on_aux_lane, L):
        # on the off-ramp (the auxiliary lane past aux_end) the road ends at ramp_end
        return np.where(np.asarray(on_aux_lane) & (np.asarray(x) > L.aux_end), L.ramp_end, L.length)


class Highway(Merge):
    """The merge road without a mission vehicle (driving without a mission)."""

    name = "highway"
    has_mission = False


#: The scenarios by name.
SCENARIO_TYPES: dict[str, Scenario] = {s.name: s for s in (Merge(), Exit(), Highway())}


def scenario_type(name: str) -> Scenario:
    """The scenario object of ``name``; an unknown name is a ``ValueError`` naming the accepted ones."""
    return SCENARIO_TYPES[check_choice("scenario", name, tuple(SCENARIO_TYPES))]
