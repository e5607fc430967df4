"""Calibration from recorded tracks: car-following episodes, per-driver IDM fits, MOBIL from lane
changes, SLE on the recording, classes and presets.

Input: a Parquet file of ``traffic.tracks.import_tracks`` (or any ``Trajectory.save`` with vehicle
lengths in ``meta["length"]``; 5 m otherwise). Every step is a function on the long table
(one row per vehicle and frame), so a recording of thousands of vehicles never becomes dense
(T, N) arrays:

1. :func:`add_leaders`: each row's leader is the nearest vehicle ahead in the same lane and
   driving direction in the same frame; ``gap = x_leader - x - (length_leader + length) / 2``.
2. :func:`following_episodes`: runs of consecutive frames behind the same leader with
   ``0 < gap <= max_gap``, at least ``min_episode`` seconds long.
3. :func:`fit_drivers`: ``calibration.idm_fit.fit_episode`` on every episode (95 % profile
   intervals, under ``TracksConfig.prior``: "literature", "population" (a prior fitted across
   the drivers of the file, from a first pass without prior) or "none"); per driver and field the
   estimates of its identified episodes combined by inverse variance in log space, else the
   longest episode's estimate, interval and status.
4. :func:`track_style_estimates`: ``centrality.style_estimates`` per driving direction on
   windows of ``window`` seconds, frames decimated to ``sle_frequency`` Hz: the radius, frame
   rate, window and statistic of the sweep's protocol, so the figures mean what they mean there.
5. :func:`lane_change_instances` / :func:`fit_mobil`: MOBIL politeness and threshold from the
   observed lane changes (accepted) and the moments a driver stayed behind its leader while a
   neighbouring lane was there (rejected), or "not identifiable from this recording".
6. :func:`calibrate_from_tracks`: classify every driver with a calibrated presets file's classifier
   by simulating its *identified* fields (the others at the class-neutral value, the moderate
   paper preset's, listed per driver in ``neutral_fields``) under that file's protocol beside the
   paper presets (the class relative to them on the same episodes, as ``calibration.fit``
   validates its presets): the only way a class means what it means in the sweep, since the
   recording's own traffic, duration and frame rate differ from the protocol's. Stability
   (:func:`class_stability`): the share of ``TracksConfig.resamples`` resamples, each drawing the
   identified fields from their intervals and simulating on other protocol seeds, that give the
   driver's class. Presets are the class medians of the identified values with the per-field
   standard deviation of those values as the presets file's ``spread``; a field identified for
   no driver of the class keeps the reference preset's value (the paper preset of that name),
   and the provenance says which.

Steps 5 and 6 live in ``tracks_mobil`` and ``tracks_classes`` (importable from here), the
summary in ``tracks_summary``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from socialdrive.traffic import presets as _presets
from socialdrive.traffic.tracks import read_tracks

from .classifier import CLASSES
from .idm_fit import (
    FIT_FIELDS,
    PRIORS,
    FitConfig,
    Prior,
    fit_episode,
    gap_speed_fit,
    literature_prior,
    population_prior,
)
from .idm_intervals import combine_estimates
from .tracks_classes import (
    class_presets,
    class_stability,
    classify_drivers,
    driver_params,  # noqa: F401
    neutral_fields,
    parameter_figure,
    resample_params,
    sle_figure,
)
from .tracks_mobil import MOBIL_FIELDS, fit_mobil, lane_change_instances  # noqa: F401

__all__ = [
    "DEFAULT_LENGTH",
    "MOBIL_FIELDS",
    "TracksConfig",
    "add_leaders",
    "calibrate_from_tracks",
    "class_presets",
    "class_stability",
    "classify_drivers",
    "combine_estimates",
    "driver_params",
    "fit_drivers",
    "fit_mobil",
    "following_episodes",
    "lane_change_instances",
    "neutral_fields",
    "parameter_figure",
    "resample_params",
    "sle_figure",
    "track_style_estimates",
    "vehicle_table",
]

DEFAULT_LENGTH = 5.0  # [m] when the file gives no vehicle lengths


@dataclass(frozen=True)
class TracksConfig:
    """Hyper-parameters of calibration from tracks (module docstring)."""

    min_episode: float = 10.0  # [s] shortest car-following episode fitted
    max_gap: float = 150.0  # [m] a leader farther away hardly constrains the follower (T0 3 s at 30 m/s: d* 96 m)
    window: float = 30.0  # [s] SLE window (the protocol's episode duration)
    radius: float = 15.0  # [m] traffic-graph radius (the protocol's)
    sle_frequency: float = 5.0  # [Hz] frames per second for the SLE (the protocol's)
    mobil_step: float = 1.0  # [s] between two "stayed in lane" instances of a driver
    mobil_decision_lead: float = 1.0  # [s] a lane change is decided this long before the lane id changes
    mobil_quiet: float = 5.0  # [s] no lane change this close to a "stayed" instance
    min_lane_changes: int = 3  # accepted (and rejected) instances needed for a MOBIL fit
    seeds: int = 3  # protocol episodes per driver for the classification
    batch: int = 64  # drivers simulated at once for the classification
    prior: str = "literature"  # literature | population | none (calibration.idm_fit)
    resamples: int = 10  # class stability: resamples of the identified fields, one seed each
    stable: float = 0.8  # a class is uncertain below this stability
    fit: FitConfig = field(default_factory=FitConfig)

    def __post_init__(self):
        if self.prior not in PRIORS:
            raise ValueError(f"prior={self.prior!r}; accepted: {', '.join(PRIORS)}")
        if int(self.resamples) < 0:
            raise ValueError(f"resamples={self.resamples!r} must be >= 0")
        if int(self.seeds) < 1:
            raise ValueError(f"seeds={self.seeds!r} must be >= 1")

    def replace(self, **changes) -> "TracksConfig":
        return replace(self, **changes)


# -- 1. leaders and gaps --------------------------------------------------------------------------
def vehicle_table(header: Mapping[str, Any]):
    """Per-vehicle table from a tracks header: ``vehicle, vehicle_id, length, direction``."""
    import pandas as pd

    n = int(header["n_vehicles"])
    meta = header.get("meta") or {}
    length = np.asarray(meta.get("length") or [DEFAULT_LENGTH] * n, dtype=float)
    length = np.where(length > 0, length, DEFAULT_LENGTH)
    return pd.DataFrame(
        {
            "vehicle": np.arange(n),
            "vehicle_id": meta.get("vehicle_id") or list(range(n)),
            "length": length,
            "direction": meta.get("direction") or ["+x"] * n,
        }
    )


def add_leaders(df, vehicles):
    """``df`` sorted by (frame, direction, lane, x) with columns ``leader`` (-1: none), ``gap`` [m],
    ``leader_x``, ``leader_vx`` added."""
    d = df.merge(vehicles[["vehicle", "length", "direction"]], on="vehicle", how="left")
    d = d.sort_values(["frame", "direction", "lane", "x"], kind="stable").reset_index(drop=True)
    same = np.zeros(len(d), dtype=bool)
    if len(d) > 1:
        same[:-1] = (
            (d["frame"].to_numpy()[1:] == d["frame"].to_numpy()[:-1])
            & (d["lane"].to_numpy()[1:] == d["lane"].to_numpy()[:-1])
            & (d["direction"].to_numpy()[1:] == d["direction"].to_numpy()[:-1])
        )
    nxt = np.arange(len(d)) + 1
    nxt[~same] = 0
    d["leader"] = np.where(same, d["vehicle"].to_numpy()[nxt], -1)
    d["leader_x"] = np.where(same, d["x"].to_numpy()[nxt], np.nan)
    d["leader_vx"] = np.where(same, d["vx"].to_numpy()[nxt], np.nan)
    d["gap"] = np.where(same, d["leader_x"] - d["x"] - (d["length"].to_numpy()[nxt] + d["length"]) / 2.0, np.nan)
    return d


# -- 2. episodes ----------------------------------------------------------------------------------
def following_episodes(d, dt: float, config: TracksConfig):
    """Car-following episodes: ``vehicle, leader, first_frame, last_frame, duration`` [s]."""
    import pandas as pd

    ok = (d["leader"] >= 0) & (d["gap"] > 0) & (d["gap"] <= config.max_gap)
    e = d.loc[ok, ["vehicle", "leader", "frame"]].sort_values(["vehicle", "frame"], kind="stable")
    v, lead, f = (e[c].to_numpy() for c in ("vehicle", "leader", "frame"))
    if not len(v):
        return pd.DataFrame(columns=["vehicle", "leader", "first_frame", "last_frame", "duration"])
    new = np.ones(len(v), dtype=bool)
    new[1:] = (v[1:] != v[:-1]) | (lead[1:] != lead[:-1]) | (f[1:] != f[:-1] + 1)
    starts = np.flatnonzero(new)
    stops = np.r_[starts[1:], len(v)] - 1
    out = pd.DataFrame({"vehicle": v[starts], "leader": lead[starts], "first_frame": f[starts], "last_frame": f[stops]})
    out["duration"] = (out["last_frame"] - out["first_frame"]) * dt
    return out[out["duration"] >= config.min_episode].reset_index(drop=True)


# -- 3. IDM per driver ----------------------------------------------------------------------------
def _episode_data(d, episodes, vehicles):
    """Per episode: (leader x, leader v, follower x, follower v, half length)."""
    by_vehicle = {v: g.set_index("frame") for v, g in d[["vehicle", "frame", "x", "vx"]].groupby("vehicle")}
    length = vehicles.set_index("vehicle")["length"]
    out = []
    for ep in episodes.itertuples(index=False):
        frames = np.arange(ep.first_frame, ep.last_frame + 1)
        fol = by_vehicle[ep.vehicle].loc[frames]
        lead = by_vehicle[ep.leader].loc[frames]
        out.append(
            (
                lead["x"].to_numpy(),
                lead["vx"].to_numpy(),
                fol["x"].to_numpy(),
                fol["vx"].to_numpy(),
                (length[ep.vehicle] + length[ep.leader]) / 2.0,
            )
        )
    return out


def _fit_all(
    data, episodes, dt: float, config: TracksConfig, prior: Prior, progress: bool, desc: str, starts=None
) -> list[dict]:
    from tqdm.auto import tqdm

    rows = []
    for i, (ep, (lx, lv, fx, fv, half)) in enumerate(
        tqdm(
            list(zip(episodes.itertuples(index=False), data)),
            desc=desc,
            unit="episode",
            disable=not progress,
            leave=False,
        )
    ):
        fit = fit_episode(
            lx,
            lv,
            fx,
            dt,
            half,
            follower_v=fv,
            config=config.fit,
            prior=prior,
            start=None if starts is None else starts[i],
        )
        rows.append(
            {
                "vehicle": int(ep.vehicle),
                "leader": int(ep.leader),
                "first_frame": int(ep.first_frame),
                "last_frame": int(ep.last_frame),
                **fit,
            }
        )
    return rows


def _drivers_table(fits, gaps: Mapping[int, tuple[np.ndarray, np.ndarray]], bounds):
    import pandas as pd

    drivers = []
    for v, g in fits.groupby("vehicle") if len(fits) else []:
        w = g["duration"].to_numpy(dtype=float)
        rec = {
            "vehicle": int(v),
            "episodes": int(len(g)),
            "following_time": float(w.sum()),
            "rmspe": float(np.average(g["rmspe"], weights=w)),
            "rmspe_noprior": float(np.average(g["rmspe_noprior"], weights=w)),
            "n_eff": float(g["n_eff"].sum()),
        }
        for name in FIT_FIELDS:
            est, lo, hi, ok, k = combine_estimates(
                g[name], g[f"{name}_lo"], g[f"{name}_hi"], g[f"{name}_identified"], w
            )
            rec[name], rec[f"{name}_lo"], rec[f"{name}_hi"], rec[f"{name}_identified"] = est, lo, hi, ok
            rec[f"{name}_status"] = "identified" if ok else str(g[f"{name}_status"].iloc[k])
            rec[f"{name}_estimate"] = est
            longest = int(np.argmax(w))
            rec[f"{name}_noprior"] = float(g[f"{name}_noprior"].iloc[longest])
            b_lo, b_hi = bounds[name]
            # corner solutions: an estimate within 2 % of a bound, without and with the prior
            rec[f"{name}_noprior_at_bound"] = bool(
                rec[f"{name}_noprior"] <= b_lo * 1.02 or rec[f"{name}_noprior"] >= b_hi / 1.02
            )
            rec[f"{name}_at_bound"] = bool(est <= b_lo * 1.02 or est >= b_hi / 1.02)
        gap, speed = gaps.get(int(v), (np.array([]), np.array([])))
        direct = gap_speed_fit(gap, speed)
        rec["gap_speed_T"], rec["gap_speed_s0"], rec["gap_speed_r2"] = direct["T"], direct["s0"], direct["r2"]
        with np.errstate(divide="ignore", invalid="ignore"):
            rec["gap_per_speed"] = (
                float(np.median(gap[speed > 1.0] / speed[speed > 1.0])) if (speed > 1.0).any() else float("nan")
            )
        rec["not_identified"] = ", ".join(n for n in FIT_FIELDS if not rec[f"{n}_identified"])
        drivers.append(rec)
    columns = [
        "vehicle",
        "episodes",
        "following_time",
        "rmspe",
        "rmspe_noprior",
        "n_eff",
        *[
            f"{n}{suffix}"
            for n in FIT_FIELDS
            for suffix in (
                "",
                "_lo",
                "_hi",
                "_identified",
                "_status",
                "_estimate",
                "_noprior",
                "_noprior_at_bound",
                "_at_bound",
            )
        ],
        "gap_speed_T",
        "gap_speed_s0",
        "gap_speed_r2",
        "gap_per_speed",
        "not_identified",
    ]
    return pd.DataFrame(drivers, columns=columns)


def fit_drivers(d, episodes, vehicles, dt: float, config: TracksConfig, progress: bool = True):
    """(episode fits, per-driver table). Fits every episode (module docstring, step 3) under
    ``config.prior``; ``drivers.attrs["prior"]`` is the :class:`Prior` used (its ``to_dict``).

    Per driver also: ``gap_speed_T`` / ``gap_speed_s0`` (the direct least squares gap = s0 + v T
    over all its car-following frames), ``gap_per_speed`` (median measured gap / speed above
    1 m/s), ``<field>_noprior`` (the estimate of its longest episode without prior) and
    ``<field>_noprior_at_bound`` (that estimate a corner solution)."""
    import pandas as pd

    data = _episode_data(d, episodes, vehicles)
    gaps: dict[int, list] = {}
    for ep, (lx, lv, fx, fv, half) in zip(episodes.itertuples(index=False), data):
        gaps.setdefault(int(ep.vehicle), []).append((lx - fx - half, fv))
    pooled = {
        v: (np.concatenate([g for g, _ in parts]), np.concatenate([s for _, s in parts])) for v, parts in gaps.items()
    }
    if config.prior == "population":
        first = _fit_all(data, episodes, dt, config, Prior(), progress, "fit IDM (no prior)")
        stage = _drivers_table(pd.DataFrame(first), pooled, config.fit.bounds)
        values = {f: stage.loc[stage[f"{f}_identified"].astype(bool), f].to_numpy() for f in FIT_FIELDS}
        prior = population_prior(values)
        rows = _fit_all(data, episodes, dt, config, prior, progress, "fit IDM (population prior)", starts=first)
    else:
        prior = literature_prior() if config.prior == "literature" else Prior()
        rows = _fit_all(data, episodes, dt, config, prior, progress, f"fit IDM ({config.prior} prior)")
    fits = pd.DataFrame(rows)
    drivers = _drivers_table(fits, pooled, config.fit.bounds)
    drivers.attrs["prior"] = prior.to_dict()
    return fits, drivers


# -- 4. SLE on the recording ----------------------------------------------------------------------
def track_style_estimates(df, vehicles, dt: float, config: TracksConfig):
    """(per window, per vehicle) SLE tables. Window rows: ``vehicle, window, start, sle_l_mean,
    sle_o_mean, sle_l_max, sle_o_max, frames``; vehicle rows: ``sle_l``, ``sle_o`` (frame-weighted
    means of the windows' mean SLE, the protocol's ``statistic = "mean"``), ``sle_l_max``,
    ``sle_o_max`` and ``sle_frames``."""
    import pandas as pd

    from socialdrive.centrality import style_estimates

    stride = max(1, int(round(1.0 / (config.sle_frequency * dt))))
    step = stride * dt
    per_window = max(2, int(round(config.window / step)))
    sub = df[df["frame"] % stride == 0].merge(vehicles[["vehicle", "direction"]], on="vehicle")
    sub = sub.assign(k=sub["frame"] // stride)
    windows = []
    for direction, part in sub.groupby("direction"):
        k_lo, k_hi = int(part["k"].min()), int(part["k"].max())
        for w, a in enumerate(range(k_lo, k_hi + 1, per_window)):
            b = a + per_window
            # One decimated frame of halo either side: the derivative at the window's edges.
            block = part[(part["k"] >= a - 1) & (part["k"] <= b)]
            ids = np.unique(block["vehicle"].to_numpy())
            inside = part[(part["k"] >= a) & (part["k"] < b)]["vehicle"].unique()
            if not len(inside):
                continue
            col = np.searchsorted(ids, block["vehicle"].to_numpy())
            t0 = max(a - 1, k_lo)
            row = block["k"].to_numpy() - t0
            shape = (b + 1 - t0, len(ids))
            pos = np.full((*shape, 2), np.nan)
            speed = np.full(shape, np.nan)
            pos[row, col, 0] = block["x"].to_numpy()
            pos[row, col, 1] = block["y"].to_numpy()
            speed[row, col] = np.hypot(block["vx"].to_numpy(), block["vy"].to_numpy())
            est = style_estimates(pos, speed, step, config.radius, window=((a - t0) * step, (b - t0) * step))
            est = est.assign(vehicle=ids, window=w, direction=direction, start=a * step)
            windows.append(est[est["frames"] > 0])
    cols = ["vehicle", "window", "direction", "start", "sle_l_mean", "sle_o_mean", "sle_l_max", "sle_o_max", "frames"]
    if not windows:
        return pd.DataFrame(columns=cols), pd.DataFrame(
            columns=["vehicle", "sle_l", "sle_o", "sle_l_max", "sle_o_max", "sle_frames"]
        )
    win = pd.concat(windows, ignore_index=True)[cols]
    per = []
    for v, g in win.groupby("vehicle"):
        w = g["frames"].to_numpy(dtype=float)
        ok_l, ok_o = g["sle_l_mean"].notna().to_numpy(), g["sle_o_mean"].notna().to_numpy()
        per.append(
            {
                "vehicle": int(v),
                "sle_l": float(np.average(g["sle_l_mean"][ok_l], weights=w[ok_l])) if ok_l.any() else np.nan,
                "sle_o": float(np.average(g["sle_o_mean"][ok_o], weights=w[ok_o])) if ok_o.any() else np.nan,
                "sle_l_max": float(g["sle_l_max"].max()),
                "sle_o_max": float(g["sle_o_max"].max()),
                "sle_frames": int(w.sum()),
            }
        )
    return win, pd.DataFrame(per)


def calibrate_from_tracks(
    tracks_path,
    out_dir,
    presets_path=None,
    scenario: str = "merge",
    config: TracksConfig | None = None,
    progress: bool = True,
    figures: bool = True,
) -> dict[str, Any]:
    """The whole pipeline of the module docstring; writes into ``out_dir``: ``drivers.parquet``
    (one row per driver: estimates, intervals, statuses, class, stability), ``episodes.parquet``
    (one row per car-following episode), ``stability.parquet`` (each resample's class),
    ``sle_windows.parquet``, ``lane_changes.parquet``, ``presets.json`` (the presets schema,
    classifier, ``spread`` and provenance), ``figures/`` and ``summary.md``. ``presets_path``: the
    calibrated presets file whose classifier classifies (default: the shipped one of ``scenario``).
    Nothing is written before every step has run."""
    import pandas as pd

    from socialdrive.traffic.atomic import atomic_parquet, atomic_write

    from .classify import shipped_presets
    from .fit import package_version
    from .tracks_summary import render_tracks

    cfg = config or TracksConfig()
    start = time.perf_counter()
    presets_path = Path(presets_path) if presets_path else shipped_presets(scenario)
    out = Path(out_dir)
    df, header = read_tracks(tracks_path, columns=("frame", "vehicle", "x", "y", "vx", "vy", "lane"))
    dt = float(header["dt"])
    vehicles = vehicle_table(header)
    d = add_leaders(df, vehicles)
    episodes = following_episodes(d, dt, cfg)
    if not len(episodes):
        raise ValueError(
            f"{str(tracks_path)!r} has no car-following episode of >= {cfg.min_episode:g} s "
            f"(gap <= {cfg.max_gap:g} m behind the same leader)"
        )
    fits, drivers = fit_drivers(d, episodes, vehicles, dt, cfg, progress)
    prior = drivers.attrs.get("prior", {})
    t_fit = time.perf_counter() - start
    windows, sle_per = track_style_estimates(df, vehicles, dt, cfg)
    drivers = drivers.merge(vehicles[["vehicle", "vehicle_id", "direction"]], on="vehicle", how="left")
    drivers = drivers.merge(sle_per, on="vehicle", how="left")
    drivers.attrs = {}

    reference = _presets.paper()
    neutral = reference["moderate"]
    fitted = {int(r["vehicle"]): driver_params(r, neutral) for r in drivers.to_dict("records")}
    instances = lane_change_instances(d, vehicles, dt, fitted, cfg)
    mobil_driver = (
        {int(v): fit_mobil(g, cfg.min_lane_changes) for v, g in instances.groupby("vehicle")} if len(instances) else {}
    )
    mobil_of = {v: {f: m[f] for f in MOBIL_FIELDS} for v, m in mobil_driver.items() if m.get("identified")}
    params = [driver_params(r, neutral, mobil_of.get(int(r["vehicle"]))) for r in drivers.to_dict("records")]
    drivers["mobil_identified"] = [int(v) in mobil_of for v in drivers["vehicle"]]
    drivers["neutral_fields"] = [neutral_fields(r) for r in drivers.to_dict("records")]
    t_class = time.perf_counter()
    rel, stored, scores, sim_l, sim_o, clf = classify_drivers(params, presets_path, cfg, progress)
    # Where the paper presets were not ordered on a batch's episodes, the stored rule decides.
    drivers["behavior"] = [r if r in CLASSES else s for r, s in zip(rel, stored)]
    drivers["behavior_stored_rule"] = stored
    drivers["score"] = scores
    drivers["protocol_sle_l"] = sim_l
    drivers["protocol_sle_o"] = sim_o
    stability, table = class_stability(
        drivers, drivers["behavior"].tolist(), neutral, presets_path, cfg, mobil_of, progress
    )
    drivers["stability"] = stability
    drivers["class_uncertain"] = [bool(np.isfinite(x) and x < cfg.stable) for x in stability]
    t_class = time.perf_counter() - t_class
    resamples = pd.DataFrame(
        {
            "vehicle": np.repeat(drivers["vehicle"].to_numpy(), table.shape[1]),
            "resample": np.tile(np.arange(table.shape[1]), len(drivers)),
            "behavior": table.reshape(-1).astype(str) if table.size else np.array([], dtype=str),
        }
    )
    mobil_class = {}
    for name in CLASSES:
        members = set(drivers.loc[drivers["behavior"] == name, "vehicle"].astype(int))
        part = instances[instances["vehicle"].isin(members)] if len(instances) else instances
        mobil_class[name] = fit_mobil(part, cfg.min_lane_changes)
    presets, sources, spread = class_presets(drivers, reference, mobil_class)
    counts = {n: int((drivers["behavior"] == n).sum()) for n in CLASSES}
    n_drivers = len(drivers)
    provenance = {
        "source": "tracks",
        "tracks": Path(tracks_path).name,
        "format": (header.get("meta") or {}).get("source", {}),
        "vehicles": int(header["n_vehicles"]),
        "drivers": n_drivers,
        "episodes": int(len(episodes)),
        "classifier_from": presets_path.name,
        "classification": "identified fields simulated under the classifier's protocol beside the paper presets "
        "(the other fields at the moderate preset's, class-neutral); class relative to the "
        "presets on the same episodes",
        "seeds": cfg.seeds,
        "class_counts": counts,
        "class_shares": {n: (counts[n] / n_drivers if n_drivers else float("nan")) for n in CLASSES},
        "stability": {
            "resamples": int(cfg.resamples),
            "uncertain_below": cfg.stable,
            "how": "identified fields drawn from their 95 % intervals (log-normal), one protocol episode "
            "of another seed per resample",
            "median": float(np.nanmedian(stability)) if n_drivers and np.isfinite(stability).any() else float("nan"),
            "uncertain": int(drivers["class_uncertain"].sum()),
        },
        "fields": sources,
        "spread": "per class and field: standard deviation of its identified drivers' values "
        "(fields with >= 2 such drivers)",
        "reference": "paper Table 3 presets (traffic.presets.paper)",
        "mobil": {n: {k: v for k, v in m.items()} for n, m in mobil_class.items()},
        "prior": prior,
        "fit": {
            "method": "differential evolution on log-parameters (and the initial position / speed offsets), "
            "a bounded least-squares polish, then the MAP under the prior; 95 % intervals by profile "
            "likelihood with n_eff from the residuals' autocorrelation (Treiber-Kesting RMSPE of the gap)",
            "fit_dt": cfg.fit.fit_dt,
            "bounds": {k: list(v) for k, v in cfg.fit.bounds.items()},
            "min_episode": cfg.min_episode,
            "max_gap": cfg.max_gap,
            "prior": cfg.prior,
            "identified_if": f"the 95 % interval stays inside the bounds, spans <= "
            f"{cfg.fit.max_interval_share:.0%} of their log-range and, with a prior on the "
            "field, <= half the prior's 95 % log-range; desired speed also needs >= "
            f"{cfg.fit.free_flow_min:g} s of free flow",
        },
        "sle": {"radius": cfg.radius, "window": cfg.window, "frequency": cfg.sle_frequency, "statistic": "mean"},
        "package_version": package_version(),
    }
    seconds = time.perf_counter() - start
    result = {
        "dir": str(out),
        "drivers": n_drivers,
        "episodes": int(len(episodes)),
        "class_counts": counts,
        "presets": {n: p.to_dict() for n, p in presets.items()},
        "spread": spread,
        "seconds": seconds,
        "fit_seconds": t_fit,
        "classify_seconds": t_class,
        "prior": cfg.prior,
        "identified_share": {f: float(drivers[f"{f}_identified"].mean()) for f in FIT_FIELDS},
        "identified_count": {f: int(drivers[f"{f}_identified"].sum()) for f in FIT_FIELDS},
        "median_rmspe": float(drivers["rmspe"].median()),
        "mobil": mobil_class,
        "median_stability": provenance["stability"]["median"],
        "uncertain_classes": provenance["stability"]["uncertain"],
    }
    summary = render_tracks(result, provenance, drivers, presets, sources, reference, spread, fits)
    out.mkdir(parents=True, exist_ok=True)
    if figures:
        sle_figure(
            drivers.dropna(subset=["sle_l", "sle_o"]),
            out / "figures" / "sle_scatter.png",
            title=f"{Path(tracks_path).name}: SLE of {n_drivers} recorded drivers",
            how=f"mean over {cfg.window:g} s windows, radius {cfg.radius:g} m, {cfg.sle_frequency:g} Hz; "
            "colour: class from the identified parameters",
        )
        parameter_figure(drivers, out / "figures" / "parameter_distributions.png")
    atomic_parquet(drivers, out / "drivers.parquet")
    atomic_parquet(fits, out / "episodes.parquet")
    atomic_parquet(resamples, out / "stability.parquet")
    atomic_parquet(windows, out / "sle_windows.parquet")
    atomic_parquet(instances, out / "lane_changes.parquet")
    atomic_write(out / "summary.md", summary)
    # presets last: a presets file in DIR means the run completed
    _presets.save(presets, out / "presets.json", classifier=clf.to_dict(), provenance=provenance, spread=spread)
    return result
