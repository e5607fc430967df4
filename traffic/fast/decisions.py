"""The decision rules of the fast backend (``Road.act`` of highway-env, vectorised): the AVs'
meta-actions, the HVs' lane-change policy (MOBIL, the mission vehicle's route, the abort rule),
steering and the IDM longitudinal control, for every (slot, vehicle) at once.

``DecisionRules`` is a part of ``FastSimulator``: it reads and writes the arrays of its
``FastState`` (``self.state``; the static road: ``self.road``, ``traffic.fast.state``) and runs the
hot loops through the simulator's kernels (``traffic.fast.paths``), which take those two objects.
"""

from __future__ import annotations

import numpy as np

from .. import drivers
from ..scenarios import LANE_END_CREEP_SPEED, MAIN_ROAD_START, VEHICLE_LENGTH
from ..state import FASTER, LANE_LEFT, LANE_RIGHT, SLOWER
from . import kernels as K
from .state import FIELD


class DecisionRules:
    """Every vehicle's decisions in one sub-step (``_act``) and the AVs' meta-actions."""

    def _meta_actions(self, actions) -> None:
        """``MDPVehicle.act`` of each AV: FASTER/SLOWER move the speed index of the current
        speed by one; LANE_LEFT/RIGHT move the target lane by one within its road section when
        the new lane is reachable (a non-mission AV's move into the auxiliary lane is ignored)."""
        s, road, L = self.state, self.road, self.layout
        av = road.av_index
        spd = s.speed[:, av]
        idx = speed_to_index(spd, self.target_speeds)
        faster, slower = actions == FASTER, actions == SLOWER
        new_idx = np.clip(np.where(faster, idx + 1, idx - 1), 0, len(self.target_speeds) - 1)
        ts = s.target_speed[:, av]
        s.target_speed[:, av] = np.where(faster | slower, self.target_speeds[new_idx], ts)
        x, y = s.x[:, av], s.y[:, av]
        tgt = self._follow_road(s.target[:, av], x)
        step = np.where(actions == LANE_LEFT, -1, np.where(actions == LANE_RIGHT, 1, 0))
        x0, x1, n_sec = self._target_section(tgt, x)
        # Lane ids within the section: the single-lane ramps have id 0, other lanes their number.
        single = n_sec == 1
        cand = np.where(single, tgt, np.clip(tgt + step, 0, n_sec - 1))
        allowed = (cand != L.aux_lane) | single | road.may_enter_aux[av][None, :]
        reachable = (
            (np.abs(y - road.lane_y[cand]) <= 2.0 * L.lane_width)
            & (x - x0 >= 0.0)
            & (x - x0 < x1 - x0 + VEHICLE_LENGTH)
        )
        ok = (step != 0) & allowed & reachable & s.present[:, av]
        s.target[:, av] = np.where(ok, cand, tgt)

    def _target_section(self, target, x):
        """(x0, x1, lanes) of the road section holding each target lane, as highway-env's
        ``follow_road`` advances it (to the next section once ``x > x1 - VEHICLE_LENGTH / 2``)."""
        L = self.layout
        lead = x + VEHICLE_LENGTH / 2.0
        aux = target == L.aux_lane
        # the single-lane ramp: before the merge section (on-ramp) or after the exit section (off-ramp)
        ramp_first, ramp_third = aux & L.kind.on_ramp, aux & (not L.kind.on_ramp)
        first_end, third_x0 = L.aux_start, L.aux_end
        first_x0 = np.where(ramp_first, L.ramp_start, MAIN_ROAD_START)
        first_n = np.where(ramp_first, 1, L.lanes)
        third_x1 = np.where(ramp_third, L.ramp_end, L.length)
        third_n = np.where(ramp_third, 1, L.lanes)
        in_first = lead <= first_end
        in_second = ~in_first & (lead <= L.aux_end)
        x0 = np.where(in_first, first_x0, np.where(in_second, L.aux_start, third_x0))
        x1 = np.where(in_first, first_end, np.where(in_second, L.aux_end, third_x1))
        n = np.where(in_first, first_n, np.where(in_second, L.lanes + 1, third_n))
        return x0, x1, n

    def _follow_road(self, target, x):
        """``ControlledVehicle.follow_road``: the merge lane's continuation past its end is the
        rightmost main lane (the only lane after node c); every other lane keeps its number, but
        under the exit rule ``swerve_at_ramp`` the exiting HV's target becomes the ramp once its
        front passes the ramp's start."""
        L = self.layout
        target = L.kind.follow_road(target, x, L, VEHICLE_LENGTH)
        swerving = self.road.swerve_at_ramp
        if swerving.any():  # exit rule swerve_at_ramp: past the ramp's start, the ramp from any lane
            swerve = swerving[: target.shape[1]][None, :] & (x > L.aux_end - VEHICLE_LENGTH / 2.0)
            return np.where(swerve, L.aux_lane, target)
        return target

    def _act(self, autopilot: bool) -> None:
        """``Road.act``: every vehicle's decisions (lane-change policy, steering, acceleration).

        The candidate lane changes are selected first (they depend on timers and lanes only), so
        that one neighbour query and one batch of IDM evaluations serve every vehicle's current
        lane, the target lanes of changes in progress and every candidate; a change decided now
        uses its candidate's IDM toward the new leader, which is what highway-env computes for
        the target lane after the decision. Then MOBIL (``traffic.drivers.mobil_accepts``, every
        acceleration predicted with the deciding driver's parameters, a missing follower
        contributing 0) or the mission vehicle's route rule, the abort rule, steering and the
        longitudinal control."""
        s, road, kernels = self.state, self.road, self.kernels
        B, N = self.num_envs, self.n_vehicles
        index = kernels.index(s, road)
        lane = s.lane[:, :N]
        alive = s.present[:, :N] & ~s.crashed[:, :N]
        s.target[:, :N] = np.where(alive, self._follow_road(s.target[:, :N], s.x[:, :N]), s.target[:, :N])
        old_target = s.target[:, :N].copy()
        cb, ci = np.nonzero(old_target != lane)
        kb, ki, sides, is_route = kernels.lane_change_candidates(s, road, lane, old_target, alive, autopilot)
        cand = lane[kb, ki] + sides
        BN, nc, m = B * N, len(cb), len(kb)
        front, rear = kernels.neighbours(
            s,
            road,
            index,
            np.concatenate([self._slot_of, cb, kb]),
            np.concatenate([self._vehicle_of, ci, ki]),
            np.concatenate([lane.ravel(), old_target[cb, ci], cand]),
        )
        front_cur, rear_cur = front[:BN].reshape(B, N), rear[:BN].reshape(B, N)
        new_pre, new_fol = front[BN + nc :], rear[BN + nc :]
        old_pre, old_fol = front_cur[kb, ki], rear_cur[kb, ki]
        # One IDM batch: current lanes, target lanes of changes in progress, then for the
        # candidates a'_ego, a_n, a'_n, a_o, a'_o judged with the deciding driver's parameters.
        acc_all = self._idm(
            np.concatenate([self._slot_of, cb] + [kb] * 5),
            np.concatenate([self._vehicle_of, ci, ki, new_fol, new_fol, old_fol, old_fol]),
            np.concatenate([front[: BN + nc], new_pre, new_pre, ki, ki, old_pre]),
            judge=np.concatenate([self._vehicle_of, ci] + [ki] * 5),
        )
        acc_cur = acc_all[:BN].reshape(B, N)
        acc_target = np.full((B, N), np.inf)
        acc_target[cb, ci] = acc_all[BN : BN + nc]
        new_target = old_target.copy()
        if m:
            a = acc_all[BN + nc :]
            a_ego_new, a_n, a_n_new, a_o, a_o_new = a[:m], a[m : 2 * m], a[2 * m : 3 * m], a[3 * m : 4 * m], a[4 * m :]
            accept = np.asarray(
                drivers.mobil_accepts(s.param_rows(kb, ki), acc_cur[kb, ki], a_ego_new, a_n, a_n_new, a_o, a_o_new),
                dtype=bool,
            )
            accept = np.where(is_route, self._route_accepts(kb, ki, a_n_new, a_ego_new), accept)
            # Left candidates come first, so a right acceptance written later overrides (fancy
            # assignment keeps the last write of a repeated index).
            new_target[kb[accept], ki[accept]] = cand[accept]
            acc_target[kb[accept], ki[accept]] = a_ego_new[accept]  # the IDM toward the new leader
        changing = alive & ~road.is_av[None, :] & (lane != old_target)
        if changing.any():
            self._abort(changing, lane, old_target, new_target)
        s.target[:, :N] = new_target
        s.steering[...] = K.steering_control(s.y[:, :N], s.heading[:, :N], s.speed[:, :N], road.lane_y[new_target])
        # Longitudinal: IDM toward the current lane's leader, and the target lane's while changing.
        acc = self._longitudinal(lane, new_target, front_cur, acc_cur, acc_target)
        if self.n_avs and not autopilot:
            av = road.av_index
            acc[:, av] = K.speed_control(s.speed[:, av], s.target_speed[:, av])
        s.acceleration[...] = acc

    def _route_accepts(self, b, i, a_n_new, a_ego_new):
        """The mission vehicle's route rule: ``a'_n > -b_follower`` and ``a'_ego > -b_safe``, with
        ``b_follower = max(b_safe, urgent_merge_braking)`` near the merge lane's end (urgent merge)."""
        b_safe = self.state.params[FIELD["safe_braking"], b, i]
        b_follower = b_safe
        if self.layout.kind.on_ramp and self.urgent_distance > 0:  # near the on-ramp's end
            urgent = self.layout.aux_end - self.state.x[b, i] < self.urgent_distance
            b_follower = np.where(urgent, np.maximum(b_safe, self.urgent_braking), b_safe)
        return (a_n_new > -b_follower) & (a_ego_new > -b_safe)

    def _abort(self, changing, lane, old_target, new_target) -> None:
        """Abort a change in progress when another vehicle changing into the same lane is ahead
        within ``0 < d < d* + length`` (highway-env's rule). highway-env decides vehicle after
        vehicle, so vehicle i sees the decisions of the vehicles before it in the list: iterate
        to the fixed point of that (acyclic) dependence."""
        s, N = self.state, self.n_vehicles
        cols = self.road.columns[None, :N]
        cb, ci = np.nonzero(changing)
        tgt = old_target[cb, ci]
        before = cols < ci[:, None]
        d = s.x[cb, :N] - s.x[cb, ci][:, None]
        v_i = s.speed[cb, ci][:, None]
        p = s.param_rows(cb[:, None], ci[:, None])
        d_star = drivers.desired_gap(p, v_i, v_i - s.speed[cb, :N]) + VEHICLE_LENGTH
        close = (d > 0) & (d < d_star) & s.present[cb, :N] & (cols != ci[:, None])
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

    def _longitudinal(self, lane, target, front_cur, acc_cur, acc_target):
        """IDM toward the current lane's leader and, while changing lane, the smaller of that and
        the target lane's; clipped to ``+-acc_max``. Deadlock fix (``LANE_END_CREEP_SPEED``): the
        mission vehicle leaving the ending lane below the creep speed ignores the lane end."""
        changing = target != lane
        acc = np.where(changing, np.minimum(acc_cur, acc_target), acc_cur)
        m, acc_max = self.road.mission_index, self.state.acc_max
        if m < 0:
            return K._clip(acc, -acc_max, acc_max)
        creep = changing[:, m] & (front_cur[:, m] >= self.n_vehicles) & (self.state.speed[:, m] < LANE_END_CREEP_SPEED)
        if creep.any():
            acc[:, m] = np.where(creep, acc_target[:, m], acc[:, m])
        return K._clip(acc, -acc_max, acc_max)

    def _idm(self, b, ego, front, judge=None):
        """IDM acceleration of ``ego`` toward ``front`` (-1: free road) with the parameters of
        ``judge`` (default: the ego's own; the desired speed is always the ego's, as highway-env's
        ``IDMVehicle.acceleration``), as ``traffic.highway.vehicles.idm_of``: bumper-to-bumper gap
        (centre distance minus half of each length), approach rate = speed difference. No ego
        (-1) gives 0."""
        ego = np.asarray(ego, dtype=np.int64)
        judge = np.maximum(ego, 0) if judge is None else np.asarray(judge, dtype=np.int64)
        v_e, gap, approach, rows, valid = self.kernels.idm_inputs(self.state, self.road, b, ego, front, judge)
        acc = drivers.idm_acceleration(rows, v_e, gap, approach)
        return np.where(valid, acc, 0.0)


def speed_to_index(speed, ts):
    """``MDPVehicle.speed_to_index``: the index of the allowed target speed (``ts``, evenly spaced)
    closest to ``speed`` (numpy rounding)."""
    x = (np.asarray(speed, dtype=float) - ts[0]) / (ts[-1] - ts[0])
    return np.clip(np.round(x * (ts.size - 1)), 0, ts.size - 1).astype(np.int64)
