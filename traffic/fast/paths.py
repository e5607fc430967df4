"""The fast backend's two implementations of its hot kernels behind one interface, chosen once.

``NumpyKernels`` is the reference (array expressions); ``NumbaKernels`` runs the compiled forms
of ``traffic.fast.numba_kernels``. Both compute the same bits (tested). A ``FastSimulator`` picks
one at construction (``make_kernels()``: numba when installed, unless ``SOCIALDRIVE_NUMBA=0``,
the project's one numba switch, also read by ``centrality``) and calls only these methods:

- ``index(sim)``: what neighbour queries need this sub-step (numpy: lane membership; numba: the
  x order of each slot's objects);
- ``neighbours(sim, index, b, i, q)``: leader and follower of vehicle ``i`` of slot ``b`` on lane ``q``;
- ``idm_inputs(sim, b, ego, front, judge)``: the arguments of ``traffic.drivers.idm_acceleration``;
- ``lane_change_candidates(sim, lane, target, alive, autopilot)``: the lane changes to evaluate;
- ``collide(sim)``: the collision pass;
- ``end_sub_step(sim, t)``: lanes, vehicles leaving the road, the mission's resolution.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from ..checks import check_choice
from ..params import FIELD_RANGES, DriverParamArrays
from ..scenarios import LANE_END_MARGIN
from . import kernels as K
from . import numba_kernels

LANE_CHANGE_DELAY = 1.0  # [s], IDMVehicle.LANE_CHANGE_DELAY
ON_LANE_MARGIN = 1.0  # [m], Road.neighbour_vehicles uses on_lane(margin=1)
#: Row of each driver parameter in ``FastSimulator.params``.
FIELD = {name: k for k, name in enumerate(FIELD_RANGES)}
#: The environment variable that switches numba off (``0``) for every package of the project.
NUMBA_SWITCH = "SOCIALDRIVE_NUMBA"


class NumpyKernels:
    """The reference implementation: array expressions over (slot, vehicle)."""

    name = "numpy"

    def index(self, sim):
        """(B, L, Nt) whether each object counts as on each lane for neighbour search:
        ``|y - lane y| <= w/2 + 1 m`` (highway-env's ``on_lane`` margin), present objects only."""
        half = sim.layout.lane_width / 2.0 + ON_LANE_MARGIN
        on = np.abs(sim.y[:, None, :] - sim.lane_y[None, :, None]) <= half
        on &= sim.present[:, None, :]
        return on

    def neighbours(self, sim, on, b, i, q):
        """Leader (nearest with x >= x_i) and follower (nearest with x < x_i) of vehicle ``i`` of
        slot ``b`` on lane ``q`` (flat index arrays of one length): columns, -1 for none."""
        mask = on[b, q]  # (M, Nt)
        ds = sim.x[b] - sim.x[b, i][:, None]
        mask = mask & (sim._cols[None, :] != i[:, None])
        ahead = mask & (ds >= 0.0)
        behind = mask & (ds < 0.0)
        front = np.argmin(np.where(ahead, ds, np.inf), axis=1)
        rear = np.argmax(np.where(behind, ds, -np.inf), axis=1)
        front = np.where(ahead.any(axis=1), front, -1)
        rear = np.where(behind.any(axis=1), rear, -1)
        return front, rear

    def idm_inputs(self, sim, b, ego, front, judge):
        """(ego speed, bumper-to-bumper gap (inf without a leader; a lane-end obstacle seen
        ``LANE_END_MARGIN`` closer), approach rate, the parameters of ``judge`` with the ego's own
        desired speed, whether there is an ego), as ``traffic.highway.vehicles.idm_of`` builds them."""
        valid = ego >= 0
        e = np.where(valid, ego, 0)
        has = front >= 0
        fr = np.where(has, front, 0)
        v_e = sim.speed[b, e]
        gap = np.where(has, sim.x[b, fr] - sim.x[b, e] - 0.5 * (sim.length[e] + sim.length[fr]), np.inf)
        gap = np.where(fr >= sim.n_vehicles, gap - LANE_END_MARGIN, gap)  # the lane end, seen closer
        approach = np.where(has, v_e - sim.speed[b, fr], 0.0)
        rows = dataclasses.replace(sim._param_rows(b, judge), desired_speed=sim._param_rows(b, e).desired_speed)
        return v_e, gap, approach, rows, valid

    def lane_change_candidates(self, sim, lane, target, alive, autopilot: bool):
        """``DriverVehicle.change_lane_policy``'s candidates: every ``LANE_CHANGE_DELAY`` of its
        timer (reset here) a vehicle keeping its lane tries each side lane of its road section,
        left then right: MOBIL (moving HVs; only the exit's mission vehicle may enter the
        auxiliary lane) or, for the mission vehicle off its goal lane, its route toward the goal.
        Returns (b, i, side, is_route), left candidates of all vehicles before right ones."""
        L = sim.layout
        deciders = alive & ~sim.is_av[None, :]
        if autopilot and sim._mission_av:  # the autopilot mission AV follows its route
            deciders[:, sim.mission_index] |= alive[:, sim.mission_index]
        due = deciders & (lane == target) & (sim.timer[:, : sim.n_vehicles] > LANE_CHANGE_DELAY)
        db, di = np.nonzero(due)
        sim.timer[db, di] = 0.0
        lane_d, x_d = lane[db, di], sim.x[db, di]
        mission = sim.is_mission[di]
        direction = np.where(mission, sim._goal_direction(lane_d), 0)
        route = direction != 0
        mobil = ~route & ~sim.is_av[di] & (np.abs(sim.speed[db, di]) >= 1.0) & bool(L.hv_lane_changes)
        if L.kind.stays_on_goal():  # the exit's mission vehicle stays on the exit lane
            mobil &= ~(mission & (lane_d == L.aux_lane))
        picks, sides, flags = [], [], []
        for side in (-1, 1):
            side_ok = sim._is_side_lane(lane_d, x_d, side)
            ok_route = route & side_ok & (direction == side)
            ok_mobil = mobil & side_ok & ((lane_d + side != L.aux_lane) | sim._may_enter_aux[di])
            k = np.nonzero(ok_route | ok_mobil)[0]
            picks.append(k)
            sides.append(np.full(len(k), side, dtype=np.int64))
            flags.append(ok_route[k])
        k = np.concatenate(picks)
        return db[k], di[k], np.concatenate(sides), np.concatenate(flags)

    def collide(self, sim) -> None:
        """``Road.step`` collisions: every pair (i < j) of present objects; an intersection
        crashes both, a predicted one within dt gives each half the separating translation (all
        of it against an obstacle), applied at the next step (which also marks the crash)."""
        Nt, N, dt = sim.n_total, sim.n_vehicles, sim.sim_dt
        iu, ju = sim._pairs
        dx, dy = sim.x[:, ju] - sim.x[:, iu], sim.y[:, ju] - sim.y[:, iu]
        reach = (sim.diagonal[iu] + sim.diagonal[ju]) / 2.0 + sim.speed[:, iu] * dt
        # A cheap superset first (squared distances), then highway-env's exact pre-check
        # ``norm(p_j - p_i) > reach`` (numpy's norm, bit for bit) on the few candidates.
        cand = (dx * dx + dy * dy <= (np.abs(reach) + 1e-6) ** 2) & sim.present[:, iu] & sim.present[:, ju]
        if not cand.any():
            return
        pb, pk = np.nonzero(cand)
        dxc, dyc = dx[pb, pk], dy[pb, pk]
        keep = ~(np.sqrt(K.dot2(dxc, dyc, dxc, dyc)) > reach[pb, pk])
        if not keep.any():
            return
        pb, pk = pb[keep], pk[keep]
        a, c = iu[pk], ju[pk]
        vxa = sim.speed[pb, a] * np.cos(sim.heading[pb, a])
        vya = sim.speed[pb, a] * np.sin(sim.heading[pb, a])
        vxc = sim.speed[pb, c] * np.cos(sim.heading[pb, c])
        vyc = sim.speed[pb, c] * np.sin(sim.heading[pb, c])
        inter, will, tx, ty = K.rectangles_collide(
            sim.x[pb, a],
            sim.y[pb, a],
            sim.heading[pb, a],
            sim.length[a],
            sim.width[a],
            vxa,
            vya,
            sim.x[pb, c],
            sim.y[pb, c],
            sim.heading[pb, c],
            sim.length[c],
            sim.width[c],
            vxc,
            vyc,
            dt,
        )
        sim.crashed[pb[inter], a[inter]] = True
        sim.crashed[pb[inter], c[inter]] = True
        if will.any():
            pb, a, c, tx, ty = pb[will], a[will], c[will], tx[will], ty[will]
            obstacle = ~sim.is_vehicle[c]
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
            sim.impact_x[rows_b[o], rows_v[o]] = rows_tx[o]
            sim.impact_y[rows_b[o], rows_v[o]] = rows_ty[o]
            sim.impact[rows_b[o], rows_v[o]] = True

    def end_sub_step(self, sim, t) -> None:
        """Each present vehicle's lane (collisions do not read lanes, so they may come first);
        vehicles past the end of their road leave (main: ``x > length``; exit ramp:
        ``x > ramp_end``); then the mission resolves, once: failed at the mission vehicle's crash,
        else success when merge: on a main lane past the merge section / exit: on the off-ramp."""
        L, N = sim.layout, sim.n_vehicles
        x = sim.x[:, :N]
        sim.lane[:, :N] = np.where(sim.present[:, :N], sim._lane_number(x, sim.y[:, :N]), sim.lane[:, :N])
        if x.max() > min(L.length, L.ramp_end):  # nobody near a road's end: nothing to do
            sim.present[:, :N] &= ~(x > L.kind.road_end(x, sim.lane[:, :N] == L.aux_lane, L))
        m = sim.mission_index
        if m < 0:
            return
        running = ~sim.mission_done & ~sim.mission_failed
        if not running.any():
            return
        failed = running & sim.crashed[:, m]
        on_aux = sim.lane[:, m] == L.aux_lane
        reached = L.kind.reached(sim.x[:, m], on_aux, L)
        success = running & ~failed & reached
        sim.mission_failed |= failed
        sim.mission_time = np.where(success, t, sim.mission_time)
        sim.mission_done |= success


class NumbaKernels(NumpyKernels):
    """The compiled forms (``traffic.fast.numba_kernels``): the same arithmetic in the same order."""

    name = "numba"

    def index(self, sim):
        return numba_kernels.sort_by_x(sim.x)

    def neighbours(self, sim, index, b, i, q):
        order, rank = index
        return numba_kernels.neighbours(
            sim.x,
            sim.y,
            sim.present,
            sim.lane_y,
            sim.layout.lane_width / 2.0 + ON_LANE_MARGIN,
            np.asarray(b, dtype=np.int64),
            np.asarray(i, dtype=np.int64),
            np.asarray(q, dtype=np.int64),
            order,
            rank,
        )

    def idm_inputs(self, sim, b, ego, front, judge):
        v_e, gap, approach, rows, valid = numba_kernels.idm_inputs(
            sim.x,
            sim.speed,
            sim.length,
            sim.params,
            np.asarray(b, dtype=np.int64),
            np.asarray(ego, dtype=np.int64),
            np.asarray(front, dtype=np.int64),
            np.asarray(judge, dtype=np.int64),
            sim.n_vehicles,
            LANE_END_MARGIN,
            FIELD["desired_speed"],
        )
        return v_e, gap, approach, DriverParamArrays(*rows), valid

    def lane_change_candidates(self, sim, lane, target, alive, autopilot: bool):
        L = sim.layout
        return numba_kernels.lane_change_candidates(
            lane,
            target,
            sim.x,
            sim.speed,
            sim.timer,
            alive,
            sim.is_av,
            sim.is_mission,
            sim._may_enter_aux,
            bool(autopilot and sim._mission_av),
            LANE_CHANGE_DELAY,
            L.lanes,
            float(L.aux_start),
            float(L.aux_end),
            bool(L.kind.on_ramp),
            bool(L.hv_lane_changes),
        )

    def collide(self, sim) -> None:
        numba_kernels.collide(
            sim.x,
            sim.y,
            np.cos(sim.heading),
            np.sin(sim.heading),
            sim.speed,
            sim.present,
            sim.length,
            sim.width,
            sim.diagonal,
            sim.n_vehicles,
            sim.sim_dt,
            sim.crashed,
            sim.impact,
            sim.impact_x,
            sim.impact_y,
        )

    def end_sub_step(self, sim, t) -> None:
        L = sim.layout
        numba_kernels.after_sub_step(
            sim.x,
            sim.y,
            sim.lane,
            sim.present,
            sim.crashed,
            sim.mission_done,
            sim.mission_failed,
            sim.mission_time,
            t,
            sim.n_vehicles,
            L.lanes,
            float(L.lane_width),
            float(sim.aux_range[0]),
            float(sim.aux_range[1]),
            not L.kind.on_ramp,
            float(L.aux_end),
            float(L.length),
            float(L.ramp_end),
            sim.mission_index,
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
