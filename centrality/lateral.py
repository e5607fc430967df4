"""Lateral style from the traffic graph: lane changes, the gaps they accept, the braking they
impose, and closeness on a lane-aware distance.

The paper's SLE_l (|d C_C / dt| on Euclidean closeness) is meant to see "overtaking and sudden
lane changes", but a lateral move of one lane is about 4 m of Euclidean distance, which hardly
changes the closeness of a vehicle among neighbours tens of metres away (DESIGN.md, "Measured so
far"). The estimates here stay within the same graph-centrality family and work on plain arrays:

- :func:`lane_changes` -- the signed lane change of each vehicle at each frame, ``(T, N)``;
- :func:`lane_change_rate` -- lane changes per minute of presence, ``(N,)``;
- :func:`cut_ins` -- one record per lane change: side, the gap accepted to the new follower
  (metres and seconds) and to the new leader, and the braking it imposed on the new follower;
- :func:`cut_in_degree` -- a degree centrality of lateral moves: the running count of vehicles a
  vehicle's own lane changes put close behind it (time gap below a radius), split by side;
- :func:`lane_closeness_centrality` -- closeness on the lane-aware distance
  ``sqrt(dx^2 + (lane_cost * d_lane)^2)``, one lane counted as ``lane_cost`` metres;
- :func:`lateral_estimates` -- per vehicle: the rates of all of these and the mean SLE of the
  lane-aware closeness, a DataFrame.

Conventions: ``positions (T, N, 2)`` [m] (NaN row: absent), ``speeds (T, N)`` [m/s], ``lanes (T, N)``
lane index (any numbers; compared for equality; ignored where the vehicle is absent; highway-env
numbers lane 0 leftmost, so a *left* change lowers the index and a *right* change raises it),
``dt`` [s]. Longitudinal order is by ``x`` (positions[..., 0]), the road's direction of travel.
"""

from __future__ import annotations

import numpy as np

from ._checks import as_dt, as_lanes, as_positions, as_speeds
from .closeness import closeness_centrality
from .graph import present_mask
from .sle import sle

#: Sides of a lane change: ``-1`` lowers the lane index (left in highway-env), ``+1`` raises it.
SIDES = {"left": -1, "right": 1}
#: columns of :func:`lateral_estimates`, in order
LATERAL_COLUMNS = (
    "lane_changes_per_min",
    "left_per_min",
    "right_per_min",
    "tight_cut_ins_per_min",
    "imposed_braking_per_min",
    "tight_cut_ins_per_change",
    "imposed_braking_per_change",
    "sle_lane_mean",
    "minutes",
)


def _as_number(name: str, value, unit: str, positive: bool = True) -> float:
    """``value`` as a float: finite and > 0 (``positive``) or >= 0, else a ``ValueError`` naming it."""
    ok = (
        not isinstance(value, bool)
        and isinstance(value, (int, float, np.integer, np.floating))
        and np.isfinite(value)
        and (value > 0 if positive else value >= 0)
    )
    if not ok:
        raise ValueError(f"{name} must be a finite number {'>' if positive else '>='} 0 ({unit}); got {value!r}")
    return float(value)


def _as_side(side):
    if side is None:
        return None
    if side not in SIDES:
        raise ValueError(f"side must be one of {', '.join(SIDES)} or None (both); got {side!r}")
    return SIDES[side]


def lane_changes(lanes, positions) -> np.ndarray:
    """Signed lane change of each vehicle at each frame.

    ``L[t, k] = lane[t, k] - lane[t - 1, k]`` where the vehicle is present at both frames, else 0;
    ``L[0, k] = 0``. Negative: toward a lower lane index (left in highway-env's numbering),
    positive: toward a higher one (right). Units: lanes.

    Example
    -------
    >>> import numpy as np
    >>> p = np.zeros((4, 1, 2)); lane = np.array([[1], [1], [0], [1]])
    >>> lane_changes(lane, p)[:, 0]
    array([ 0.,  0., -1.,  1.])
    """
    pos = as_positions(positions)
    present = present_mask(pos)
    lane = as_lanes(lanes, pos.shape[:2], present)
    out = np.zeros(lane.shape)
    both = present[1:] & present[:-1]
    out[1:] = np.where(both, lane[1:] - lane[:-1], 0.0)
    return out


def lane_change_rate(lanes, positions, dt, side=None) -> np.ndarray:
    """Lane changes per minute of presence of each vehicle.

    ``rate_k = 60 * #{t : L[t, k] != 0 (on ``side``)} / (dt * #{t >= 1 : present at t and t - 1})``
    with L from :func:`lane_changes`; a change of two lanes in one frame counts once. ``side``:
    None (both), ``"left"`` or ``"right"``. Units: changes per minute; NaN for a vehicle never
    present at two consecutive frames.

    Example
    -------
    Two changes in 4 frames of 0.5 s (2 s of presence between frames = 1/30 min):

    >>> import numpy as np
    >>> p = np.zeros((5, 1, 2)); lane = np.array([[1], [1], [0], [0], [1]])
    >>> lane_change_rate(lane, p, dt=0.5)
    array([60.])
    >>> lane_change_rate(lane, p, dt=0.5, side="left")
    array([30.])
    """
    dt = as_dt(dt)
    sign = _as_side(side)
    change = lane_changes(lanes, positions)
    present = present_mask(as_positions(positions))
    hit = change != 0 if sign is None else np.sign(change) == sign
    minutes = (present[1:] & present[:-1]).sum(axis=0) * dt / 60.0
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(minutes > 0, hit.sum(axis=0) / minutes, np.nan)


def _acceleration(speeds: np.ndarray, present: np.ndarray, dt: float) -> np.ndarray:
    """(T, N) dv/dt [m/s^2] by central differences (one-sided at the ends of a run), NaN absent."""
    v = np.where(present, speeds, np.nan)
    prev = np.full_like(v, np.nan)
    nxt = np.full_like(v, np.nan)
    prev[1:], nxt[:-1] = v[:-1], v[1:]
    with np.errstate(invalid="ignore"):
        out = np.where(
            np.isfinite(prev) & np.isfinite(nxt),
            (nxt - prev) / (2 * dt),
            np.where(np.isfinite(nxt), (nxt - v) / dt, (v - prev) / dt),
        )
    out[~present] = np.nan
    return out


def _tracks(positions, speeds, lanes):
    """``(pos, present, v, lane)``: the checked (T, N, 2) positions, their presence mask, (T, N)
    speeds and lanes, as every cut-in measure reads them."""
    pos = as_positions(positions)
    present = present_mask(pos)
    return pos, present, as_speeds(speeds, pos.shape[:2], present), as_lanes(lanes, pos.shape[:2], present)


def example_cut_in():
    """``(positions, speeds, lanes)`` of the examples below: vehicle 0 (lane 1, x = 30 m, 25 m/s)
    moves to lane 0 at frame 1, 15 m ahead of vehicle 1 (20 m/s), which then brakes at 2 m/s^2
    (4 frames, 1 s apart)."""
    x = np.array([[30.0, 15.0], [55.0, 35.0], [80.0, 54.0], [105.0, 71.0]])
    v = np.array([[25.0, 20.0], [25.0, 20.0], [25.0, 18.0], [25.0, 16.0]])
    lane = np.array([[1, 0], [0, 0], [0, 0], [0, 0]])
    return np.stack([x, np.zeros_like(x)], axis=-1), v, lane


def cut_ins(positions, speeds, lanes, dt, length=5.0, horizon=2.0):
    """One record per lane change: where it went, the gaps it accepted and the braking it imposed.

    A lane change of vehicle k is a frame t with ``L[t, k] != 0`` (:func:`lane_changes`). In its
    new lane ``lane[t, k]`` at frame t, the *new follower* f is the nearest present vehicle with
    ``x_f <= x_k`` (ties: the lowest index), the *new leader* the nearest with ``x > x_k``.
    Fields of each record:

    - ``frame``, ``vehicle``, ``side`` (-1 left / +1 right: the sign of the change);
    - ``rear_gap`` [m]: bumper-to-bumper gap ``x_k - x_f - length`` to the new follower (inf when
      there is none), ``rear_time_gap`` [s] = ``rear_gap / v_f`` (inf when v_f = 0 or no follower);
    - ``front_gap`` [m]: ``x_leader - x_k - length`` (inf when none);
    - ``follower``: f's index (-1 when none);
    - ``imposed_braking`` [m/s^2]: ``max(0, -min a_f(tau))`` over frames ``t <= tau <= t + horizon``
      of the follower's acceleration ``a_f = dv_f/dt`` (central differences of ``speeds``); 0
      without a follower. It is what MOBIL's safety criterion ``a'_n > -b_safe`` bounds.

    Returns
    -------
    dict of equal-length 1-D arrays, one entry per change in (frame, vehicle) order.

    Example
    -------
    Vehicle 0 (lane 1, x = 30 m, 25 m/s) moves to lane 0 at frame 1, 15 m ahead of vehicle 1
    (20 m/s), which then brakes at 2 m/s^2 (:func:`example_cut_in`):

    >>> p, v, lane = example_cut_in()
    >>> ev = cut_ins(p, v, lane, dt=1.0, horizon=2.0)
    >>> ev["rear_gap"].tolist(), ev["rear_time_gap"].tolist(), ev["imposed_braking"].tolist()
    ([15.0], [0.75], [2.0])
    """
    pos, present, v, lane = _tracks(positions, speeds, lanes)
    dt = as_dt(dt)
    length = _as_number("length", length, "metres", positive=False)
    horizon = _as_number("horizon", horizon, "seconds", positive=False)
    change = lane_changes(lane, pos)
    t_idx, k_idx = np.nonzero(change)
    n_events = t_idx.size
    out = {
        "frame": t_idx.astype(np.int64),
        "vehicle": k_idx.astype(np.int64),
        "side": np.sign(change[t_idx, k_idx]).astype(np.int64),
        "rear_gap": np.full(n_events, np.inf),
        "rear_time_gap": np.full(n_events, np.inf),
        "front_gap": np.full(n_events, np.inf),
        "follower": np.full(n_events, -1, dtype=np.int64),
        "imposed_braking": np.zeros(n_events),
    }
    if not n_events:
        return out
    accel = _acceleration(v, present, dt)
    steps = int(np.floor(horizon / dt + 1e-9))
    x = pos[..., 0]
    for e, (t, k) in enumerate(zip(t_idx, k_idx)):
        same = present[t] & (lane[t] == lane[t, k])
        same[k] = False
        dx = x[t] - x[t, k]  # > 0 ahead
        behind = same & (dx <= 0)
        ahead = same & (dx > 0)
        if ahead.any():
            out["front_gap"][e] = float(np.min(dx[ahead]) - length)
        if behind.any():
            f = int(np.flatnonzero(behind)[np.argmax(dx[behind])])
            gap = float(-dx[f] - length)
            out["follower"][e] = f
            out["rear_gap"][e] = gap
            out["rear_time_gap"][e] = gap / v[t, f] if v[t, f] > 0 else np.inf
            window = accel[t : t + steps + 1, f]
            window = window[np.isfinite(window)]
            if window.size:
                out["imposed_braking"][e] = float(max(0.0, -window.min()))
    return out


def cut_in_degree(positions, speeds, lanes, max_time_gap, side=None, length=5.0) -> np.ndarray:
    """Degree centrality of lateral moves: vehicles a vehicle's own lane changes put close behind it.

    At each lane change of k (frame t, :func:`lane_changes`), the new neighbours behind it are the
    present vehicles m of its new lane with ``x_m <= x_k`` and time gap
    ``(x_k - x_m - length) / v_m < max_time_gap`` (the "radius" of this graph is a time gap: the
    gap accepted, in seconds of the follower's travel). Then::

        C_LD^k[t] = C_LD^k[t - 1] + |{m : m behind k within max_time_gap after k's change at t}|

    counted only for changes on ``side`` (None: both; ``"left"``, ``"right"``). A vehicle with
    ``v_m = 0`` is never within the radius (infinite time gap). Its SLE ``|d C_LD / dt|``
    (``centrality.sle``) is the rate of such tight cut-ins. Units: vehicles (a count); NaN where
    the vehicle is absent.

    Example
    -------
    Vehicle 0 moves in front of vehicle 1 (gap 15 m at 20 m/s: 0.75 s) and of vehicle 2 (55 m
    back at 20 m/s: 2.75 s):

    >>> import numpy as np
    >>> x = np.array([[30.0, 10.0, -30.0], [55.0, 35.0, -5.0]])
    >>> p = np.stack([x, np.zeros_like(x)], axis=-1)
    >>> v = np.array([[25.0, 20.0, 20.0], [25.0, 20.0, 20.0]])
    >>> lane = np.array([[1, 0, 0], [0, 0, 0]])
    >>> cut_in_degree(p, v, lane, max_time_gap=1.0)[:, 0].tolist()
    [0.0, 1.0]
    >>> cut_in_degree(p, v, lane, max_time_gap=3.0)[:, 0].tolist()
    [0.0, 2.0]
    >>> cut_in_degree(p, v, lane, max_time_gap=3.0, side="right")[:, 0].tolist()
    [0.0, 0.0]
    """
    pos, present, v, lane = _tracks(positions, speeds, lanes)
    tau = _as_number("max_time_gap", max_time_gap, "seconds")
    sign = _as_side(side)
    length = _as_number("length", length, "metres", positive=False)
    change = lane_changes(lane, pos)
    counts = np.zeros(lane.shape)
    x = pos[..., 0]
    for t, k in zip(*np.nonzero(change)):
        if sign is not None and np.sign(change[t, k]) != sign:
            continue
        behind = present[t] & (lane[t] == lane[t, k]) & (x[t] <= x[t, k])
        behind[k] = False
        gap = x[t, k] - x[t] - length
        with np.errstate(divide="ignore", invalid="ignore"):
            tg = np.where(v[t] > 0, gap / v[t], np.inf)
        counts[t, k] = np.count_nonzero(behind & (tg < tau))
    np.cumsum(counts, axis=0, out=counts)
    counts[~present] = np.nan
    return counts


def lane_closeness_centrality(positions, lanes, lane_cost, radius=None) -> np.ndarray:
    """Closeness centrality on a lane-aware distance: a lane counts ``lane_cost`` metres.

    The distance between vehicles k and m at frame t is::

        d_t(k, m) = sqrt((x_k - x_m)^2 + (lane_cost * (lane_k - lane_m))^2)

    (a metric: Euclidean in the coordinates (x, lane_cost * lane)), and ``C_C`` is computed from it
    exactly as :func:`centrality.closeness_centrality` does (Wasserman-Faust scaling on radius
    graphs; edges where ``d <= radius``). With ``lane_cost`` of the order of the radius a vehicle's
    neighbours are mostly those of its own lane, so a lane change rewires its graph and moves its
    closeness by as much as the gap it enters is tight; the Euclidean closeness (4 m a lane) barely
    moves. Units: 1/m; NaN where absent.

    Example
    -------
    Vehicles at x = 0 and 10 m in lanes 0 and 1, with a lane counted 30 m: d = sqrt(100 + 900):

    >>> import numpy as np
    >>> p = np.array([[[0.0, 0.0], [10.0, 4.0]]]); lane = np.array([[0, 1]])
    >>> lane_closeness_centrality(p, lane, lane_cost=30.0)[0].round(5).tolist()
    [0.03162, 0.03162]
    """
    pos = as_positions(positions)
    present = present_mask(pos)
    lane = as_lanes(lanes, pos.shape[:2], present)
    cost = _as_number("lane_cost", lane_cost, "metres per lane")
    aware = np.stack([pos[..., 0], np.where(present, cost * lane, np.nan)], axis=-1)
    return closeness_centrality(aware, radius)


def lateral_estimates(positions, speeds, lanes, dt, radius, lane_cost, max_time_gap=1.0, length=5.0, horizon=2.0):
    """Per-vehicle lateral style figures from :func:`cut_ins`, :func:`cut_in_degree` and
    :func:`lane_closeness_centrality`.

    Columns (one row per vehicle, index ``vehicle``), with ``minutes`` the vehicle's time between
    consecutive present frames [min]:

    - ``lane_changes_per_min``, ``left_per_min``, ``right_per_min``: :func:`lane_change_rate`;
    - ``tight_cut_ins_per_min``: the final :func:`cut_in_degree` (``max_time_gap``) / minutes, the
      mean of its SLE (vehicles per minute);
    - ``imposed_braking_per_min``: the sum of :func:`cut_ins`' ``imposed_braking`` over the
      vehicle's changes / minutes [m/s^2 per minute];
    - ``tight_cut_ins_per_change``, ``imposed_braking_per_change``: the same sums per lane change
      (which gaps a driver takes, whatever how often it changes lane; NaN without a change);
    - ``sle_lane_mean``: mean over present frames of ``|d C_lane / dt|`` (:func:`centrality.sle`) of
      the lane-aware closeness on the graph of ``radius`` [1/(m s)];
    - ``minutes``.

    Example
    -------
    The cut-in of :func:`example_cut_in`:

    >>> p, v, lane = example_cut_in()
    >>> est = lateral_estimates(p, v, lane, dt=1.0, radius=None, lane_cost=30.0)
    >>> est.loc[0, ["lane_changes_per_min", "tight_cut_ins_per_min", "imposed_braking_per_min"]].tolist()
    [20.0, 20.0, 40.0]
    """
    import pandas as pd  # only for the returned table

    pos = as_positions(positions)
    present = present_mask(pos)
    dt = as_dt(dt)
    n = pos.shape[1]
    minutes = (present[1:] & present[:-1]).sum(axis=0) * dt / 60.0
    events = cut_ins(pos, speeds, lanes, dt, length=length, horizon=horizon)
    braking = np.bincount(events["vehicle"], weights=events["imposed_braking"], minlength=n)
    n_changes = np.bincount(events["vehicle"], minlength=n).astype(float)
    degree = cut_in_degree(pos, speeds, lanes, max_time_gap, length=length)
    final = np.nanmax(np.where(np.isnan(degree), -np.inf, degree), axis=0) if len(degree) else np.zeros(n)
    final = np.where(np.isfinite(final), final, 0.0)
    closeness = lane_closeness_centrality(pos, lanes, lane_cost, radius)
    sle_lane = sle(closeness, dt)
    known = np.isfinite(sle_lane)
    count = known.sum(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        sle_mean = np.where(count > 0, np.where(known, sle_lane, 0.0).sum(axis=0) / count, np.nan)
        per_min = {
            name: np.where(minutes > 0, values / minutes, np.nan)
            for name, values in (("tight", final), ("braking", braking))
        }
        per_change = {
            name: np.where(n_changes > 0, values / n_changes, np.nan)
            for name, values in (("tight", final), ("braking", braking))
        }
    table = {
        "lane_changes_per_min": lane_change_rate(lanes, pos, dt),
        "left_per_min": lane_change_rate(lanes, pos, dt, "left"),
        "right_per_min": lane_change_rate(lanes, pos, dt, "right"),
        "tight_cut_ins_per_min": per_min["tight"],
        "imposed_braking_per_min": per_min["braking"],
        "tight_cut_ins_per_change": per_change["tight"],
        "imposed_braking_per_change": per_change["braking"],
        "sle_lane_mean": sle_mean,
        "minutes": minutes,
    }
    return pd.DataFrame(table, index=pd.RangeIndex(n, name="vehicle"), columns=list(LATERAL_COLUMNS))
