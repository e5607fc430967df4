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

Options for the authors' reward (``AUTHORS_REWARD``, the default of the ``paper`` profiles; the
mapping is written out in ``marl/README.md``): ``lane_bonus`` adds omega_lane x_lane to r_i (x_lane
= 1 on the rightmost main lane, the authors' "desired lane"); ``mission_signal="decision"``
makes g(v) hold for ``mission_window`` seconds after the mission vehicle's decision (its target
lane on the goal's side) instead of after its completed mission; ``social_scope="all"`` sums the
cooperation and sympathy terms over every present vehicle (the ego included) with W divided by
their number, i.e. W times the mean (with lam = mu = 0 the authors' "mean speed of all
vehicles"); ``normalize`` maps R_i affinely from its range [R_min, R_max] (crash, nothing else;
top speed, lane, everybody at top speed, mission) onto [0, 1], as the authors' ``lmap``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from socialdrive.traffic.state import TrafficState

from .velocity_map import VelocityMapConfig, in_perception

METRICS = ("speed", "crash")
MISSION_SIGNALS = ("completed", "decision")
SOCIAL_SCOPES = ("perceived", "all")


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
    lane_bonus: float = 0.0
    mission_signal: str = "completed"  # "completed" | "decision" (the authors')
    social_scope: str = "perceived"  # "perceived" | "all" (W times the mean over every vehicle)
    normalize: bool = False

    def __post_init__(self):
        if self.mission_signal not in MISSION_SIGNALS:
            raise ValueError(f"mission_signal={self.mission_signal!r}; accepted: {', '.join(MISSION_SIGNALS)}")
        if self.social_scope not in SOCIAL_SCOPES:
            raise ValueError(f"social_scope={self.social_scope!r}; accepted: {', '.join(SOCIAL_SCOPES)}")
        if self.normalize and not (
            self.social_scope == "all" and self.lam == 0 and self.mu == 0 and self.social_speed_offset == 0
        ):
            raise ValueError(
                "normalize=True needs a bounded reward: social_scope='all', lam=0, mu=0 and social_speed_offset=0"
            )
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


#: The authors' reward (their rl-agents merge configs: own speed 1, lane bonus 0.3, 4 x the mean
#: speed of all vehicles for altruists, 5 for 3 steps after the merge decision, -10 per crash,
#: speeds over 15-35 m/s, the total mapped onto [0, 1]) in the chapter's terms at phi = theta =
#: pi/4 (cos phi = sin phi = sin theta = cos theta = 1/sqrt 2): omega_speed = sqrt 2 (cos phi
#: omega_speed = 1), lane_bonus = 0.3 sqrt 2, W_av = W_hv = 4 sqrt 2 over the mean of every
#: vehicle (sin phi sin theta W omega_speed = 4: 4 x the mean speed metric), lam = mu = 0,
#: w_m = 10 (sin phi cos theta w_m = 5) on the decision, for 3 s. One change: the crash weight is
#: -15 sqrt 2 (cos phi omega_crash = -15), not -10, so that a crash costs at least the mission
#: bonus an agent can collect (3 x 5 = 15). An egoist (phi = 0) gets sqrt 2 (x_speed + 0.3 x_lane
#: - 15 x_crash): the authors' egoist reward up to the scale (normalised away) and that crash weight.
AUTHORS_REWARD = {
    "phi": math.pi / 4,
    "theta": math.pi / 4,
    "lam": 0.0,
    "mu": 0.0,
    "w_hv": 4.0 * math.sqrt(2.0),
    "w_av": 4.0 * math.sqrt(2.0),
    "omega_speed": math.sqrt(2.0),
    "omega_crash": -15.0 * math.sqrt(2.0),
    "mission_weight": 10.0,
    "mission_window": 3.0,
    "speed_range": (15.0, 35.0),
    "lane_bonus": 0.3 * math.sqrt(2.0),
    "mission_signal": "decision",
    "social_scope": "all",
    "normalize": True,
}


def vehicle_utility(prev: TrafficState, state: TrafficState, config: SVOConfig) -> np.ndarray:
    """sum_m omega_m x_m for every vehicle: (B, N)."""
    lo, hi = config.speed_range
    x_speed = np.clip((np.nan_to_num(state.speed) - lo) / (hi - lo), 0.0, 1.0)
    x_crash = (state.crashed & ~prev.crashed).astype(float)
    return config.omega_speed * x_speed + config.omega_crash * x_crash


def mission_accomplished(state: TrafficState, window: float, signal: str = "completed") -> np.ndarray:
    """g(v) for every vehicle: (B, N) bools, the mission vehicle whose mission succeeded within
    the last ``window`` seconds (``signal="completed"``), or whose decision was taken less than
    ``window`` seconds ago (``"decision"``: with a 1 s policy step and window 3 s, the 3 policy
    steps from the one of the decision on, as the authors' counter)."""
    if signal == "decision":
        t_dec = state.mission_decision_time
        if t_dec is None:
            recent = np.zeros(state.num_envs, dtype=bool)
        else:
            since = state.time - np.nan_to_num(t_dec, nan=np.inf)
            recent = (since >= -1e-9) & (since < window - 1e-9)
    else:
        recent = state.mission_done & (state.time - np.nan_to_num(state.mission_time, nan=-np.inf) <= window + 1e-9)
    return state.is_mission[None, :] & recent[:, None]


def on_desired_lane(state: TrafficState) -> np.ndarray:
    """x_lane for every vehicle: (B, N) 1.0 on the rightmost main lane (the authors' desired lane)."""
    return (state.lane == state.layout.lanes - 1).astype(float)


def reward_bounds(config: SVOConfig, phi: np.ndarray, av_share: float) -> tuple[np.ndarray, np.ndarray]:
    """(R_min, R_max) per agent of a bounded reward (``social_scope="all"``, lam = mu = 0): the
    worst is the ego's crash with nobody moving (speeds at ``v_min``), the best the ego at top
    speed on its lane, every vehicle at top speed and the mission term. ``av_share``: the AVs'
    share of the vehicles (the mean's split between the cooperation and sympathy sums)."""
    cos_phi, sin_phi = np.cos(phi), np.sin(phi)
    st, ct = math.sin(config.theta), math.cos(config.theta)
    low = cos_phi * min(config.omega_crash, 0.0)
    social = config.omega_speed * (st * config.w_av * av_share + ct * config.w_hv * (1.0 - av_share))
    high = cos_phi * (config.omega_speed + max(config.lane_bonus, 0.0)) + sin_phi * (
        social + ct * config.mission_weight
    )
    return low, high


def svo_reward(
    prev: TrafficState,
    state: TrafficState,
    config: SVOConfig,
    perception: VelocityMapConfig = VelocityMapConfig(),
    agents=None,
    phi=None,
) -> dict[str, np.ndarray]:
    """Rewards of the AVs for the step prev -> state: a dict of (B, A) arrays ``total``, ``ego``
    (cos phi r_i), ``coop``, ``symp`` and the raw sums ``r_i``, ``R_av``, ``R_hv``.

    ``phi``: optional per-agent SVO angles (A,) (the SAA mode: only av_0 altruistic); default
    ``config.phi`` for all.

    >>> # see tests/test_marl_reward.py for constructed states
    """
    agents = np.flatnonzero(state.is_av) if agents is None else np.asarray(agents)
    A = len(agents)
    phi = np.full(A, config.phi) if phi is None else np.asarray(phi, dtype=float)
    u = vehicle_utility(prev, state, config)  # (B, N), the ego's r_i
    u_other = u - config.omega_speed * config.social_speed_offset  # others' metric, offset
    g = mission_accomplished(state, config.mission_window, config.mission_signal)  # (B, N)
    d = np.hypot(state.x[:, None, :] - state.x[:, agents, None], state.y[:, None, :] - state.y[:, agents, None])
    d = np.maximum(np.nan_to_num(d, nan=np.inf), config.d_min)
    if config.social_scope == "all":
        # Every present vehicle, the ego too, each with W / N: W times the mean of the speed metric
        # (the authors' "mean speed of all vehicles"; a crash shows there as a speed drop).
        seen = np.broadcast_to(state.present[:, None, :], (state.num_envs, A, state.n_vehicles))
        share = 1.0 / np.maximum(state.present.sum(axis=1), 1)[:, None, None]
        lo, hi = config.speed_range
        u_other = config.omega_speed * np.clip((np.nan_to_num(state.speed) - lo) / (hi - lo), 0.0, 1.0)
    else:
        seen = in_perception(state, perception, agents)  # (B, A, N)
        share = 1.0
    with np.errstate(divide="ignore", invalid="ignore"):
        per_vehicle = share * u_other[:, None, :] / d**config.lam  # (W / N) u / d^lambda
        mission = np.where(g[:, None, :], config.mission_weight / d**config.mu, 0.0)
    is_av = state.is_av[None, None, :]
    R_av = np.where(seen & is_av, config.w_av * per_vehicle + mission, 0.0).sum(axis=2)
    R_hv = np.where(seen & ~is_av, config.w_hv * per_vehicle + mission, 0.0).sum(axis=2)
    r_i = u[:, agents] + np.where(g[:, agents], config.mission_weight, 0.0)
    if config.lane_bonus:
        r_i = r_i + config.lane_bonus * on_desired_lane(state)[:, agents]
    ego = np.cos(phi)[None] * r_i
    coop = math.sin(config.theta) * np.sin(phi)[None] * R_av
    symp = math.cos(config.theta) * np.sin(phi)[None] * R_hv
    total = ego + coop + symp
    if config.normalize:
        low, high = reward_bounds(config, phi, float(state.is_av.mean()))
        total = (total - low[None]) / (high - low)[None]
    return {"total": total, "ego": ego, "coop": coop, "symp": symp, "r_i": r_i, "R_av": R_av, "R_hv": R_hv}
