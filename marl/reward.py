"""Decentralized social reward with SVO (paper, equations sympcoop, decentralizedreward, symreward,
missionreward).

For agent i (an AV), over the vehicles it perceives (HVs k, other AVs j):

    R_i   = cos(phi) r_i + sin(theta) sin(phi) [sum_j r^AV_ij + sum_j r^M_ij]      (cooperation)
                         + cos(theta) sin(phi) [sum_k r^HV_ik + sum_k r^M_ik]      (sympathy)
    r^HV_ik = W_k / d_ik^lambda  sum_m omega_m x_m(k)      r^AV_ij likewise with W_j
    r^M_ik  = w_k / d_ik^mu   if g(k) else 0

``r_i = sum_m omega_m x_m(i)`` is the ego's own utility from the same normalised metrics x_m:
``speed`` = (v - v_min) / (v_max - v_min) clipped to [0, 1] and ``crash`` = 1 on the policy step
at which the vehicle crashed. For the other vehicles (r^HV, r^AV) the speed metric is
``x_speed - social_speed_offset``: with the paper-literal offset 0 every perceived vehicle adds a
positive W x / d^lambda, so an altruistic agent is paid for driving close to fast traffic (a
pull toward small gaps); with offset 1 the metric is the speed deficit in [-1, 0], a vehicle at
``v_max`` adds nothing and a slowed one near the agent costs, the distance weight then reads
"the slowdowns I am close to (and likely caused) matter most". g(v) holds when v is the mission vehicle and its mission succeeded
within the last ``mission_window`` seconds. Distances d [m] are clamped below at ``d_min`` so a
vehicle touching the agent does not get an unbounded weight. When the ego itself is the mission
vehicle, its own accomplished mission adds ``mission_weight`` to r_i.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, asdict

import numpy as np

from traffic.state import TrafficState
from .velocity_map import VelocityMapConfig, in_perception

METRICS = ("speed", "crash")


@dataclass(frozen=True)
class SVOConfig:
    """phi: SVO angle [rad] (0 egoistic, pi/2 altruistic); theta: cooperation vs sympathy [rad]
    (pi/2 cooperation only, 0 sympathy only); lam, mu: distance exponents; w_hv, w_av: vehicle
    weights W; omega_speed, omega_crash: metric weights; mission_weight: w of the mission vehicle;
    mission_window [s]; speed_range [m/s]; d_min [m]; social_speed_offset: subtracted from the
    other vehicles' speed metric (0: the paper's level, 1: the speed deficit)."""

    phi: float = math.pi / 4
    theta: float = math.pi / 4
    lam: float = 1.0
    mu: float = 1.0
    w_hv: float = 10.0
    w_av: float = 10.0
    omega_speed: float = 1.0
    omega_crash: float = -5.0
    mission_weight: float = 100.0
    mission_window: float = 1.0
    speed_range: tuple[float, float] = (20.0, 30.0)
    d_min: float = 1.0
    social_speed_offset: float = 0.0

    def __post_init__(self):
        if not 0.0 <= self.phi <= math.pi / 2 + 1e-12:
            raise ValueError(f"phi={self.phi!r} must be in [0, pi/2] rad")
        if not 0.0 <= self.theta <= math.pi / 2 + 1e-12:
            raise ValueError(f"theta={self.theta!r} must be in [0, pi/2] rad")
        if not 0.0 <= self.social_speed_offset <= 1.0:
            raise ValueError(f"social_speed_offset={self.social_speed_offset!r} must be in [0, 1]")
        for name in ("lam", "mu", "mission_window"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name}={getattr(self, name)!r} must be >= 0")
        if not self.d_min > 0:
            raise ValueError(f"d_min={self.d_min!r} must be > 0 m")
        lo, hi = self.speed_range
        if not hi > lo:
            raise ValueError(f"speed_range={self.speed_range!r} must be (v_min, v_max) with v_max > v_min")
        object.__setattr__(self, "speed_range", (float(lo), float(hi)))

    def to_dict(self) -> dict:
        return asdict(self)


def vehicle_utility(prev: TrafficState, state: TrafficState, config: SVOConfig) -> np.ndarray:
    """sum_m omega_m x_m for every vehicle: (B, N)."""
    lo, hi = config.speed_range
    x_speed = np.clip((np.nan_to_num(state.speed) - lo) / (hi - lo), 0.0, 1.0)
    x_crash = (state.crashed & ~prev.crashed).astype(float)
    return config.omega_speed * x_speed + config.omega_crash * x_crash


def mission_accomplished(state: TrafficState, window: float) -> np.ndarray:
    """g(v) for every vehicle: (B, N) bools, the mission vehicle whose mission succeeded within
    the last ``window`` seconds."""
    recent = state.mission_done & (state.time - np.nan_to_num(state.mission_time, nan=-np.inf) <= window + 1e-9)
    return state.is_mission[None, :] & recent[:, None]


def svo_reward(prev: TrafficState, state: TrafficState, config: SVOConfig,
               perception: VelocityMapConfig = VelocityMapConfig(), agents=None,
               phi=None) -> dict[str, np.ndarray]:
    """Rewards of the AVs for the step prev -> state: a dict of (B, A) arrays ``total``, ``ego``
    (cos phi r_i), ``coop``, ``symp`` and the raw sums ``r_i``, ``R_av``, ``R_hv``.

    ``phi``: optional per-agent SVO angles (A,) (the SAA mode: only av_0 altruistic); default
    ``config.phi`` for all.

    >>> # see tests/test_marl_reward.py for constructed states
    """
    agents = np.flatnonzero(state.is_av) if agents is None else np.asarray(agents)
    A = len(agents)
    phi = np.full(A, config.phi) if phi is None else np.asarray(phi, dtype=float)
    u = vehicle_utility(prev, state, config)                              # (B, N), the ego's r_i
    u_other = u - config.omega_speed * config.social_speed_offset         # others' metric, offset
    g = mission_accomplished(state, config.mission_window)                # (B, N)
    seen = in_perception(state, perception, agents)                      # (B, A, N)
    d = np.hypot(state.x[:, None, :] - state.x[:, agents, None], state.y[:, None, :] - state.y[:, agents, None])
    d = np.maximum(np.nan_to_num(d, nan=np.inf), config.d_min)
    with np.errstate(divide="ignore", invalid="ignore"):
        per_vehicle = u_other[:, None, :] / d ** config.lam               # u / d^lambda
        mission = np.where(g[:, None, :], config.mission_weight / d ** config.mu, 0.0)
    is_av = state.is_av[None, None, :]
    R_av = np.where(seen & is_av, config.w_av * per_vehicle + mission, 0.0).sum(axis=2)
    R_hv = np.where(seen & ~is_av, config.w_hv * per_vehicle + mission, 0.0).sum(axis=2)
    r_i = u[:, agents] + np.where(g[:, agents], config.mission_weight, 0.0)
    ego = np.cos(phi)[None] * r_i
    coop = math.sin(config.theta) * np.sin(phi)[None] * R_av
    symp = math.cos(config.theta) * np.sin(phi)[None] * R_hv
    return {"total": ego + coop + symp, "ego": ego, "coop": coop, "symp": symp,
            "r_i": r_i, "R_av": R_av, "R_hv": R_hv}
