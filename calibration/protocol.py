"""The simulation protocol of one calibration sample: probe drivers among background traffic.

Why probes, not "every HV carries the sample": when every HV drives alike, the traffic moves as
one block, nobody overtakes anybody, and the SLE figures of the paper's three presets do not
separate (DESIGN.md, "Measured so far"). A style is visible against *other* traffic: the
protocol puts ``n_probes`` HVs carrying the sampled ``DriverParams`` among moderate background
HVs whose desired speeds are spread over ``background_speed`` (slower traffic the probes may
overtake, if their parameters make them), and scores the probes only.

Per sample and seed (one episode, HV-only by default):

- ``n_hvs`` HVs on the scenario's road; HV 0 is the mission vehicle (background), HVs
  ``1 .. n_probes`` are the probes (their start slots are random per episode, as for every
  vehicle), the other HVs are background: the ``background`` preset with desired speeds evenly
  spread over ``background_speed`` (assigned by HV index, so which slot is slow is random too);
- ``duration`` seconds recorded at ``policy_frequency`` (trajectory dt = 1 / policy_frequency);
- ``centrality.style_estimates(positions, speeds, dt, radius)`` per vehicle; the probes'
  ``sle_l`` / ``sle_o`` (the statistic chosen by ``statistic``: ``max`` is the paper's SLE_max,
  ``mean`` the time average) and their medians over the probes;
- macroscopic figures of the probes: mean speed [m/s], lane changes per vehicle-minute, minimum
  time-to-collision [s] (same-lane leader, closing speed > 0; ``inf`` when never closing),
  crashed share.

Common random numbers: every sample uses the same episode seeds ``seed, seed+1, ...``, so two
samples see the same starts and the same background; their difference is the parameters'.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from typing import Any, Mapping, Sequence

import numpy as np

from traffic import presets as _presets
from traffic.params import DriverParams
from traffic.scenarios import SCENARIOS, VEHICLE_LENGTH, check_choice

BACKENDS = ("fast", "highway")
STATISTICS = ("max", "mean")

#: Per (sample, seed) columns produced by ``score_trajectory`` (besides the probe lists).
METRIC_COLUMNS = ("sle_l", "sle_o", "mean_speed", "lane_changes_per_vehicle_minute", "min_ttc",
                  "crash_rate", "frames")


@dataclass(frozen=True)
class Protocol:
    """How one parameter set is simulated and scored (see the module docstring)."""

    scenario: str = "merge"
    n_hvs: int = 18
    n_avs: int = 0
    n_probes: int = 5
    duration: float = 30.0            # [s] recorded per episode
    policy_frequency: float = 5.0     # [Hz] frames per second of the recording
    radius: float = 20.0              # [m] neighbourhood of the traffic graph
    statistic: str = "max"            # which SLE per vehicle: "max" (paper) or "mean"
    background_speed: tuple[float, float] = (24.0, 30.0)  # [m/s] background desired speeds
    background: DriverParams = field(default_factory=lambda: _presets.paper()["moderate"])
    backend: str = "fast"
    seed: int = 0                     # first episode seed; seed k of a sample is seed + k

    def __post_init__(self):
        check_choice("scenario", self.scenario, SCENARIOS)
        check_choice("backend", self.backend, BACKENDS)
        check_choice("statistic", self.statistic, STATISTICS)
        for name in ("n_hvs", "n_avs", "n_probes", "seed"):
            v = getattr(self, name)
            if int(v) != v:
                raise ValueError(f"{name}={v!r} must be an integer")
            object.__setattr__(self, name, int(v))
        if self.n_avs < 0:
            raise ValueError(f"n_avs={self.n_avs} must be >= 0")
        if not 1 <= self.n_probes <= self.n_hvs - 1:
            raise ValueError(f"n_probes={self.n_probes} must be in 1..n_hvs-1 = {self.n_hvs - 1} "
                             "(HV 0 is the mission vehicle)")
        if not self.duration > 0:
            raise ValueError(f"duration={self.duration!r} must be > 0 s")
        if not self.policy_frequency > 0:
            raise ValueError(f"policy_frequency={self.policy_frequency!r} must be > 0 Hz")
        if not self.radius > 0:
            raise ValueError(f"radius={self.radius!r} must be > 0 m")
        low, high = (float(v) for v in self.background_speed)
        if not 0 < low <= high:
            raise ValueError(f"background_speed={self.background_speed!r} must be (low, high) with 0 < low <= high")
        object.__setattr__(self, "background_speed", (low, high))
        if isinstance(self.background, Mapping):
            object.__setattr__(self, "background", DriverParams.from_dict(self.background))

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
            raise ValueError(f"unknown protocol option(s) {', '.join(sorted(unknown))}; accepted: {', '.join(sorted(known))}")
        data = dict(data)
        if "background" in data:
            data["background"] = DriverParams.from_dict(data["background"])
        if "background_speed" in data:
            data["background_speed"] = tuple(data["background_speed"])
        return cls(**data)

    def replace(self, **changes) -> "Protocol":
        return Protocol.from_dict({**self.to_dict(), **changes})


# -- scoring one trajectory ------------------------------------------------------------------
def min_time_to_collision(x: np.ndarray, lane: np.ndarray, vx: np.ndarray, vehicles: Sequence[int],
                          length: float = VEHICLE_LENGTH) -> np.ndarray:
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
        dx = x - x[:, [k]]                                   # (T, N) ahead > 0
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
    """The per-(sample, seed) row of one recorded episode: the probes' medians, and the probe
    values as lists (``probe_sle_l``, ``probe_sle_o``) for pooled aggregation."""
    from centrality import style_estimates

    tr = trajectory
    probes = protocol.probe_vehicles
    table = style_estimates(tr.positions, tr.speeds, tr.dt, protocol.radius)
    col_l, col_o = f"sle_l_{protocol.statistic}", f"sle_o_{protocol.statistic}"
    sle_l = np.asarray(table[col_l], dtype=float)[probes]
    sle_o = np.asarray(table[col_o], dtype=float)[probes]
    present = tr.present
    speeds = tr.speeds[:, probes]
    lc = _lane_changes_per_minute(tr.lane[:, probes], present[:, probes], tr.dt)
    ttc = min_time_to_collision(tr.x, tr.lane, tr.vx, probes)
    crashed = tr.crashed[:, probes].any(axis=0)
    return {
        "sle_l": float(np.nanmedian(sle_l)),
        "sle_o": float(np.nanmedian(sle_o)),
        "mean_speed": float(np.nanmean(speeds)),
        "lane_changes_per_vehicle_minute": float(np.nanmean(lc)),
        "min_ttc": float(np.min(ttc)),
        "crash_rate": float(np.mean(crashed)),
        "frames": int(tr.n_frames),
        "probe_sle_l": [float(v) for v in sle_l],
        "probe_sle_o": [float(v) for v in sle_o],
    }


# -- simulating ------------------------------------------------------------------------------
def _sim_config(protocol: Protocol) -> dict[str, Any]:
    return {"duration": protocol.duration, "policy_frequency": protocol.policy_frequency}


def simulate(params: DriverParams, protocol: Protocol, seeds: int) -> list:
    """Record episodes ``0 .. seeds-1`` of run seed ``protocol.seed`` with the probes carrying
    ``params``: one Trajectory per episode, in episode order.

    All episodes of a sample are one batch of the simulator (``num_envs = seeds``); an episode's
    start depends only on (run seed, episode index), so a sample's figures do not depend on how
    it is batched. An episode that ends early (the mission vehicle crashed) is kept as recorded.
    """
    from traffic import make_simulator

    seeds = int(seeds)
    sim = make_simulator(protocol.scenario, protocol.behavior(params), num_envs=seeds,
                         n_avs=protocol.n_avs, n_hvs=protocol.n_hvs, backend=protocol.backend,
                         seed=protocol.seed, record=True, **_sim_config(protocol))
    try:
        sim.reset(seed=protocol.seed)
        out: list = [None] * seeds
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


def run_sample(params: DriverParams, protocol: Protocol, seeds: int) -> list[dict[str, Any]]:
    """Simulate and score one parameter set: one row per seed (``seed`` = episode index k)."""
    return [{"seed": k, **score_trajectory(tr, protocol)} for k, tr in enumerate(simulate(params, protocol, seeds))]


def run_samples(params_list: Sequence[DriverParams], protocol: Protocol, seeds: int) -> list[list[dict[str, Any]]]:
    """``run_sample`` for each parameter set."""
    return [run_sample(p, protocol, seeds) for p in params_list]


def aggregate(rows: Sequence[Mapping[str, Any]]) -> dict[str, float]:
    """One sample's figures from its per-seed rows: ``sle_l`` / ``sle_o`` are medians over all
    probes of all seeds (pooled), the macroscopic figures means over seeds (``min_ttc``: the
    median of the per-seed minima, robust to one close call)."""
    pool_l = np.concatenate([np.asarray(r["probe_sle_l"], float) for r in rows])
    pool_o = np.concatenate([np.asarray(r["probe_sle_o"], float) for r in rows])
    return {
        "sle_l": float(np.nanmedian(pool_l)),
        "sle_o": float(np.nanmedian(pool_o)),
        "mean_speed": float(np.nanmean([r["mean_speed"] for r in rows])),
        "lane_changes_per_vehicle_minute": float(np.nanmean([r["lane_changes_per_vehicle_minute"] for r in rows])),
        "min_ttc": float(np.median([r["min_ttc"] for r in rows])),
        "crash_rate": float(np.mean([r["crash_rate"] for r in rows])),
    }
