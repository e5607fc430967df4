"""Safety prioritizer (paper, section "Safety Prioritizer", Algorithms 2 and 3).

Safety score (Algorithm 2): for each candidate meta-action of agent i, predict the ego over
``n_steps`` planning steps of ``dt`` seconds under that action, every perceived vehicle at
constant velocity, and take the time-to-collision

    ttc(a) = min over perceived v of  min { t_k : boxes of ego(t_k | a) and v(t_k) overlap }

(``horizon = n_steps * dt`` when no collision is predicted). The action is unsafe when
``ttc(a) < safe_th``; ``safe_th = 0`` disables the prioritizer (no score is below 0).

Ego prediction uses the meta-action semantics of highway-env's ``MDPVehicle`` (the ones both
backends implement): FASTER / SLOWER move the target speed one step along ``target_speeds``,
LANE_LEFT / LANE_RIGHT move the target lane by one when that lane exists (else keep the lane),
IDLE keeps both. Its speed controller ``dv/dt = (v_target - v) / tau_acc`` integrates exactly to
``v(t) = v_t + (v0 - v_t) exp(-t / tau_acc)``; the lateral position approaches the target lane's
centre with the time constant ``tau_lat``.

Safe action (Algorithm 3): a proposed action that is safe is kept. Otherwise the unsafe actions
are removed and the choice is made among the rest, during training with the exploration policy
(epsilon-greedy on the safe set), during testing greedily on Q. When no action is safe, the one
with the highest score is returned.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from socialdrive.traffic.checks import check_choice, check_int
from socialdrive.traffic.controller import TAU_ACC
from socialdrive.traffic.scenarios import AV_TARGET_SPEEDS
from socialdrive.traffic.state import ACTIONS, FASTER, LANE_LEFT, LANE_RIGHT, SLOWER, TrafficState

from .velocity_map import VelocityMapConfig, in_perception

#: How the AVs' safety checks see each other (``prioritize_agents``): ``none``: Algorithm 2 as
#: written; ``sequential``: the AVs check in turn.
COORDINATION = ("none", "sequential")


@dataclass(frozen=True)
class SafetyConfig:
    """safe_th [s] (0 disables); n_steps planning steps of dt [s]; target_speeds [m/s] (the AVs'
    FASTER / SLOWER grid, ``traffic.scenarios.AV_TARGET_SPEEDS`` unless the scenario sets
    another); tau_acc, tau_lat [s] controller time constants (tau_acc: the simulators' speed
    controller, ``traffic.controller.TAU_ACC``); margin [m] added to the box half-sizes;
    r_unsafe: the reward stored with an unsafe (state, action) pair in training (Algorithm 3);
    coordination: the trainer's ``COORDINATION``."""

    safe_th: float = 1.5
    n_steps: int = 12
    dt: float = 0.25
    target_speeds: tuple[float, ...] = AV_TARGET_SPEEDS
    tau_acc: float = TAU_ACC
    tau_lat: float = 0.8
    margin: float = 0.0
    r_unsafe: float = -5.0
    coordination: str = "none"

    def __post_init__(self):
        if not self.safe_th >= 0:
            raise ValueError(f"safe_th={self.safe_th!r} must be >= 0 s (0 disables the prioritizer)")
        object.__setattr__(self, "n_steps", check_int("n_steps", self.n_steps, low=1))
        for name in ("dt", "tau_acc", "tau_lat"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}={getattr(self, name)!r} must be > 0 s")
        if self.safe_th > self.n_steps * self.dt:
            raise ValueError(
                f"safe_th={self.safe_th} s exceeds the planning horizon n_steps*dt="
                f"{self.n_steps * self.dt} s: every action would be unsafe"
            )
        check_choice("safety_coordination", self.coordination, COORDINATION)
        object.__setattr__(self, "target_speeds", tuple(float(v) for v in self.target_speeds))

    @property
    def horizon(self) -> float:
        return self.n_steps * self.dt

    def to_dict(self) -> dict:
        return asdict(self)


def predict_ego(state: TrafficState, agents, config: SafetyConfig):
    """Ego positions under each meta-action: x, y of shape (B, A, 5, K), K = n_steps."""
    agents = np.asarray(agents)
    lay = state.layout
    speeds = np.asarray(config.target_speeds)
    v = np.nan_to_num(state.speed[:, agents])  # (B, A)
    vt = state.target_speed[:, agents]
    vt = np.where(np.isnan(vt), v, vt)
    idx = np.abs(vt[..., None] - speeds).argmin(axis=-1)
    n_act = len(ACTIONS)
    tidx = np.repeat(idx[..., None], n_act, axis=-1)  # (B, A, 5)
    tidx[..., FASTER] = np.minimum(idx + 1, len(speeds) - 1)
    tidx[..., SLOWER] = np.maximum(idx - 1, 0)
    v_target = speeds[tidx]
    # Keep IDLE / lane actions at the current target speed even when it is off the grid of speeds.
    for a in range(n_act):
        if a not in (FASTER, SLOWER):
            v_target[..., a] = vt
    lane = np.where(state.target_lane[:, agents] >= 0, state.target_lane[:, agents], state.lane[:, agents])
    max_lane = np.where(state.is_mission[agents], lay.aux_lane, lay.lanes - 1)[None, :]
    tlane = np.repeat(lane[..., None], n_act, axis=-1).astype(float)
    tlane[..., LANE_LEFT] = np.where(lane - 1 >= 0, lane - 1, lane)
    tlane[..., LANE_RIGHT] = np.where(lane + 1 <= max_lane, lane + 1, lane)
    t = config.dt * np.arange(1, config.n_steps + 1)  # (K,)
    decay = np.exp(-t / config.tau_acc)
    v0 = v[..., None, None]
    dv = v_target[..., None] - v0  # (B, A, 5, 1)
    x = state.x[:, agents][..., None, None] + v_target[..., None] * t - dv * config.tau_acc * (1 - decay)
    y_goal = tlane[..., None] * lay.lane_width
    y0 = state.y[:, agents][..., None, None]
    y = y_goal + (y0 - y_goal) * np.exp(-t / config.tau_lat)
    return x, y


def safety_scores(
    state: TrafficState,
    config: SafetyConfig,
    perception: VelocityMapConfig = VelocityMapConfig(),
    agents=None,
    planned=None,
) -> np.ndarray:
    """Time-to-collision score [s] of every meta-action of every agent: (B, A, 5), in
    (0, horizon]; ``horizon`` when no collision is predicted within it.

    ``planned``: optional ``(vehicles (P,), x (B, P, K), y (B, P, K))``, predicted paths that
    replace the constant-velocity prediction of those vehicles (the AVs that already chose)."""
    agents = np.flatnonzero(state.is_av) if agents is None else np.asarray(agents)
    ex, ey = predict_ego(state, agents, config)  # (B, A, 5, K)
    t = config.dt * np.arange(1, config.n_steps + 1)
    ox = np.nan_to_num(state.x)[..., None] + np.nan_to_num(state.vx)[..., None] * t  # (B, N, K)
    oy = np.nan_to_num(state.y)[..., None] + np.nan_to_num(state.vy)[..., None] * t
    if planned is not None:
        idx, px, py = planned
        ox[:, idx], oy[:, idx] = px, py
    seen = in_perception(state, perception, agents)  # (B, A, N)
    hit = (np.abs(ex[:, :, :, None, :] - ox[:, None, None]) < state.length + 2 * config.margin) & (
        np.abs(ey[:, :, :, None, :] - oy[:, None, None]) < state.width + 2 * config.margin
    )
    hit &= seen[:, :, None, :, None]  # (B, A, 5, N, K)
    any_hit = hit.any(axis=3)  # (B, A, 5, K)
    first = np.where(any_hit.any(axis=-1), any_hit.argmax(axis=-1), config.n_steps - 1)
    return np.where(any_hit.any(axis=-1), t[first], config.horizon)


def prioritize_agents(
    state: TrafficState,
    proposed: np.ndarray,
    q_values: np.ndarray,
    config: SafetyConfig,
    perception: VelocityMapConfig = VelocityMapConfig(),
    agents=None,
    epsilon=0.0,
    rng: np.random.Generator | None = None,
    coordination: str = "none",
):
    """Algorithm 3 for every agent of every slot: proposed (B, A), q_values (B, A, 5) ->
    ``(actions, intervened, scores)`` of shapes (B, A), (B, A), (B, A, 5).

    ``coordination="none"``: Algorithm 2 as written, every other vehicle predicted at constant
    velocity. Two AVs that each see the other as a constant-velocity obstacle can pick the same
    escape (both LANE_LEFT) and collide. ``"sequential"``: the AVs decide in index order and each
    one's check predicts the AVs that already decided along their chosen meta-action (the
    intentions cooperative AVs can share; a priority order as in priority-based supervisors).
    ``epsilon``: scalar or (B, A) exploration rates on the safe set (0 at test time)."""
    check_choice("safety coordination", coordination, COORDINATION)
    agents = np.flatnonzero(state.is_av) if agents is None else np.asarray(agents)
    B, A = proposed.shape
    eps = np.broadcast_to(np.asarray(epsilon, dtype=float), (B, A))
    if coordination == "none":
        scores = safety_scores(state, config, perception, agents)
        actions, hit = prioritize(
            proposed.ravel(), q_values.reshape(B * A, 5), scores.reshape(B * A, 5), config.safe_th, eps.ravel(), rng
        )
        return actions.reshape(B, A), hit.reshape(B, A), scores
    actions = np.empty((B, A), dtype=np.int64)
    hit = np.zeros((B, A), dtype=bool)
    scores = np.empty((B, A, 5))
    ex, ey = predict_ego(state, agents, config)  # (B, A, 5, K)
    t = config.dt * np.arange(1, config.n_steps + 1)
    # A crashed AV is not steered by its action: keep its constant-velocity prediction.
    crashed = state.crashed[:, agents][..., None]
    cx = np.nan_to_num(state.x[:, agents])[..., None] + np.nan_to_num(state.vx[:, agents])[..., None] * t
    cy = np.nan_to_num(state.y[:, agents])[..., None] + np.nan_to_num(state.vy[:, agents])[..., None] * t
    rows = np.arange(B)[:, None]
    for a in range(A):
        k = np.arange(a)
        planned = (
            agents[:a],
            np.where(crashed[:, :a], cx[:, :a], ex[rows, k, actions[:, :a]]),
            np.where(crashed[:, :a], cy[:, :a], ey[rows, k, actions[:, :a]]),
        )
        scores[:, a] = safety_scores(state, config, perception, agents[a : a + 1], planned if a else None)[:, 0]
        actions[:, a], hit[:, a] = prioritize(
            proposed[:, a], q_values[:, a], scores[:, a], config.safe_th, eps[:, a], rng
        )
    return actions, hit, scores


def safe_mask(scores: np.ndarray, safe_th: float) -> np.ndarray:
    """(…, 5) bools: action is safe (score >= safe_th); all True when safe_th == 0."""
    return scores >= safe_th


def prioritize(
    proposed: np.ndarray,
    q_values: np.ndarray,
    scores: np.ndarray,
    safe_th: float,
    epsilon: float = 0.0,
    rng: np.random.Generator | None = None,
):
    """Algorithm 3 for a batch of agents.

    proposed: (M,) actions the policy chose; q_values, scores: (M, 5); epsilon: the exploration
    rate on the safe set (0 at test time: greedy among safe actions).
    Returns ``(actions, intervened)``: the executed actions and which proposals were unsafe
    (and so replaced; those pairs are stored with r_unsafe during training).

    >>> a, hit = prioritize(np.array([0]), np.array([[9., 1, 2, 3, 0]]), np.array([[0.5, 3, 3, 3, 3]]), 1.0)
    >>> a.tolist(), hit.tolist()
    ([3], [True])
    """
    proposed = np.asarray(proposed)
    m = np.arange(len(proposed))
    mask = safe_mask(scores, safe_th)
    intervened = ~mask[m, proposed]
    actions = proposed.copy()
    if not intervened.any():
        return actions, intervened
    any_safe = mask.any(axis=1)
    greedy = np.where(mask, q_values, -np.inf).argmax(axis=1)
    epsilon = np.broadcast_to(np.asarray(epsilon, dtype=float), proposed.shape)
    if (epsilon > 0).any():
        rng = rng or np.random.default_rng()
        u = rng.random(mask.shape) * mask  # a uniform pick among the safe actions
        random_safe = u.argmax(axis=1)
        explore = rng.random(len(proposed)) < epsilon
        greedy = np.where(explore, random_safe, greedy)
    fallback = scores.argmax(axis=1)
    choice = np.where(any_safe, greedy, fallback)
    actions[intervened] = choice[intervened]
    return actions, intervened
