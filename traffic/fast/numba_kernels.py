"""Compiled (numba) forms of the two fast-backend kernels that profiling showed to dominate a
sub-step: neighbour search and collisions. Each computes exactly what its numpy counterpart in
``traffic.fast.paths`` / ``traffic.fast.kernels`` computes (same arithmetic, same order, no fused
operations), so both paths give the same bits; the numpy path stays the reference and is used
when numba is not installed (``AVAILABLE``).

The driver equations are not here: IDM and MOBIL stay in ``traffic.drivers``, called on arrays.
"""

from __future__ import annotations

import numpy as np

from . import kernels

try:  # numba is an optional extra ("socialdrive[fast]")
    import numba

    AVAILABLE = True
except ImportError:  # pragma: no cover - exercised only without numba
    numba = None
    AVAILABLE = False


def _njit(fn):
    return numba.njit(cache=True, nogil=True)(fn) if AVAILABLE else fn


@_njit
def sort_by_x(x):
    """(order, rank) of each slot's objects sorted by x (stable: ties by column), by insertion
    sort (rows are short and nearly sorted from one sub-step to the next)."""
    nb, nt = x.shape
    order = np.empty((nb, nt), dtype=np.int64)
    rank = np.empty((nb, nt), dtype=np.int64)
    for b in range(nb):
        for j in range(nt):
            order[b, j] = j
        for j in range(1, nt):
            c = order[b, j]
            xc = x[b, c]
            p = j - 1
            while p >= 0 and x[b, order[b, p]] > xc:
                order[b, p + 1] = order[b, p]
                p -= 1
            order[b, p + 1] = c
        for j in range(nt):
            rank[b, order[b, j]] = j
    return order, rank


@_njit
def _on_lane(present, y, b, j, yl, half):
    """Whether object ``j`` of slot ``b`` is present within ``half`` of the lane centre ``yl``."""
    return present[b, j] and abs(y[b, j] - yl) <= half


@_njit
def _last_tied_member(x, y, present, order, b, p, v, yl, half):
    """Walk down slot ``b``'s x order from position ``p`` while x == ``v``: (the last lane member
    met, the lowest column of the tie, or -1; the first position below the tie)."""
    found = -1
    while p >= 0 and x[b, order[b, p]] == v:
        j = order[b, p]
        if _on_lane(present, y, b, j, yl, half):
            found = j
        p -= 1
    return found, p


@_njit
def neighbours(x, y, present, lane_y, half, b, i, q, order, rank):
    """Leader (nearest with x >= x_i) and follower (nearest with x < x_i) of vehicle ``i`` of slot
    ``b`` among the present objects within ``half`` of lane ``q``'s centre line; -1 for none.
    Ties go to the lower column, as numpy's argmin / argmax in the numpy path. Walks outward from
    the vehicle's place in the x order (``sort_by_x``), so a query costs a few steps."""
    m = b.shape[0]
    nt = x.shape[1]
    front = np.full(m, -1, dtype=np.int64)
    rear = np.full(m, -1, dtype=np.int64)
    for k in range(m):
        bk, ik = b[k], i[k]
        yl = lane_y[q[k]]
        r = rank[bk, ik]
        # Members at the same x placed before i (lower columns) are leaders at distance 0.
        front[k], below = _last_tied_member(x, y, present, order, bk, r - 1, x[bk, ik], yl, half)
        if front[k] < 0:
            for p in range(r + 1, nt):
                j = order[bk, p]
                if _on_lane(present, y, bk, j, yl, half):
                    front[k] = j
                    break
        p = below
        while p >= 0:
            j = order[bk, p]
            if _on_lane(present, y, bk, j, yl, half):
                rear[k] = j
                # Equal x further down have lower columns: take the lowest.
                tied, _ = _last_tied_member(x, y, present, order, bk, p - 1, x[bk, j], yl, half)
                if tied >= 0:
                    rear[k] = tied
                break
            p -= 1
    return front, rear


# The same error-free transformation as kernels.fma (a single rounding of a * b + c),
# compiled for scalars.
_fma = _njit(kernels.fma)


@_njit
def _dot2(x0, x1, y0, y1):
    return _fma(x1, y1, x0 * y0)


@_njit
def _corners(x, y, c, s, hl, hw, out_x, out_y):
    px = (-hl, -hl, hl, hl)
    py = (-hw, hw, hw, -hw)
    for k in range(4):
        out_x[k] = c * px[k] + (-s) * py[k] + x
        out_y[k] = s * px[k] + c * py[k] + y


@_njit
def _interval_distance(min_a, max_a, min_b, max_b):
    return min_b - max_a if min_a < min_b else min_a - max_b


@_njit
def _sat(xa, ya, ca, sa, la, wa, dxa, dya, xb, yb, cb, sb, lb, wb, dxb, dyb, ax, ay, bx, by):
    """``utils.are_polygons_intersecting`` of two rectangles: (intersecting, will, tx, ty)."""
    _corners(xa, ya, ca, sa, la / 2.0, wa / 2.0, ax, ay)
    _corners(xb, yb, cb, sb, lb / 2.0, wb / 2.0, bx, by)
    intersecting = True
    will = True
    best = np.inf
    tx = 0.0
    ty = 0.0
    dvx = dxa - dxb
    dvy = dya - dyb
    cdx = (((ax[0] + ax[1]) + ax[2]) + ax[3]) / 4.0 - (((bx[0] + bx[1]) + bx[2]) + bx[3]) / 4.0
    cdy = (((ay[0] + ay[1]) + ay[2]) + ay[3]) / 4.0 - (((by[0] + by[1]) + by[2]) + by[3]) / 4.0
    for poly in range(2):
        for k in range(4):
            k2 = (k + 1) % 4
            if poly == 0:
                nx = -ay[k2] + ay[k]
                ny = ax[k2] - ax[k]
            else:
                nx = -by[k2] + by[k]
                ny = bx[k2] - bx[k]
            norm = np.sqrt(_dot2(nx, ny, nx, ny))
            nx = nx / norm
            ny = ny / norm
            min_a = np.inf
            max_a = -np.inf
            min_b = np.inf
            max_b = -np.inf
            for c in range(4):
                pa = _dot2(ax[c], ay[c], nx, ny)
                pb = _dot2(bx[c], by[c], nx, ny)
                min_a = min(min_a, pa)
                max_a = max(max_a, pa)
                min_b = min(min_b, pb)
                max_b = max(max_b, pb)
            if _interval_distance(min_a, max_a, min_b, max_b) > 0:
                intersecting = False
            vp = _dot2(nx, ny, dvx, dvy)
            if vp < 0:
                min_a += vp
            else:
                max_a += vp
            dist = _interval_distance(min_a, max_a, min_b, max_b)
            if dist > 0:
                will = False
            if abs(dist) < best:
                best = abs(dist)
                sign = 1.0 if _dot2(cdx, cdy, nx, ny) > 0 else -1.0
                tx = sign * nx
                ty = sign * ny
    return intersecting, will, best * tx, best * ty


@_njit
def _close_pairs(b, x, y, speed, present, diagonal, n_vehicles, dt, first, second):
    """The pairs of present objects of slot ``b`` that may touch within the step (highway-env's
    pre-check ``norm(p_j - p_i) > reach`` fails), in ``ScenarioRoad.step``'s order: vehicle pairs
    (i < j) row by row, then each object against the vehicles in order. Written into ``first`` /
    ``second``; returns their number."""
    # The two loops spell the test out: it runs for every pair of every sub-step, and a shared
    # helper called per pair made a whole scripted run about 2.3x slower (the hot path of the backend).
    nt = x.shape[1]
    m = 0
    for i in range(n_vehicles):
        if not present[b, i]:
            continue
        for j in range(i + 1, n_vehicles):
            if not present[b, j]:
                continue
            dx = x[b, j] - x[b, i]
            dy = y[b, j] - y[b, i]
            # Cheap rejection first (a superset of the exact test below).
            r = (diagonal[i] + diagonal[j]) / 2.0 + speed[b, i] * dt
            if dx * dx + dy * dy > (abs(r) + 1e-6) ** 2:
                continue
            if np.sqrt(_dot2(dx, dy, dx, dy)) > r:
                continue
            first[m] = i
            second[m] = j
            m += 1
    for j in range(n_vehicles, nt):
        if not present[b, j]:
            continue
        for i in range(n_vehicles):
            if not present[b, i]:
                continue
            dx = x[b, j] - x[b, i]
            dy = y[b, j] - y[b, i]
            if np.sqrt(_dot2(dx, dy, dx, dy)) > (diagonal[i] + diagonal[j]) / 2.0 + speed[b, i] * dt:
                continue
            first[m] = i
            second[m] = j
            m += 1
    return m


@_njit
def collide(
    x, y, cos_h, sin_h, speed, present, length, width, diagonal, n_vehicles, dt, crashed, impact, impact_x, impact_y
):
    """``ScenarioRoad.step``'s collision pass, in place: vehicle pairs (i < j) row by row, then
    each object against the vehicles in order; an intersection crashes both, a predicted one
    writes the impact (the last write wins, as in the sequential loop). The pairs of a slot are
    found first (``_close_pairs`` reads no array that ``_pair`` writes), then tested in order."""
    nb, nt = x.shape
    ax = np.empty(4)
    ay = np.empty(4)
    bx = np.empty(4)
    by = np.empty(4)
    first = np.empty(n_vehicles * nt, dtype=np.int64)
    second = np.empty(n_vehicles * nt, dtype=np.int64)
    for b in range(nb):
        m = _close_pairs(b, x, y, speed, present, diagonal, n_vehicles, dt, first, second)
        for k in range(m):
            i, j = first[k], second[k]
            obstacle = j >= n_vehicles  # an object against a vehicle: the vehicle takes the whole impact
            _pair(
                b,
                i,
                j,
                x,
                y,
                cos_h,
                sin_h,
                speed,
                length,
                width,
                dt,
                crashed,
                impact,
                impact_x,
                impact_y,
                ax,
                ay,
                bx,
                by,
                obstacle,
            )


@_njit
def _separated(xa, ya, ca, sa, la, wa, dxa, dya, xb, yb, cb, sb, lb, wb, dxb, dyb):
    """True when plain arithmetic shows, with a margin far above rounding, that the rectangles
    neither intersect nor will within the step (``kernels._sat_centres``): the exact test
    would say the same, so it can be skipped."""
    hla, hwa, hlb, hwb = 0.5 * la, 0.5 * wa, 0.5 * lb, 0.5 * wb
    px, py = xa - xb, ya - yb
    dvx, dvy = dxa - dxb, dya - dyb
    inter = True
    will = True
    margin = np.inf
    for k in range(4):
        if k == 0:
            nx, ny = ca, sa
        elif k == 1:
            nx, ny = -sa, ca
        elif k == 2:
            nx, ny = cb, sb
        else:
            nx, ny = -sb, cb
        ra = hla * abs(ca * nx + sa * ny) + hwa * abs(ca * ny - sa * nx)
        rb = hlb * abs(cb * nx + sb * ny) + hwb * abs(cb * ny - sb * nx)
        pa = px * nx + py * ny
        gap = abs(pa) - ra - rb
        if gap > 0:
            inter = False
        vp = dvx * nx + dvy * ny
        min_a = pa - ra + min(vp, 0.0)
        max_a = pa + ra + max(vp, 0.0)
        dist = -rb - max_a if min_a < -rb else min_a - rb
        if dist > 0:
            will = False
        margin = min(margin, min(abs(gap), abs(dist)))
    return not inter and not will and margin >= 1e-9


@_njit
def _box(b, i, x, y, cos_h, sin_h, speed, length, width, dt):
    """Object ``i`` of slot ``b`` as ``_separated`` and ``_sat`` take each rectangle: centre,
    heading (cos, sin), length, width and displacement over the step [m]."""
    return (
        x[b, i],
        y[b, i],
        cos_h[b, i],
        sin_h[b, i],
        length[i],
        width[i],
        speed[b, i] * cos_h[b, i] * dt,
        speed[b, i] * sin_h[b, i] * dt,
    )


@_njit
def _pair(
    b, i, j, x, y, cos_h, sin_h, speed, length, width, dt, crashed, impact, impact_x, impact_y, ax, ay, bx, by, obstacle
):
    """Objects ``i`` and ``j`` of slot ``b``: the exact separating-axis test unless plain
    arithmetic already separates them (``_separated``); an intersection crashes both, a predicted
    one writes the impact (all of it to ``i`` against an ``obstacle``, else half each)."""
    pair = _box(b, i, x, y, cos_h, sin_h, speed, length, width, dt) + _box(
        b, j, x, y, cos_h, sin_h, speed, length, width, dt
    )
    if _separated(*pair):
        return
    inter, will, tx, ty = _sat(*(pair + (ax, ay, bx, by)))
    if will:
        if obstacle:
            impact[b, i] = True
            impact_x[b, i] = tx
            impact_y[b, i] = ty
        else:
            impact[b, i] = True
            impact_x[b, i] = tx / 2.0
            impact_y[b, i] = ty / 2.0
            impact[b, j] = True
            impact_x[b, j] = -tx / 2.0
            impact_y[b, j] = -ty / 2.0
    if inter:
        crashed[b, i] = True
        crashed[b, j] = True


@_njit
def idm_inputs(x, speed, length, params, b, ego, front, judge, n_vehicles, lane_end_margin, own_field):
    """The arguments of ``traffic.drivers.idm_acceleration`` for (ego, leader) pairs, as
    ``paths.NumpyKernels.idm_inputs`` builds them: ego speed, bumper-to-bumper gap (inf without a leader),
    approach rate, the parameters of object ``judge`` (fields x pairs), and whether there is an
    ego; field ``own_field`` (the desired speed) is always the ego's. A leader that is an obstacle (column >= ``n_vehicles``) is seen ``lane_end_margin`` closer."""
    m = b.shape[0]
    nf, _, nt = params.shape
    v_e = np.empty(m)
    gap = np.empty(m)
    approach = np.empty(m)
    rows = np.empty((nf, m))
    valid = np.empty(m, dtype=np.bool_)
    for k in range(m):
        bk = b[k]
        e = ego[k]
        valid[k] = e >= 0
        if e < 0:
            e = 0
        f = front[k]
        v_e[k] = speed[bk, e]
        if f >= 0:
            gap[k] = x[bk, f] - x[bk, e] - 0.5 * (length[e] + length[f])
            if f >= n_vehicles:
                gap[k] = gap[k] - lane_end_margin
            approach[k] = speed[bk, e] - speed[bk, f]
        else:
            gap[k] = np.inf
            approach[k] = 0.0
        jk = judge[k]
        for p in range(nf):
            rows[p, k] = params[p, bk, jk]
        rows[own_field, k] = params[own_field, bk, e]  # the ego's own desired speed
    return v_e, gap, approach, rows, valid


@_njit
def lane_change_candidates(
    lane,
    target,
    x,
    speed,
    timer,
    alive,
    is_av,
    is_mission,
    may_enter_aux,
    mission_av_decides,
    delay,
    lanes,
    aux_start,
    aux_end,
    on_ramp,
    mobil_enabled,
):
    """The candidate lane changes of this sub-step, as ``paths.NumpyKernels.lane_change_candidates``
    selects them: vehicles keeping their lane whose timer passed ``delay`` (their timer is reset
    here, in place), each side lane left then right that is a side lane of their road section,
    by MOBIL (moving HVs; only the exit's mission vehicle may enter the auxiliary lane) or, for
    the mission vehicle off its goal lane, by its route rule (toward the goal only).
    Returns (b, i, side, is_route), left candidates of all vehicles before right ones."""
    nb, n = lane.shape
    cap = 2 * nb * n
    cb = np.empty(cap, dtype=np.int64)
    ci = np.empty(cap, dtype=np.int64)
    cs = np.empty(cap, dtype=np.int64)
    cr = np.empty(cap, dtype=np.bool_)
    db = np.empty(nb * n, dtype=np.int64)
    di = np.empty(nb * n, dtype=np.int64)
    nd = 0
    for b in range(nb):
        for i in range(n):
            if not alive[b, i] or lane[b, i] != target[b, i] or not timer[b, i] > delay:
                continue
            if is_av[i] and not (mission_av_decides and is_mission[i]):
                continue
            timer[b, i] = 0.0
            db[nd] = b
            di[nd] = i
            nd += 1
    m = 0
    for side in (-1, 1):
        for k in range(nd):
            b, i = db[k], di[k]
            ln = lane[b, i]
            xv = x[b, i]
            direction = 0
            if is_mission[i]:
                if on_ramp:
                    direction = -1 if ln == lanes else 0
                else:
                    direction = 1 if ln < lanes else 0
            cand = ln + side
            # Side lane of the road section the vehicle is in (DecisionRules._is_side_lane).
            if ln < lanes:
                in_bc = xv >= aux_start and xv <= aux_end
                side_ok = cand >= 0 and (cand < lanes or (cand == lanes and in_bc))
            else:
                aux_in_bc = xv >= aux_start if on_ramp else xv <= aux_end
                side_ok = aux_in_bc and side == -1
            if not side_ok:
                continue
            if direction != 0:
                if direction == side:
                    cb[m], ci[m], cs[m], cr[m] = b, i, side, True
                    m += 1
                continue
            if is_av[i] or not mobil_enabled or not abs(speed[b, i]) >= 1.0:
                continue
            if not on_ramp and is_mission[i] and ln == lanes:
                continue  # the exit's mission vehicle stays on the exit lane
            if cand == lanes and not may_enter_aux[i]:
                continue
            cb[m], ci[m], cs[m], cr[m] = b, i, side, False
            m += 1
    return cb[:m], ci[:m], cs[:m], cr[:m]


@_njit
def after_sub_step(
    x,
    y,
    lane,
    present,
    crashed,
    mission_done,
    mission_failed,
    mission_time,
    t,
    n_vehicles,
    lanes,
    lane_width,
    aux_lo,
    aux_hi,
    off_ramp,
    aux_end,
    length,
    ramp_end,
    mission,
):
    """End of a sub-step, as ``paths.NumpyKernels.end_sub_step`` does it:
    each present vehicle's lane number (nearest centre, the auxiliary lane only within 5 m of its
    extent), then vehicles past the end of their road leave, then the mission resolves once."""
    nb = x.shape[0]
    for b in range(nb):
        for i in range(n_vehicles):
            if not present[b, i]:
                continue
            n = round(y[b, i] / lane_width)
            n = min(max(n, 0), lanes)
            if n == lanes and not (x[b, i] >= aux_lo - 5.0 and x[b, i] <= aux_hi + 5.0):
                n = lanes - 1
            lane[b, i] = n
        for i in range(n_vehicles):
            past_exit = off_ramp and lane[b, i] == lanes and x[b, i] > aux_end
            if x[b, i] > (ramp_end if past_exit else length):
                present[b, i] = False
        if mission < 0 or mission_done[b] or mission_failed[b]:
            continue
        if crashed[b, mission]:
            mission_failed[b] = True
            continue
        on_aux = lane[b, mission] == lanes
        if x[b, mission] > aux_end and (on_aux if off_ramp else not on_aux):
            mission_done[b] = True
            mission_time[b] = t[b]
