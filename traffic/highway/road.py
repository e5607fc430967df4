"""The scenario roads on highway-env: a ``RoadNetwork`` and a ``Road`` built from a ``RoadLayout``.

Geometry (``traffic.scenarios``): straight lanes, lane ``i`` centred at ``y = i * lane_width``,
the auxiliary lane has index ``lanes``. Road sections (highway-env nodes):

- main road: ``a -> b`` (x in [MAIN_ROAD_START, aux_start]: the lanes begin behind x = 0), ``b -> c`` (the main lanes plus the auxiliary
  lane, x in [aux_start, aux_end]: the only place where one can change to or from it),
  ``c -> d`` (x in [aux_end, length]);
- merge: the on-ramp ``r -> b`` at the auxiliary lane's y from ``ramp_start`` to ``aux_start``
  (forbidden: no lane change), and an ``Obstacle`` at the lane end ``(aux_end, aux y)``;
- exit: the off-ramp ``c -> e`` at the auxiliary lane's y from ``aux_end`` to ``ramp_end``.

highway-env finds a vehicle's lane by looping over every lane, and its neighbours by looping
over every vehicle, each time it is asked; with straight lanes both are simple arithmetic, so
``ScenarioNetwork`` and ``ScenarioRoad`` answer the same questions from the geometry and from a
per-sub-step sorted index of the vehicles in each lane (see the ``traffic.scenarios`` docstring
for the lane-membership rule, which is highway-env's ``on_lane`` margin).
"""

from __future__ import annotations

from bisect import bisect_left

import numpy as np
from highway_env.road.lane import LineType, StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.objects import Obstacle

from ..scenarios import MAIN_ROAD_START, RoadLayout

#: Lateral margin beyond half a lane width within which a vehicle counts as on a lane [m]
#: (highway-env's ``Road.neighbour_vehicles`` uses ``on_lane(..., margin=1)``).
LANE_MARGIN = 1.0


class ScenarioNetwork(RoadNetwork):
    """A ``RoadNetwork`` of a scenario whose closest-lane lookup is computed from the geometry."""

    def __init__(self, layout: RoadLayout):
        super().__init__()
        self.layout = layout
        self.n_main = layout.lanes
        self.width = layout.lane_width
        self.aux_range = layout.kind.aux_extent(layout)

    def lane_number(self, lane_index) -> int:
        """The scenario lane (0..lanes-1 main, ``lanes`` auxiliary) of a highway-env lane index."""
        _from, _to, _id = lane_index
        if _from == "r" or (_from == "c" and _to == "e"):
            return self.n_main
        return int(_id)

    def number_of(self, y: float, x: float) -> int:
        """The scenario lane closest to a position (the auxiliary lane only where it exists)."""
        n = int(round(y / self.width))
        n = min(max(n, 0), self.n_main)
        if n == self.n_main and not (self.aux_range[0] - 5.0 <= x <= self.aux_range[1] + 5.0):
            n = self.n_main - 1
        return n

    def index_of(self, n: int, x: float):
        """The highway-env lane index of scenario lane ``n`` at ``x``."""
        lay = self.layout
        if n == self.n_main:  # auxiliary
            if lay.kind.on_ramp:
                return ("r", "b", 0) if x < lay.aux_start else ("b", "c", n)
            return ("b", "c", n) if x <= lay.aux_end else ("c", "e", 0)
        if x < lay.aux_start:
            return ("a", "b", n)
        if x <= lay.aux_end:
            return ("b", "c", n)
        return ("c", "d", n)

    def get_closest_lane_index(self, position, heading=None):
        return self.index_of(self.number_of(position[1], position[0]), position[0])


def build_network(layout: RoadLayout) -> ScenarioNetwork:
    """The lanes of a scenario (see the module docstring)."""
    net = ScenarioNetwork(layout)
    L, w = layout.lanes, layout.lane_width
    c, s, n = LineType.CONTINUOUS_LINE, LineType.STRIPED, LineType.NONE
    sections = (
        ("a", "b", MAIN_ROAD_START, layout.aux_start),
        ("b", "c", layout.aux_start, layout.aux_end),
        ("c", "d", layout.aux_end, layout.length),
    )
    for _from, _to, x0, x1 in sections:
        for i in range(L):
            right = c if i == L - 1 and _from != "b" else (s if i == L - 1 else n)
            net.add_lane(
                _from,
                _to,
                StraightLane(
                    [x0, i * w], [x1, i * w], width=w, line_types=[c if i == 0 else s, right], speed_limit=None
                ),
            )
        if _from == "b":  # the auxiliary lane beside the rightmost main lane
            net.add_lane("b", "c", StraightLane([x0, L * w], [x1, L * w], width=w, line_types=[s, c], speed_limit=None))
    # the on-ramp joins before the auxiliary lane, the off-ramp leaves after it
    if layout.kind.on_ramp:
        ramp, (start, end) = ("r", "b"), (layout.ramp_start, layout.aux_start)
    else:
        ramp, (start, end) = ("c", "e"), (layout.aux_end, layout.ramp_end)
    net.add_lane(
        *ramp,
        StraightLane([start, L * w], [end, L * w], width=w, line_types=[c, c], forbidden=True, speed_limit=None),
    )
    return net


class ScenarioRoad(Road):
    """A highway-env ``Road`` with fast neighbour search and collision pre-check.

    ``neighbour_vehicles`` returns what highway-env's would with ``neighbour_vehicles_connected_lanes``
    on straight, continuous lanes: the nearest entity (vehicle or obstacle) ahead (``x >= x_ego``)
    and behind (``x < x_ego``) among those within ``width/2 + 1 m`` of the lane's centre line.
    """

    def __init__(self, network: ScenarioNetwork, np_random=None, record_history: bool = False):
        super().__init__(network=network, np_random=np_random, record_history=record_history)
        self._index = None

    # -- neighbour search -----------------------------------------------------------------------
    def invalidate(self) -> None:
        """Positions or the vehicle list changed: rebuild the lane index on the next query."""
        self._index = None

    def _build_index(self):
        net: ScenarioNetwork = self.network
        entities = [*self.vehicles, *self.objects]
        lanes = []
        if entities:
            xs = np.array([e.position[0] for e in entities])
            ys = np.array([e.position[1] for e in entities])
        else:
            xs = ys = np.zeros(0)
        half = net.width / 2.0 + LANE_MARGIN
        for n in range(net.n_main + 1):
            members = np.nonzero(np.abs(ys - n * net.width) <= half)[0]
            order = members[np.argsort(xs[members], kind="stable")]
            lanes.append((xs[order].tolist(), [entities[i] for i in order]))
        self._index = lanes
        return lanes

    def neighbour_vehicles(self, vehicle, lane_index=None):
        lane_index = lane_index or vehicle.lane_index
        if not lane_index:
            return None, None
        lanes = self._index or self._build_index()
        xs, ents = lanes[self.network.lane_number(lane_index)]
        x = vehicle.position[0]
        k = bisect_left(xs, x)
        front = rear = None
        for j in range(k, len(xs)):
            if ents[j] is not vehicle:
                front = ents[j]
                break
        for j in range(k - 1, -1, -1):
            if ents[j] is not vehicle:
                rear = ents[j]
                break
        return front, rear

    # -- dynamics -------------------------------------------------------------------------------
    def act(self) -> None:
        self.invalidate()
        super().act()

    def step(self, dt: float) -> None:
        """Step every vehicle, then handle collisions as highway-env does (pairs i < j, then
        vehicles against objects), calling the exact rectangle test only for pairs close enough
        to touch within the step."""
        vehicles = self.vehicles
        for vehicle in vehicles:
            vehicle.step(dt)
        self.invalidate()
        n = len(vehicles)
        if n:
            pos = np.array([v.position for v in vehicles])
            reach = np.array([v.diagonal / 2.0 + abs(v.speed) * dt for v in vehicles])
            d = np.hypot(pos[:, None, 0] - pos[None, :, 0], pos[:, None, 1] - pos[None, :, 1])
            close = d <= reach[:, None] + reach[None, :]
            for i, j in zip(*np.nonzero(np.triu(close, 1))):
                vehicles[i].handle_collisions(vehicles[j], dt)
            for obj in self.objects:
                od = np.hypot(pos[:, 0] - obj.position[0], pos[:, 1] - obj.position[1])
                for i in np.nonzero(od <= reach + obj.diagonal / 2.0)[0]:
                    vehicles[i].handle_collisions(obj, dt)


def build_road(layout: RoadLayout, np_random=None, record_history: bool = False) -> ScenarioRoad:
    """The road of a scenario with its lane-end obstacle (merge)."""
    road = ScenarioRoad(build_network(layout), np_random=np_random, record_history=record_history)
    if layout.kind.on_ramp:
        road.objects.append(Obstacle(road, [layout.aux_end, layout.lanes * layout.lane_width]))
    return road
