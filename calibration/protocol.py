"""The simulation protocol of one calibration sample: probe drivers among background traffic.

Which vehicles carry the sample. When every HV drives alike, traffic moves as one block, nobody
overtakes anybody, and the SLE figures of the paper's three presets do not separate (DESIGN.md,
"Measured so far"). A style shows against *other* traffic, so ``n_probes`` HVs carry the sampled
``DriverParams`` among background HVs (the moderate preset with desired speeds spread over
``background_speed``: slower traffic the probes may overtake if their parameters make them) and
only the probes are scored.

Per sample and seed (one episode; HV-only by default, the AV autopilot when ``n_avs`` > 0):

- ``n_hvs`` HVs; HV 0 is the mission vehicle (background); HVs ``1 .. n_probes`` are the
  probes; the rest are background with desired speeds evenly spread over ``background_speed``
  by HV index (start slots are random per episode for every vehicle);
- ``duration`` seconds recorded at ``policy_frequency`` (dt = 1 / policy_frequency) on the
  scenario's road made ``road_length`` long (default: nobody reaches the end, because a
  vehicle leaving the graph changes every closeness value at once);
- ``centrality.style_estimates(positions, speeds, dt, radius)``; per probe the ``statistic``
  of SLE over the episode, and their ``aggregate`` over the probes (pooled over probes and
  seeds for a sample, ``aggregate()``);
- the lateral figures of ``centrality.lateral_estimates`` per probe, pooled the same way
  (``LATERAL_FEATURES``, the lateral score's: lane changes per minute, tight cut-ins per minute
  (new follower's time gap below ``cut_in_time_gap``), braking imposed on new followers within
  ``braking_horizon`` per minute; ``REPORTED_FEATURES``, measured but not scored: the mean SLE of
  closeness on the lane-aware distance (``lane_cost`` metres a lane) and the cut-ins and braking
  per lane change);
- macroscopic figures of the probes: mean speed [m/s], lane changes per vehicle-minute, minimum
  time-to-collision [s] (same-lane leader, closing speed > 0; ``inf`` when never closing),
  crashed share.

Choices that differ from the first trial in DESIGN.md (5 probes, background 24-30 m/s, radius
20 m, 30 s at 5 Hz, SLE_max, medians), measured on the fast backend along
``interpolate(conservative, aggressive, t)`` (8 seeds x 5 probes per point, both scenarios;
the first two with background 20-28 m/s and radius 20 m on an earlier state of the backend):

- ``statistic = "mean"`` (time-averaged SLE) rather than the paper's SLE_max. The degree
  centrality is a count: each new neighbour is a unit step, so SLE_o max is 1 / (2 dt) for any
  driver that overtakes once and saturates at that value (2.5 for every t >= 0.5); SLE_l max is
  the single largest closeness jump, one neighbour crossing the radius. The mean counts every
  event: SLE_o mean is new not-faster neighbours per second, SLE_l mean the total variation of
  closeness per second. Spearman rho with t: SLE_o 0.52 (mean) vs 0.33-0.45 (max), SLE_l 0.30
  (mean) vs 0.13-0.17 (max); SLE_l mean on radius 20 m is monotone in t, on the complete graph
  it is flat;
- ``aggregate = "trimmed"``: a 20 % trimmed mean over probes (and seeds). A median of small
  integer counts (most probes overtake 0-3 vehicles in 30 s) takes only a handful of levels and
  cannot rank a thousand samples; the trimmed mean is continuous and still ignores outliers;
- ``radius = 15`` m rather than 20 m and ``background_speed = (16, 26)`` m/s rather than 24-30.
  Separation of the paper presets, d' = difference of the means over the pooled standard
  deviation of the sum of the standardised log(1 + SLE), over 10 independent runs of 3 episodes
  (exit / merge). With too little slower traffic to pass, the conservative end of
  ``interpolate(conservative, aggressive, t)`` is flat (SLE_o of t = 0 and 0.25 equal within
  noise, SLE_l even U-shaped: a slow driver is passed by everybody, which moves its closeness
  too). At 15 m: background 20-28 gave aggressive vs moderate 2.3 / 2.5 and
  moderate vs conservative 4.1 / 2.7, but SLE_o was not monotone in t on merge; 16-26 gives
  1.9 / 2.6 and 4.8 / 4.0 with SLE_o rising along t on every run tried; 14-24 separates
  moderate from conservative best (5.4 / 5.5) and aggressive from moderate worst (1.6 / 1.6).
  15 m beat 20 m (e.g. 1.6 vs 1.4 and 5.5 vs 4.9 at 14-24 on merge). Longer episodes (60 s)
  separated aggressive from moderate worse: fast probes leave the slower traffic behind and the
  rest of the episode dilutes the mean. 24 HVs with 8 probes helped exit but not merge (for the
  one SLE score of then).

The road and traffic of issue 24 (the lateral axis), chosen by measurement
(``experiments/lateral_style``: ``protocol_choice.py`` measures, per candidate road, lane changes
per probe-minute and the paired effect of politeness 0 vs 1 and of the threshold 0 vs 0.5 on each
lateral figure over 24 episodes; ``protocol_sweeps.py`` the effect of every field on the refitted
lateral score of a 400-sample sweep per candidate): ``lanes = 4``, ``n_hvs = 24``,
``n_probes = 8``, ``background_speed = (14, 30)`` m/s rather than 3 lanes, 18 HVs, 5 probes and
16-26 m/s. On merge the lateral score's effect of politeness / threshold / b_safe went from 0.30
/ 0.20 / 0.27 moderate bands (before's road) to 0.55 / 0.28 / 0.38, all three above the noise
(0.42 / 0.17 / 0.30 with 4 lanes, 24 HVs, 8 probes at 16-26 m/s; 0.33 / 0.23 / 0.44 with 5 lanes,
30 HVs, 10 probes): more lanes give more gaps to choose between, eight probes average more
events per episode, and background traffic up to the probes' 30 m/s puts faster followers
behind a gap, whose braking is what politeness weighs. The merge on-ramp carries only the
mission vehicle (the scenario options have no ramp stream), so the ramp adds no cut-ins.

Common random numbers: every sample uses episodes ``0 .. seeds-1`` of run seed ``seed``, so two
samples see the same starts and the same background; their difference is the parameters'.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any, Mapping, Sequence

import numpy as np

from socialdrive.traffic import presets as _presets
from socialdrive.traffic.checks import check_choice, check_int
from socialdrive.traffic.params import DriverParams
from socialdrive.traffic.scenarios import SCENARIOS, VEHICLE_LENGTH, default_layout

BACKENDS = ("fast", "highway")
MAX_SPEED = 40.0  # [m/s], highway-env's Vehicle.MAX_SPEED
STATISTICS = ("mean", "max")
#: The per-sample figures of the longitudinal axis (SLE of Euclidean closeness and of degree) and
#: of the lateral axis (``centrality.lateral``), each pooled over probes and seeds like SLE.
LONGITUDINAL_FEATURES = ("sle_l", "sle_o")
LATERAL_FEATURES = ("lane_change_rate", "cut_in_rate", "imposed_braking")
#: lateral figures measured and pooled like the others but not in the lateral score (see above)
REPORTED_FEATURES = ("sle_lane", "cut_ins_per_change", "braking_per_change")
FEATURES = LONGITUDINAL_FEATURES + LATERAL_FEATURES + REPORTED_FEATURES
#: the macroscopic figures of a sample beside its features (``score_trajectory``, ``aggregate``)
TRAFFIC_FIGURES = ("mean_speed", "lane_changes_per_vehicle_minute", "min_ttc", "crash_rate")
#: ``centrality.lateral_estimates`` column of each lateral feature
LATERAL_COLUMNS = {
    "lane_change_rate": "lane_changes_per_min",
    "cut_in_rate": "tight_cut_ins_per_min",
    "imposed_braking": "imposed_braking_per_min",
    "sle_lane": "sle_lane_mean",
    "cut_ins_per_change": "tight_cut_ins_per_change",
    "braking_per_change": "imposed_braking_per_change",
}
AGGREGATES = ("trimmed", "median", "mean")
TRIM = 0.2  # share cut from each end by the trimmed mean


@dataclass(frozen=True)
class Protocol:
    """How one parameter set is simulated and scored (see the module docstring)."""

    scenario: str = "merge"
    n_hvs: int = 24
    n_avs: int = 0
    n_probes: int = 8
    duration: float = 30.0  # [s] recorded per episode
    policy_frequency: float = 5.0  # [Hz] frames per second of the recording
    radius: float = 15.0  # [m] traffic-graph radius (closeness and degree)
    statistic: str = "mean"  # SLE per vehicle over the episode: "mean" or "max" (the paper's SLE_max)
    aggregate: str = "trimmed"  # over probes (and seeds): "trimmed" mean, "median" or "mean"
    background_speed: tuple[float, float] = (14.0, 30.0)  # [m/s] background desired speeds
    background: DriverParams = field(default_factory=lambda: _presets.paper()["moderate"])
    backend: str = "fast"
    seed: int = 0  # run seed; a sample's seed k is episode k of this run
    road_length: float | None = None  # [m] main road; None: long enough that nobody reaches its end
    lanes: int | None = 4  # main lanes; None: the scenario's (3)
    spawn_end: float | None = None  # [m] end of the start window (density); None: the scenario's (350)
    lane_cost: float = 15.0  # [m] one lane in the lane-aware closeness (centrality.lateral)
    cut_in_time_gap: float = 1.0  # [s] a cut-in is tight when the new follower's time gap is below it
    braking_horizon: float = 2.0  # [s] window after a lane change for the braking it imposed

    def __post_init__(self):
        check_choice("scenario", self.scenario, SCENARIOS)
        check_choice("backend", self.backend, BACKENDS)
        check_choice("statistic", self.statistic, STATISTICS)
        for name in ("n_hvs", "n_avs", "n_probes", "seed"):
            object.__setattr__(self, name, check_int(name, getattr(self, name)))
        if self.n_avs < 0:
            raise ValueError(f"n_avs={self.n_avs} must be >= 0")
        if not 1 <= self.n_probes <= self.n_hvs - 1:
            raise ValueError(
                f"n_probes={self.n_probes} must be in 1..n_hvs-1 = {self.n_hvs - 1} (HV 0 is the mission vehicle)"
            )
        if not self.duration > 0:
            raise ValueError(f"duration={self.duration!r} must be > 0 s")
        if not self.policy_frequency > 0:
            raise ValueError(f"policy_frequency={self.policy_frequency!r} must be > 0 Hz")
        if not self.radius > 0:
            raise ValueError(f"radius={self.radius!r} must be > 0 m")
        check_choice("aggregate", self.aggregate, AGGREGATES)
        for name, unit in (("lane_cost", "m"), ("cut_in_time_gap", "s"), ("braking_horizon", "s")):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value < math.inf:
                raise ValueError(f"{name}={value!r} must be a number > 0 {unit}")
            object.__setattr__(self, name, float(value))
        if self.lanes is not None:
            object.__setattr__(self, "lanes", check_int("lanes", self.lanes, low=1))
        if self.spawn_end is not None and not (isinstance(self.spawn_end, (int, float)) and self.spawn_end > 0):
            raise ValueError(f"spawn_end={self.spawn_end!r} must be a number > 0 m (or None: the scenario's)")
        if self.road_length is None:
            # Nobody reaches the end: a vehicle leaving the road changes every closeness at once.
            spawn_end = self.spawn_end if self.spawn_end is not None else default_layout(self.scenario).spawn_end
            object.__setattr__(
                self, "road_length", float(math.ceil((spawn_end + MAX_SPEED * self.duration + 100.0) / 50.0) * 50.0)
            )
        elif not self.road_length > 0:
            raise ValueError(f"road_length={self.road_length!r} must be > 0 m")
        if int(round(self.policy_frequency)) != self.policy_frequency:
            raise ValueError(f"policy_frequency={self.policy_frequency!r} must be a whole number of Hz dividing 15")
        low, high = (float(v) for v in self.background_speed)
        if not 0 < low <= high:
            raise ValueError(f"background_speed={self.background_speed!r} must be (low, high) with 0 < low <= high")
        object.__setattr__(self, "background_speed", (low, high))
        if isinstance(self.background, Mapping):
            object.__setattr__(self, "background", DriverParams.from_dict(self.background))
        # The road and the vehicles must fit: the scenario options say so now, in one line,
        # rather than the simulator at the first episode.
        from socialdrive.traffic.options import ScenarioOptions

        ScenarioOptions(
            scenario=self.scenario, n_avs=self.n_avs, n_hvs=self.n_hvs, behavior=self.background, **_sim_config(self)
        )

    # -- vehicles -----------------------------------------------------------------------------
    @property
    def probe_hvs(self) -> tuple[int, ...]:
        """HV indices of the probes (HV 0 is the mission vehicle)."""
        return tuple(range(1, 1 + self.n_probes))

    @property
    def probe_vehicles(self) -> np.ndarray:
        """Vehicle indices of the probes in a trajectory (AVs come first)."""
        return np.array(self.probe_hvs, dtype=int) + self.n_avs

    @property
    def frames(self) -> int:
        return int(round(self.duration * self.policy_frequency))

    def behavior(self, params: DriverParams) -> list[DriverParams]:
        """One DriverParams per HV: probes carry ``params``, the rest the background preset with
        desired speeds evenly spread over ``background_speed``."""
        n_background = self.n_hvs - self.n_probes
        low, high = self.background_speed
        speeds = np.linspace(low, high, n_background) if n_background > 1 else np.array([high])
        out, k = [], 0
        for hv in range(self.n_hvs):
            if hv in self.probe_hvs:
                out.append(params)
            else:
                out.append(self.background.replace(desired_speed=float(speeds[k])))
                k += 1
        return out

    # -- (de)serialisation --------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["background"] = self.background.to_dict()
        d["background_speed"] = list(self.background_speed)
        return d

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "Protocol":
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(
                f"unknown protocol option(s) {', '.join(sorted(unknown))}; accepted: {', '.join(sorted(known))}"
            )
        data = dict(data)
        # A protocol written before ``lanes`` existed drove the scenario's own lanes (3).
        data.setdefault("lanes", None)
        if "background" in data:
            data["background"] = DriverParams.from_dict(data["background"])
        if "background_speed" in data:
            data["background_speed"] = tuple(data["background_speed"])
        return cls(**data)

    def replace(self, **changes) -> "Protocol":
        return Protocol.from_dict({**self.to_dict(), **changes})


# -- scoring one trajectory ------------------------------------------------------------------
def min_time_to_collision(
    x: np.ndarray, lane: np.ndarray, vx: np.ndarray, vehicles: Sequence[int], length: float = VEHICLE_LENGTH
) -> np.ndarray:
    """(len(vehicles),) minimum time-to-collision [s] of each vehicle behind its same-lane leader.

    TTC = (x_leader - x - length) / (v - v_leader) at frames where the closing speed
    v - v_leader > 0; the leader is the nearest vehicle ahead in the same lane. ``inf`` when the
    vehicle never closes on a leader. Arrays are (T, N); NaN x means absent.

    >>> x = np.array([[0.0, 30.0]]); lane = np.zeros((1, 2), int); vx = np.array([[20.0, 10.0]])
    >>> float(min_time_to_collision(x, lane, vx, [0])[0])
    2.5
    """
    x, vx = np.asarray(x, float), np.asarray(vx, float)
    lane = np.asarray(lane)
    out = np.full(len(vehicles), np.inf)
    for i, k in enumerate(vehicles):
        dx = x - x[:, [k]]  # (T, N) ahead > 0
        same = (lane == lane[:, [k]]) & (dx > 0) & ~np.isnan(x)
        same[:, k] = False
        dx = np.where(same, dx, np.inf)
        j = np.argmin(dx, axis=1)
        t = np.arange(x.shape[0])
        has = np.isfinite(dx[t, j]) & ~np.isnan(x[:, k])
        closing = vx[:, k] - vx[t, j]
        ok = has & (closing > 0)
        if ok.any():
            gap = np.maximum(dx[t, j] - length, 0.0)
            out[i] = float(np.min(gap[ok] / closing[ok]))
    return out


def _lane_changes_per_minute(lane: np.ndarray, present: np.ndarray, dt: float) -> np.ndarray:
    both = present[1:] & present[:-1]
    changes = ((lane[1:] != lane[:-1]) & both).sum(axis=0)
    minutes = both.sum(axis=0) * dt / 60.0
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(minutes > 0, changes / minutes, np.nan)


def score_trajectory(trajectory, protocol: Protocol) -> dict[str, Any]:
    """The per-(sample, seed) row of one recorded episode: each feature's centre over the probes
    (``FEATURES``: SLE_l, SLE_o and the lateral figures of ``centrality.lateral_estimates``), the
    probe values as lists (``probe_<feature>``) for pooled aggregation, and the macroscopic figures."""
    from socialdrive.centrality import lateral_estimates, style_estimates

    tr = trajectory
    probes = protocol.probe_vehicles
    positions = tr.positions
    table = style_estimates(positions, tr.speeds, tr.dt, protocol.radius)
    sle_l = np.asarray(table[f"sle_l_{protocol.statistic}"], dtype=float)[probes]
    sle_o = np.asarray(table[f"sle_o_{protocol.statistic}"], dtype=float)[probes]
    lateral = lateral_estimates(
        positions,
        tr.speeds,
        tr.lane,
        tr.dt,
        protocol.radius,
        protocol.lane_cost,
        max_time_gap=protocol.cut_in_time_gap,
        length=VEHICLE_LENGTH,
        horizon=protocol.braking_horizon,
    )
    values = {
        "sle_l": sle_l,
        "sle_o": sle_o,
        **{f: np.asarray(lateral[c], dtype=float)[probes] for f, c in LATERAL_COLUMNS.items()},
    }
    present = tr.present
    speeds = tr.speeds[:, probes]
    lc = _lane_changes_per_minute(tr.lane[:, probes], present[:, probes], tr.dt)
    ttc = min_time_to_collision(tr.x, tr.lane, tr.vx, probes)
    crashed = tr.crashed[:, probes].any(axis=0)
    return {
        **{f: centre(values[f], protocol.aggregate) for f in FEATURES},
        "mean_speed": float(np.nanmean(speeds)),
        "lane_changes_per_vehicle_minute": float(np.nanmean(lc)),
        "min_ttc": float(np.min(ttc)),
        "crash_rate": float(np.mean(crashed)),
        "frames": int(tr.n_frames),
        **{f"probe_{f}": [float(v) for v in values[f]] for f in FEATURES},
    }


# -- simulating ------------------------------------------------------------------------------
def _sim_config(protocol: Protocol) -> dict[str, Any]:
    road = {k: getattr(protocol, k) for k in ("lanes", "spawn_end") if getattr(protocol, k) is not None}
    return {
        "duration": protocol.duration,
        "policy_frequency": int(round(protocol.policy_frequency)),
        "length": protocol.road_length,
        **road,
    }


def _recording(protocol: Protocol) -> dict[str, Any]:
    """The simulator arguments of a recorded run under ``protocol`` (either backend's constructor)."""
    return {
        "n_avs": protocol.n_avs,
        "n_hvs": protocol.n_hvs,
        "seed": protocol.seed,
        "record": True,
        **_sim_config(protocol),
    }


def _collect(sim, protocol: Protocol, n_slots: int) -> list:
    """Step ``sim`` (AV autopilot) until every slot has handed out its first episode."""
    try:
        out: list = [None] * n_slots
        for _ in range(protocol.frames + 10):
            _, info = sim.step(None)
            for b, tr in enumerate(info.trajectories):
                if tr is not None and out[b] is None:
                    out[b] = tr
            if all(t is not None for t in out):
                return out
    finally:
        close = getattr(sim, "close", None)
        if close:
            close()
    raise RuntimeError(f"episodes did not end within the protocol's duration ({protocol.duration} s)")


def simulate(params: DriverParams, protocol: Protocol, seeds: int) -> list:
    """Record episodes ``0 .. seeds-1`` of run seed ``protocol.seed`` with the probes carrying
    ``params``: one Trajectory per episode, in episode order.

    An episode's start depends only on (run seed, episode index) on either backend, so a
    sample's figures do not depend on how it is batched. An episode that ends early (the mission
    vehicle crashed) is kept as recorded.
    """
    from socialdrive.traffic import make_simulator

    seeds = int(seeds)
    sim = make_simulator(
        protocol.scenario,
        protocol.behavior(params),
        num_envs=seeds,
        backend=protocol.backend,
        **_recording(protocol),
    )
    sim.reset(seed=protocol.seed)
    return _collect(sim, protocol, seeds)


def simulate_many(
    params_list: Sequence[DriverParams], protocol: Protocol, seeds: int, batch: bool = True
) -> list[list]:
    """``simulate`` for each parameter set; on the fast backend all their episodes run as one
    batch (``len(params_list) * seeds`` slots), which is several times faster per episode."""
    params_list = list(params_list)
    seeds = int(seeds)
    if not (batch and protocol.backend == "fast" and len(params_list) > 1):
        return [simulate(p, protocol, seeds) for p in params_list]
    from socialdrive.traffic.fast import FastSimulator

    # Slot i * seeds + k drives parameter set i in episode k: every sample sees the same episodes.
    behaviors = [protocol.behavior(p) for p in params_list for _ in range(seeds)]
    episodes = [k for _ in params_list for k in range(seeds)]
    sim = FastSimulator(
        protocol.scenario,
        behaviors[0],
        num_envs=len(behaviors),
        slot_behaviors=behaviors,
        **_recording(protocol),
    )
    sim.reset(seed=protocol.seed, episodes=episodes)
    flat = _collect(sim, protocol, len(behaviors))
    return [flat[i * seeds : (i + 1) * seeds] for i in range(len(params_list))]


def _score_episodes(trajectories: Sequence, protocol: Protocol) -> list[dict[str, Any]]:
    return [{"seed": k, **score_trajectory(tr, protocol)} for k, tr in enumerate(trajectories)]


def run_sample(params: DriverParams, protocol: Protocol, seeds: int) -> list[dict[str, Any]]:
    """Simulate and score one parameter set: one row per seed (``seed`` = episode index k)."""
    return _score_episodes(simulate(params, protocol, seeds), protocol)


def run_samples(params_list: Sequence[DriverParams], protocol: Protocol, seeds: int) -> list[list[dict[str, Any]]]:
    """``run_sample`` for each parameter set (batched on the fast backend)."""
    return [_score_episodes(trajs, protocol) for trajs in simulate_many(params_list, protocol, seeds)]


def centre(values, how: str = "trimmed") -> float:
    """Centre of probe values, NaN ignored: the ``TRIM``-trimmed mean (default), median or mean.

    >>> centre([0.0, 1.0, 1.0, 2.0, 100.0])   # one outlier of five is cut
    1.3333333333333333
    """
    v = np.asarray(values, dtype=float)
    v = v[~np.isnan(v)]
    if v.size == 0:
        return float("nan")
    if how == "median":
        return float(np.median(v))
    if how == "mean":
        return float(np.mean(v))
    from scipy.stats import trim_mean

    return float(trim_mean(v, TRIM))


def aggregate(rows: Sequence[Mapping[str, Any]], how: str = "trimmed") -> dict[str, float]:
    """One sample's figures from its per-seed rows: each feature (``FEATURES``) pooled over all
    probes of all seeds (``centre(..., how)``), the macroscopic figures means over seeds
    (``min_ttc``: the median of the per-seed minima, robust to one close call)."""
    pooled = {f: centre(np.concatenate([np.asarray(r[f"probe_{f}"], float) for r in rows]), how) for f in FEATURES}
    return {
        **pooled,
        "mean_speed": float(np.nanmean([r["mean_speed"] for r in rows])),
        "lane_changes_per_vehicle_minute": float(np.nanmean([r["lane_changes_per_vehicle_minute"] for r in rows])),
        "min_ttc": float(np.median([r["min_ttc"] for r in rows])),
        "crash_rate": float(np.mean([r["crash_rate"] for r in rows])),
    }
