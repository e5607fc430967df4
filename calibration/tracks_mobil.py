"""MOBIL politeness and threshold from the lane changes of a recording (``calibration.tracks``,
step 5): MOBIL's terms at every observed lane change and at the moments a driver stayed in its
lane, and the rule that separates them best.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

from socialdrive.traffic import presets as _presets
from socialdrive.traffic.drivers import idm_acceleration
from socialdrive.traffic.params import DriverParams

if TYPE_CHECKING:  # the configuration lives with the pipeline, which imports this module
    from .tracks import TracksConfig

MOBIL_FIELDS = ("politeness", "lane_change_threshold")


def _neighbours(rows: Mapping[str, np.ndarray], lane: int, x: float):
    """(ahead, behind) of position ``x`` in ``lane`` among ``rows`` (one frame and direction, arrays
    ``vehicle, x, vx, lane``), each a dict ``vehicle, x, vx`` or None."""
    in_lane = rows["lane"] == lane
    xs = rows["x"]

    def pick(mask, nearest):
        idx = np.flatnonzero(mask)
        if not len(idx):
            return None
        k = idx[nearest(xs[idx])]
        return {"vehicle": int(rows["vehicle"][k]), "x": float(xs[k]), "vx": float(rows["vx"][k])}

    return pick(in_lane & (xs > x), np.argmin), pick(in_lane & (xs < x), np.argmax)


def _accel(params: DriverParams, follower, leader, lengths) -> float:
    """IDM acceleration of row ``follower`` behind row ``leader`` (None: free road)."""
    if follower is None:
        return 0.0
    if leader is None:
        return float(idm_acceleration(params, follower["vx"], np.inf, 0.0))
    gap = leader["x"] - follower["x"] - (lengths[int(leader["vehicle"])] + lengths[int(follower["vehicle"])]) / 2.0
    return float(idm_acceleration(params, follower["vx"], gap, follower["vx"] - leader["vx"]))


def lane_change_instances(
    d,
    vehicles,
    dt: float,
    params: Mapping[int, DriverParams],
    config: TracksConfig,
    reference: DriverParams | None = None,
):
    """MOBIL's terms at every observed lane change (``accepted`` True, evaluated
    ``mobil_decision_lead`` s before the lane id changes) and every ``mobil_step`` s a driver stayed
    in its lane behind a leader with a neighbouring lane present (``accepted`` False; none within
    ``mobil_quiet`` s of one of its lane changes). Columns ``vehicle, frame, accepted, gain_ego``
    (a'_ego - a_ego), ``gain_others`` ((a'_n - a_n) + (a'_o - a_o)), ``a_new_follower`` (a'_n).
    Accelerations use each vehicle's fitted IDM (``params``), else ``reference`` (moderate)."""
    import pandas as pd

    reference = reference or _presets.paper()["moderate"]
    lengths = vehicles.set_index("vehicle")["length"].to_dict()
    by_v = d.sort_values(["vehicle", "frame"], kind="stable")
    v, f, lane = (by_v[c].to_numpy() for c in ("vehicle", "frame", "lane"))
    change = np.zeros(len(v), dtype=bool)
    change[1:] = (v[1:] == v[:-1]) & (f[1:] == f[:-1] + 1) & (lane[1:] != lane[:-1])
    lead = int(round(config.mobil_decision_lead / dt))
    quiet = int(round(config.mobil_quiet / dt))
    step = max(1, int(round(config.mobil_step / dt)))
    cases = []  # (vehicle, decision frame, origin lane, target lane, accepted)
    changes_of: dict[int, list[int]] = {}
    for i in np.flatnonzero(change):
        changes_of.setdefault(int(v[i]), []).append(int(f[i]))
        cases.append((int(v[i]), int(f[i]) - lead, int(lane[i - 1]), int(lane[i]), True))
    lanes_of = d.groupby("direction")["lane"].unique().to_dict()
    followed = d[(d["leader"] >= 0) & (d["gap"] <= config.max_gap) & (d["frame"] % step == 0)]
    for row in followed[["vehicle", "frame", "lane", "direction"]].itertuples(index=False):
        near = changes_of.get(int(row.vehicle), [])
        if any(abs(row.frame - c) <= quiet for c in near):
            continue
        for target in (row.lane - 1, row.lane + 1):
            if target in lanes_of[row.direction]:
                cases.append((int(row.vehicle), int(row.frame), int(row.lane), int(target), False))
    sub = d[d["frame"].isin({c[1] for c in cases})]
    cols = {c: sub[c].to_numpy() for c in ("frame", "vehicle", "x", "vx", "lane", "direction")}
    edges = np.flatnonzero(np.diff(cols["frame"])) + 1  # d is sorted by frame (add_leaders)
    starts, stops = np.r_[0, edges], np.r_[edges, len(sub)]
    span = {int(cols["frame"][a]): (a, b) for a, b in zip(starts, stops)} if len(sub) else {}
    out = []
    for vehicle, frame, origin, target, accepted in cases:
        if frame not in span:
            continue
        a, b = span[frame]
        k = np.flatnonzero(cols["vehicle"][a:b] == vehicle)
        if not len(k):
            continue
        k = a + int(k[0])
        me = {"vehicle": vehicle, "x": float(cols["x"][k]), "vx": float(cols["vx"][k])}
        same = cols["direction"][a:b] == cols["direction"][k]
        rows = {c: cols[c][a:b][same] for c in ("vehicle", "x", "vx", "lane")}
        p_ego = params.get(vehicle, reference)
        leader, old_follower = _neighbours(rows, origin, me["x"])
        new_leader, new_follower = _neighbours(rows, target, me["x"])
        if new_follower is not None and not accepted:
            gap_back = me["x"] - new_follower["x"] - (lengths[vehicle] + lengths[int(new_follower["vehicle"])]) / 2.0
            if gap_back <= 0:
                continue  # no room: not a choice the driver had
        p_n = params.get(int(new_follower["vehicle"]), reference) if new_follower is not None else reference
        p_o = params.get(int(old_follower["vehicle"]), reference) if old_follower is not None else reference
        gain_ego = _accel(p_ego, me, new_leader, lengths) - _accel(p_ego, me, leader, lengths)
        a_n_new = _accel(p_n, new_follower, me, lengths)
        gain_n = a_n_new - _accel(p_n, new_follower, new_leader, lengths)
        gain_o = _accel(p_o, old_follower, leader, lengths) - _accel(p_o, old_follower, me, lengths)
        out.append(
            {
                "vehicle": vehicle,
                "frame": frame,
                "accepted": accepted,
                "gain_ego": gain_ego,
                "gain_others": gain_n + gain_o,
                "a_new_follower": a_n_new,
            }
        )
    return pd.DataFrame(out, columns=["vehicle", "frame", "accepted", "gain_ego", "gain_others", "a_new_follower"])


def fit_mobil(instances, min_lane_changes: int = 3) -> dict[str, Any]:
    """Politeness p and threshold th from accepted / rejected instances.

    MOBIL changes lane when ``gain_ego + p gain_others > th`` (safety not modelled: b_safe is
    not fitted). Over a grid (p in [0, 1] by 0.05, th in [0, 2] m/s^2 by 0.05) the balanced
    accuracy of that rule is maximised; the estimate is the median of the grid points that reach
    the maximum. Not identifiable when fewer than ``min_lane_changes`` accepted or rejected
    instances exist, or the best points spread over more than half of either range.

    Returns ``{"identified": bool, "politeness", "lane_change_threshold", "accuracy",
    "accepted", "rejected", "reason"}``. Gains and threshold in m/s^2, politeness dimensionless.

    >>> import pandas as pd
    >>> rng = np.random.default_rng(0)
    >>> ge, go = rng.uniform(-1, 1, 300), rng.uniform(-1, 1, 300)  # own gain, others' gain [m/s^2]
    >>> seen = pd.DataFrame({"gain_ego": ge, "gain_others": go, "accepted": ge + 0.5 * go > 0.2})  # p 0.5, th 0.2
    >>> fit = fit_mobil(seen)
    >>> fit["identified"], fit["politeness"], fit["lane_change_threshold"], fit["accuracy"]
    (True, 0.5, 0.2, 1.0)
    >>> fit_mobil(seen.head(4))["reason"][:56]
    'not identifiable from this recording: 1 lane changes and'
    """
    acc = instances[instances["accepted"]] if len(instances) else instances
    rej = instances[~instances["accepted"].astype(bool)] if len(instances) else instances
    out = {
        "identified": False,
        "politeness": float("nan"),
        "lane_change_threshold": float("nan"),
        "accuracy": float("nan"),
        "accepted": int(len(acc)),
        "rejected": int(len(rej)),
        "reason": "",
    }
    if len(acc) < min_lane_changes or len(rej) < min_lane_changes:
        out["reason"] = (
            f"not identifiable from this recording: {len(acc)} lane changes and {len(rej)} "
            f"stayed-in-lane moments observed (needs >= {min_lane_changes} of each)"
        )
        return out
    p = np.round(np.arange(0.0, 1.0001, 0.05), 2)
    th = np.round(np.arange(0.0, 2.0001, 0.05), 2)
    ge, go = instances["gain_ego"].to_numpy(), instances["gain_others"].to_numpy()
    y = instances["accepted"].to_numpy(dtype=bool)
    pred = (ge[None, None, :] + p[:, None, None] * go[None, None, :]) > th[None, :, None]
    bal = 0.5 * ((pred & y).sum(-1) / y.sum() + (~pred & ~y).sum(-1) / (~y).sum())
    best = np.argwhere(bal >= bal.max() - 1e-12)
    bp, bt = p[best[:, 0]], th[best[:, 1]]
    out.update(politeness=float(np.median(bp)), lane_change_threshold=float(np.median(bt)), accuracy=float(bal.max()))
    if bp.max() - bp.min() > 0.5 or bt.max() - bt.min() > 1.0:
        out["reason"] = (
            f"not identifiable from this recording: the best rules (balanced accuracy "
            f"{bal.max():.2f}) span politeness {bp.min():g}-{bp.max():g}, threshold "
            f"{bt.min():g}-{bt.max():g} m/s^2"
        )
        return out
    out["identified"] = True
    return out
