"""Episode metrics from a ``Trajectory`` and their summaries over many episodes.

Definitions (DESIGN.md, "Definitions used in reports"):

- C (%): share of episodes with any crash (``crashed``).
- MF (%): share of episodes whose mission failed by the authors' rule (``mission_failed``): the
  mission vehicle never decided (its target lane never reached the goal's side: merge a main
  lane, exit the exit lane), or decided within ``MISSION_DECISION_MARGIN`` (3 s) of the episode's
  end. The chapter's MF.
- Completed (%): share of episodes whose mission vehicle physically merged / exited by the end
  (``mission_completed``: on a main lane past the merge lane's end / on the off-ramp).
- DT (m): mean distance travelled by the AVs (``distance_travelled_av``); the same over every
  vehicle is ``distance_travelled_all``.

Each summary figure carries a 95 % interval: Wilson for rates, a seeded percentile bootstrap for
means, so the same episodes always give the same interval.
"""

from __future__ import annotations

import math
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from .scenarios import MISSION_DECISION_MARGIN
from .trajectory import Trajectory

#: z for a two-sided 95 % interval.
Z95 = 1.959963984540054
BOOTSTRAP_SEED = 20240601
BOOTSTRAP_RESAMPLES = 2000
#: The distance and speed figures of ``episode_metrics``; ``summarize`` reports each as a mean over
#: episodes with its bootstrap ``_ci``.
DISTANCE_SPEED_METRICS = (
    "distance_travelled_av",
    "distance_travelled_all",
    "mean_speed_av",
    "mean_speed_hv",
    "mean_speed_all",
)


def _path_length(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(N,) length of each vehicle's path [m] over the frames where it is present.

    Summed over consecutive present frames only, so a vehicle that leaves and comes back is not
    credited with the jump between."""
    dx, dy = np.diff(x, axis=0), np.diff(y, axis=0)
    step = np.hypot(dx, dy)
    return np.nansum(np.where(np.isnan(step), 0.0, step), axis=0)


def _mean_or_nan(values: np.ndarray) -> float:
    values = np.asarray(values, dtype=float)
    values = values[~np.isnan(values)]
    return float(values.mean()) if values.size else float("nan")


def collided_kinds(trajectory: Trajectory, contact: float | None = None) -> list[str]:
    """Kinds of the vehicle pairs that collided, e.g. ``["AV-HV", "HV-HV"]`` (sorted, unique).

    A crash is attributed to the nearest other vehicle at the frame the crash flag first rises
    (the frame is recorded after the collision, so the partner is the closest vehicle then).
    A mission vehicle counts as ``"M"`` in place of its kind. A crash with no other vehicle within
    ``contact`` metres (default: two vehicle lengths) is with the road (a lane end): ``"X-road"``.
    """
    contact = 10.0 if contact is None else float(contact)
    crashed = trajectory.crashed
    if not crashed.any():
        return []
    label = np.where(trajectory.is_mission, "M", trajectory.kind.astype(str)).astype(object)
    first = np.argmax(crashed, axis=0)
    pairs = set()
    for v in np.nonzero(crashed.any(axis=0))[0]:
        t = first[v]
        dx = trajectory.x[t] - trajectory.x[t, v]
        dy = trajectory.y[t] - trajectory.y[t, v]
        d = np.hypot(dx, dy)
        d[v] = np.inf
        d = np.where(np.isnan(d), np.inf, d)
        partner = int(np.argmin(d)) if d.size else -1
        if partner < 0 or not d[partner] <= contact:
            pairs.add(f"{label[v]}-road")
        else:
            pairs.add("-".join(sorted((label[v], label[partner]))))
    return sorted(pairs)


def episode_metrics(trajectory: Trajectory) -> dict[str, Any]:
    """Metrics of one episode.

    ``crashed``: any vehicle crashed; ``mission_failed``: the authors' rule, from the decision time
    in ``trajectory.meta["mission_decision_time"]`` (none, or later than the episode's end minus
    ``MISSION_DECISION_MARGIN``; no mission vehicle: False); ``mission_completed`` (also
    ``mission_success``): the trajectory's mission status is ``"success"`` (physically merged /
    exited); ``mission_decision_time`` [s] (None: none); ``distance_travelled_av`` / ``_all`` [m]: mean path
    length over the AVs (NaN with no AVs) / every vehicle; ``mean_speed_av`` / ``_hv`` / ``_all``
    [m/s]: mean over present (vehicle, frame) samples; ``lane_changes``: total count of changes of
    ``lane`` between consecutive present frames, and per vehicle-minute of presence;
    ``n_crashed``; ``collided_kinds``; ``n_frames``; ``duration`` [s] = (n_frames - 1) dt;
    ``n_hvs``: HVs on the road in the episode (``mixed`` traffic draws the count).

    >>> import numpy as np
    >>> t = Trajectory(x=np.array([[0.0], [10.0]]), y=np.zeros((2, 1)), vx=np.full((2, 1), 10.0),
    ...                vy=np.zeros((2, 1)), heading=np.zeros((2, 1)), lane=np.zeros((2, 1)),
    ...                crashed=np.zeros((2, 1), bool), kind=np.array(["AV"]),
    ...                is_mission=np.array([False]), dt=1.0)
    >>> episode_metrics(t)["distance_travelled_av"]
    10.0
    """
    tr = trajectory
    present = tr.present
    is_av = tr.kind.astype(str) == "AV"
    dist = _path_length(tr.x, tr.y)
    ever = present.any(axis=0)
    speeds = tr.speeds
    lane = np.where(present, tr.lane, -1)
    both = present[1:] & present[:-1]
    changes = int(((lane[1:] != lane[:-1]) & both).sum())
    vehicle_minutes = float(both.sum()) * tr.dt / 60.0
    status = tr.mission_status
    decision = float(tr.meta.get("mission_decision_time", float("nan")))
    end = float(max(tr.n_frames - 1, 0) * tr.dt)
    decided_in_time = bool(decision <= end - MISSION_DECISION_MARGIN + 1e-9)  # False for NaN
    return {
        "n_hvs": int((~is_av & ever).sum()),
        "crashed": bool(tr.crashed.any()),
        "n_crashed": int(tr.crashed.any(axis=0).sum()),
        "has_mission": status != "none",
        "mission_failed": status != "none" and not decided_in_time,
        "mission_completed": status == "success",
        "mission_success": status == "success",
        "mission_decision_time": None if math.isnan(decision) else decision,
        "distance_travelled_av": _mean_or_nan(dist[is_av & ever]),
        "distance_travelled_all": _mean_or_nan(dist[ever]),
        "mean_speed_av": _mean_or_nan(speeds[:, is_av][present[:, is_av]]),
        "mean_speed_hv": _mean_or_nan(speeds[:, ~is_av][present[:, ~is_av]]),
        "mean_speed_all": _mean_or_nan(speeds[present]),
        "lane_changes": changes,
        "lane_changes_per_vehicle_minute": changes / vehicle_minutes if vehicle_minutes > 0 else float("nan"),
        "collided_kinds": collided_kinds(tr),
        "n_frames": int(tr.n_frames),
        "duration": float(max(tr.n_frames - 1, 0) * tr.dt),
    }


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion.

    p~ = (k + z^2/2) / (n + z^2),  half-width = z sqrt(n p (1 - p) + z^2/4) / (n + z^2),
    with p = k / n. ``n = 0`` gives (NaN, NaN).

    >>> [round(v, 3) for v in wilson_interval(0, 10)]
    [0.0, 0.278]
    """
    successes, n = int(successes), int(n)
    if n < 0 or not 0 <= successes <= n:
        raise ValueError(f"wilson_interval needs 0 <= successes <= n, got successes={successes}, n={n}")
    if n == 0:
        return (float("nan"), float("nan"))
    p = successes / n
    denom = n + z * z
    centre = (successes + z * z / 2.0) / denom
    half = z * math.sqrt(n * p * (1.0 - p) + z * z / 4.0) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def resampled_means(v: np.ndarray, rng: np.random.Generator, resamples: int) -> np.ndarray:
    """The bootstrap's draws: ``resamples`` means of ``v`` resampled with replacement from ``rng``."""
    return v[rng.integers(0, v.size, size=(int(resamples), v.size))].mean(axis=1)


def percentile_interval(draws: np.ndarray, level: float) -> tuple[float, float]:
    """The central ``level`` interval of bootstrap ``draws`` (percentile method)."""
    alpha = (1.0 - level) / 2.0
    low, high = np.quantile(draws, [alpha, 1.0 - alpha])
    return (float(low), float(high))


def bootstrap_ci(
    values: Sequence[float], level: float = 0.95, resamples: int = BOOTSTRAP_RESAMPLES, seed: int = BOOTSTRAP_SEED
) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean of ``values`` (NaNs dropped), seeded so the same
    values always give the same interval. No values gives (NaN, NaN); one value gives (v, v).

    >>> bootstrap_ci([1.0, 1.0, 1.0])
    (1.0, 1.0)
    """
    v = np.asarray(list(values), dtype=float)
    v = v[~np.isnan(v)]
    if v.size == 0:
        return (float("nan"), float("nan"))
    if not 0.0 < level < 1.0:
        raise ValueError(f"level={level!r} must be in (0, 1)")
    return percentile_interval(resampled_means(v, np.random.default_rng(seed), resamples), level)


def _rate(flags: list[bool]) -> tuple[float, list[float]]:
    n, k = len(flags), int(sum(bool(f) for f in flags))
    return (k / n if n else float("nan")), list(wilson_interval(k, n))


def _mean(values: list[float]) -> tuple[float, list[float]]:
    return _mean_or_nan(np.asarray(values, dtype=float)), list(bootstrap_ci(values))


def summarize(metrics: Iterable[Mapping[str, Any]]) -> dict[str, Any]:
    """Summary of many episodes' ``episode_metrics``: the ``socialdrive simulate --json`` object.

    Keys: ``episodes``; ``crash_rate``, ``mission_failure_rate`` (the authors' rule),
    ``mission_completed_rate`` (physically merged / exited) (in [0, 1], Wilson 95 % ``_ci``; over
    the episodes with a mission vehicle, NaN without any);
    ``distance_travelled_av``, ``distance_travelled_all``, ``mean_speed_av``, ``mean_speed_hv``,
    ``mean_speed_all``, ``lane_changes_per_vehicle_minute`` (means over episodes, bootstrap 95 %
    ``_ci``). A mean with no values (e.g. no AVs) is NaN.
    """
    metrics = list(metrics)
    out: dict[str, Any] = {"episodes": len(metrics)}
    out["crash_rate"], out["crash_rate_ci"] = _rate([m["crashed"] for m in metrics])
    with_mission = [m for m in metrics if m.get("has_mission", True)]  # none: NaN (scenario highway)
    for key, src in (("mission_failure_rate", "mission_failed"), ("mission_completed_rate", "mission_completed")):
        out[key], out[f"{key}_ci"] = _rate([m[src] for m in with_mission])
    for key in (*DISTANCE_SPEED_METRICS, "lane_changes_per_vehicle_minute"):
        out[key], out[f"{key}_ci"] = _mean([m[key] for m in metrics])
    out["distinct_outcomes"] = distinct_outcomes(metrics)
    return out


def outcome_key(m: Mapping[str, Any]) -> tuple:
    """An episode's outcome for counting distinct ones: (crashed, mission failed, AV distance
    rounded to 0.1 m; NaN without AVs)."""
    d = m.get("distance_travelled_av", float("nan"))
    return (
        bool(m["crashed"]),
        bool(m.get("mission_failed", False)),
        None if d is None or not math.isfinite(d) else round(float(d), 1),
    )


def distinct_outcomes(metrics: Iterable[Mapping[str, Any]]) -> int:
    """How many distinct ``outcome_key`` triples the episodes have: 1 means every episode ended
    alike (a greedy policy on a start that hardly varies), so rates over them are one outcome.

    >>> distinct_outcomes([{"crashed": False, "distance_travelled_av": 400.04},
    ...                    {"crashed": False, "distance_travelled_av": 400.01}, {"crashed": True}])
    2
    """
    return len({outcome_key(m) for m in metrics})


#: The columns of a per-episode table (``episode_table``), in order.
EPISODE_COLUMNS = (
    "seed",
    "episode",
    "n_hvs",
    "crashed",
    "collided_kinds",
    "mission_decision_time",
    "mission_failed",
    "mission_completed",
    "distance_travelled_av",
    "distance_travelled_all",
    "mean_speed_av",
    "mean_speed_all",
)


def episode_table(metrics: Sequence[Mapping[str, Any]], seed: int, episodes: Sequence[int] | None = None):
    """One row per episode (``EPISODE_COLUMNS``, a pandas DataFrame): the run seed, the episode
    index (``episode_rng(seed, episode)`` starts it), the HV count, crash (``collided_kinds``: who
    with whom, ``;``-joined, e.g. ``AV-HV;M-road``), merge / exit decision time [s] (NaN: none),
    mission failed (the authors' rule) / completed, AV and all-vehicle distance [m] and mean
    speed [m/s]."""
    import pandas as pd

    episodes = range(len(metrics)) if episodes is None else episodes
    rows = []
    for k, m in zip(episodes, metrics):
        row = {"seed": int(seed), "episode": int(k)}
        for col in EPISODE_COLUMNS[2:]:
            v = m.get(col)
            if col == "collided_kinds":
                v = ";".join(v or ())
            elif col == "mission_decision_time" and v is None:
                v = float("nan")
            row[col] = v
        rows.append(row)
    return pd.DataFrame(rows, columns=list(EPISODE_COLUMNS))


def check_episodes_out(path) -> str:
    """``--episodes-out FILE``: ``.parquet`` or ``.csv``; anything else a ``ValueError``."""
    from pathlib import Path

    suffix = Path(str(path)).suffix.lower()
    if suffix not in (".parquet", ".csv"):
        raise ValueError(f"--episodes-out={str(path)!r} must name a .parquet or .csv file")
    if Path(str(path)).is_dir():
        raise ValueError(f"--episodes-out={str(path)!r} is a directory; give a .parquet or .csv file")
    return str(path)


def write_episode_table(table, path) -> None:
    """Write ``episode_table`` output atomically as Parquet or CSV (by the suffix)."""
    from .atomic import atomic_write

    path = check_episodes_out(path)
    if path.lower().endswith(".csv"):
        atomic_write(path, lambda tmp: table.to_csv(tmp, index=False))
    else:
        atomic_write(path, lambda tmp: table.to_parquet(tmp, index=False))
