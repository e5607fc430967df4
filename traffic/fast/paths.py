"""The fast backend's two implementations of its hot kernels behind one interface, chosen once.

``NumpyKernels`` is the reference (array expressions); ``NumbaKernels`` runs the compiled forms
of ``traffic.fast.numba_kernels``. Both compute the same bits (tested). A ``FastSimulator`` picks
one at construction (``make_kernels()``: numba when installed, unless ``SOCIALDRIVE_NUMBA=0``,
the project's one numba switch, also read by ``centrality``) and calls only these methods, each
on its ``FastState`` ``s`` and ``FastRoad`` ``road`` (``traffic.fast.state``; the kernels read no
simulator):

- ``index(s, road)``: what neighbour queries need this sub-step (numpy: lane membership; numba:
  the x order of each slot's objects);
- ``neighbours(s, road, index, b, i, q)``: leader and follower of vehicle ``i`` of slot ``b`` on lane ``q``;
- ``idm_inputs(s, road, b, ego, front, judge)``: the arguments of ``traffic.drivers.idm_acceleration``;
- ``lane_change_candidates(s, road, lane, target, alive, autopilot)``: the lane changes to evaluate;
- ``collide(s, road, dt)``: the collision pass over a sub-step of ``dt`` seconds;
- ``end_sub_step(s, road, t)``: lanes, vehicles leaving the road, the mission's resolution.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from ..checks import check_choice
from ..params import DriverParamArrays
from ..scenarios import LANE_END_MARGIN
from . import kernels as K
from . import numba_kernels
from .state import FIELD, FastRoad, FastState

LANE_CHANGE_DELAY = 1.0  # [s], IDMVehicle.LANE_CHANGE_DELAY
ON_LANE_MARGIN = 1.0  # [m], Road.neighbour_vehicles uses on_lane(margin=1)
#: The environment variable that switches numba off (``0``) for every package of the project.
NUMBA_SWITCH = "SOCIALDRIVE_NUMBA"


def _on_lane_half_width(road: FastRoad) -> float:
    """[m] how far from a lane's centre an object counts as on it (highway-env's ``on_lane`` margin)."""
    return road.layout.lane_width / 2.0 + ON_LANE_MARGIN


class NumpyKernels:
    """The reference implementation: array expressions over (slot, vehicle)."""

    name = "numpy"

    def index(self, s: FastState, road: FastRoad):
        """(B, L, Nt) whether each object counts as on each lane for neighbour search:
        ``|y - lane y| <= w/2 + 1 m`` (highway-env's ``on_lane`` margin), present objects only."""
        on = np.abs(s.y[:, None, :] - road.lane_y[None, :, None]) <= _on_lane_half_width(road)
        on &= s.present[:, None, :]
        return on

    def neighbours(self, s: FastState, road: FastRoad, on, b, i, q):
        """Leader (nearest with x >= x_i) and follower (nearest with x < x_i) of vehicle ``i`` of
        slot ``b`` on lane ``q`` (flat index arrays of one length): columns, -1 for none."""
        mask = on[b, q]  # (M, Nt)
        ds = s.x[b] - s.x[b, i][:, None]
        mask = mask & (road.columns[None, :] != i[:, None])
        ahead = mask & (ds >= 0.0)
        behind = mask & (ds < 0.0)
        front = np.argmin(np.where(ahead, ds, np.inf), axis=1)
        rear = np.argmax(np.where(behind, ds, -np.inf), axis=1)
        front = np.where(ahead.any(axis=1), front, -1)
        rear = np.where(behind.any(axis=1), rear, -1)
        return front, rear

    def idm_inputs(self, s: FastState, road: FastRoad, b, ego, front, judge):
        """(ego speed, bumper-to-bumper gap (inf without a leader; a lane-end obstacle seen
        ``LANE_END_MARGIN`` closer), approach rate, the parameters of ``judge`` with the ego's own
        desired speed, whether there is an ego), as ``traffic.highway.vehicles.idm_of`` builds them."""
        valid = ego >= 0
        e = np.where(valid, ego, 0)
        has = front >= 0
        fr = np.where(has, front, 0)
        v_e = s.speed[b, e]
        gap = np.where(has, s.x[b, fr] - s.x[b, e] - 0.5 * (road.length[e] + road.length[fr]), np.inf)
        gap = np.where(fr >= road.n_vehicles, gap - LANE_END_MARGIN, gap)  # the lane end, seen closer
        approach = np.where(has, v_e - s.speed[b, fr], 0.0)
        rows = dataclasses.replace(s.param_rows(b, judge), desired_speed=s.param_rows(b, e).desired_speed)
        return v_e, gap, approach, rows, valid

    def lane_change_candidates(self, s: FastState, road: FastRoad, lane, target, alive, autopilot: bool):
        """``DriverVehicle.change_lane_policy``'s candidates: every ``LANE_CHANGE_DELAY`` of its
        timer (reset here) a vehicle keeping its lane tries each side lane of its road section,
        left then right: MOBIL (moving HVs; only the exit's mission vehicle may enter the
        auxiliary lane) or, for the mission vehicle off its goal lane, its route toward the goal.
        Returns (b, i, side, is_route), left candidates of all vehicles before right ones."""
        L = road.layout
        deciders = alive & ~road.is_av[None, :]
        if autopilot and road.mission_av:  # the autopilot mission AV follows its route
            deciders[:, road.mission_index] |= alive[:, road.mission_index]
        due = deciders & (lane == target) & (s.timer[:, : road.n_vehicles] > LANE_CHANGE_DELAY)
        db, di = np.nonzero(due)
        s.timer[db, di] = 0.0
        lane_d, x_d = lane[db, di], s.x[db, di]
        mission = road.is_mission[di]
        direction = np.where(mission, road.goal_direction(lane_d), 0)
        route = direction != 0
        mobil = ~route & ~road.is_av[di] & (np.abs(s.speed[db, di]) >= 1.0) & bool(L.hv_lane_changes)
        if L.kind.stays_on_goal():  # the exit's mission vehicle stays on the exit lane
            mobil &= ~(mission & (lane_d == L.aux_lane))
        picks, sides, flags = [], [], []
        for side in (-1, 1):
            side_ok = road.is_side_lane(lane_d, x_d, side)
            ok_route = route & side_ok & (direction == side)
            ok_mobil = mobil & side_ok & ((lane_d + side != L.aux_lane) | road.may_enter_aux[di])
            k = np.nonzero(ok_route | ok_mobil)[0]
            picks.append(k)
            sides.append(np.full(len(k), side, dtype=np.int64))
            flags.append(ok_route[k])
        k = np.concatenate(picks)
        return db[k], di[k], np.concatenate(sides), np.concatenate(flags)

    def collide(self, s: FastState, road: FastRoad, dt: float) -> None:
        """``Road.step`` collisions: every pair (i < j) of present objects; an intersection
        crashes both, a predicted one within dt gives each half the separating translation (all
        of it against an obstacle), applied at the next step (which also marks the crash)."""
        Nt, N = road.n_total, road.n_vehicles
        iu, ju = road.pairs
        dx, dy = s.x[:, ju] - s.x[:, iu], s.y[:, ju] - s.y[:, iu]
        reach = (road.diagonal[iu] + road.diagonal[ju]) / 2.0 + s.speed[:, iu] * dt
        # A cheap superset first (squared distances), then highway-env's exact pre-check
        # ``norm(p_j - p_i) > reach`` (numpy's norm, bit for bit) on the few candidates.
        cand = (dx * dx + dy * dy <= (np.abs(reach) + 1e-6) ** 2) & s.present[:, iu] & s.present[:, ju]
        if not cand.any():
            return
        pb, pk = np.nonzero(cand)
        dxc, dyc = dx[pb, pk], dy[pb, pk]
        keep = ~(np.sqrt(K.dot2(dxc, dyc, dxc, dyc)) > reach[pb, pk])
        if not keep.any():
            return
        pb, pk = pb[keep], pk[keep]
        a, c = iu[pk], ju[pk]

        def box(k):  # object k of each pair as rectangles_collide takes it: centre, heading, size, velocity
            heading = s.heading[pb, k]
            speed = s.speed[pb, k]
            return (
                s.x[pb, k],
                s.y[pb, k],
                heading,
                road.length[k],
                road.width[k],
                speed * np.cos(heading),
                speed * np.sin(heading),
            )

        inter, will, tx, ty = K.rectangles_collide(*box(a), *box(c), dt)
        s.crashed[pb[inter], a[inter]] = True
        s.crashed[pb[inter], c[inter]] = True
        if will.any():
            pb, a, c, tx, ty = pb[will], a[will], c[will], tx[will], ty[will]
            obstacle = ~road.is_vehicle[c]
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
            s.impact_x[rows_b[o], rows_v[o]] = rows_tx[o]
            s.impact_y[rows_b[o], rows_v[o]] = rows_ty[o]
            s.impact[rows_b[o], rows_v[o]] = True

    def end_sub_step(self, s: FastState, road: FastRoad, t) -> None:
        """Each present vehicle's lane (collisions do not read lanes, so they may come first);
        vehicles past the end of their road leave (main: ``x > length``; exit ramp:
        ``x > ramp_end``); then the mission resolves, once: failed at the mission vehicle's crash,
        else success when merge: on a main lane past the merge section / exit: on the off-ramp."""
        L, N = road.layout, road.n_vehicles
        x = s.x[:, :N]
        s.lane[:, :N] = np.where(s.present[:, :N], road.lane_number(x, s.y[:, :N]), s.lane[:, :N])
        if x.max() > min(L.length, L.ramp_end):  # nobody near a road's end: nothing to do
            s.present[:, :N] &= ~(x > L.kind.road_end(x, s.lane[:, :N] == L.aux_lane, L))
        m = road.mission_index
        if m < 0:
            return
        running = ~s.mission_done & ~s.mission_failed
        if not running.any():
            return
        failed = running & s.crashed[:, m]
        on_aux = s.lane[:, m] == L.aux_lane
        reached = L.kind.reached(s.x[:, m], on_aux, L)
        success = running & ~failed & reached
        s.mission_failed |= failed
        s.mission_time[...] = np.where(success, t, s.mission_time)
        s.mission_done |= success


def _indices(a) -> np.ndarray:
    return np.asarray(a, dtype=np.int64)


class NumbaKernels(NumpyKernels):
    """The compiled forms (``traffic.fast.numba_kernels``): the same arithmetic in the same order.
    Each method hands its kernel the plain arrays of the state and road it needs."""

    name = "numba"

    def index(self, s: FastState, road: FastRoad):
        return numba_kernels.sort_by_x(s.x)

    def neighbours(self, s: FastState, road: FastRoad, index, b, i, q):
        order, rank = index
        return numba_kernels.neighbours(
            s.x,
            s.y,
            s.present,
            road.lane_y,
            _on_lane_half_width(road),
            _indices(b),
            _indices(i),
            _indices(q),
            order,
            rank,
        )

    def idm_inputs(self, s: FastState, road: FastRoad, b, ego, front, judge):
        v_e, gap, approach, rows, valid = numba_kernels.idm_inputs(
            s.x,
            s.speed,
            road.length,
            s.params,
            _indices(b),
            _indices(ego),
            _indices(front),
            _indices(judge),
            road.n_vehicles,
            LANE_END_MARGIN,
            FIELD["desired_speed"],
        )
        return v_e, gap, approach, DriverParamArrays(*rows), valid

    def lane_change_candidates(self, s: FastState, road: FastRoad, lane, target, alive, autopilot: bool):
        L = road.layout
        return numba_kernels.lane_change_candidates(
            lane,
            target,
            s.x,
            s.speed,
            s.timer,
            alive,
            road.is_av,
            road.is_mission,
            road.may_enter_aux,
            bool(autopilot and road.mission_av),
            LANE_CHANGE_DELAY,
            L.lanes,
            float(L.aux_start),
            float(L.aux_end),
            bool(L.kind.on_ramp),
            bool(L.hv_lane_changes),
        )

    def collide(self, s: FastState, road: FastRoad, dt: float) -> None:
        numba_kernels.collide(
            s.x,
            s.y,
            np.cos(s.heading),
            np.sin(s.heading),
            s.speed,
            s.present,
            road.length,
            road.width,
            road.diagonal,
            road.n_vehicles,
            dt,
            s.crashed,
            s.impact,
            s.impact_x,
            s.impact_y,
        )

    def end_sub_step(self, s: FastState, road: FastRoad, t) -> None:
        L = road.layout
        numba_kernels.after_sub_step(
            s.x,
            s.y,
            s.lane,
            s.present,
            s.crashed,
            s.mission_done,
            s.mission_failed,
            s.mission_time,
            t,
            road.n_vehicles,
            L.lanes,
            float(L.lane_width),
            float(road.aux_range[0]),
            float(road.aux_range[1]),
            not L.kind.on_ramp,
            float(L.aux_end),
            float(L.length),
            float(L.ramp_end),
            road.mission_index,
        )


KERNELS = {"numpy": NumpyKernels, "numba": NumbaKernels}


def default_kernels() -> str:
    """``"numba"`` when numba is installed, else ``"numpy"``; ``SOCIALDRIVE_NUMBA=0`` forces the
    numpy reference path (``1``, the default: numba when installed)."""
    switch = check_choice(NUMBA_SWITCH, os.environ.get(NUMBA_SWITCH, "1"), ("0", "1"))
    return "numba" if switch == "1" and numba_kernels.AVAILABLE else "numpy"


def make_kernels(name: str | None = None) -> NumpyKernels:
    """The kernels ``name`` (``"numpy"`` | ``"numba"``; None: ``default_kernels()``)."""
    name = default_kernels() if name is None else check_choice("kernels", name, tuple(KERNELS))
    if name == "numba" and not numba_kernels.AVAILABLE:
        raise ValueError("kernels='numba' but numba is not installed (pip install numba)")
    return KERNELS[name]()
