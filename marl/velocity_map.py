"""Multi-channel VelocityMap observation (paper, section "Observation Space", equation logmapping).

Each AV sees an ego-centred grid with five semantic channels:

0. ego attention: 1 on the ego vehicle's footprint;
1. HVs, 2. AVs (other than the ego), 3. the mission vehicle: each vehicle's footprint carries
   ``Z = 1 - beta * log(alpha * |v_rel|) * 1(|v_rel| - v0)``, clipped to [0, 1], with ``v_rel``
   its longitudinal speed relative to the ego (m/s). Vehicles moving like the ego read close to 1,
   vehicles much faster or slower fade towards 0;
4. road layout: 1 on the main lanes, 0.5 on the auxiliary lane (on-ramp / exit lane) where it
   exists, 0 off the road.

The grid: ``W`` cells along the road covering ``extent[0]`` metres, of which a share
``see_behind`` lies behind the ego; ``H`` cells across the road covering ``extent[1]`` metres,
centred on the ego. A single frame is (channels, H, W); ``FrameStack`` keeps the last ``frames``
of them -> (channels, frames, H, W), oldest first.

CPU default: 128 x 16 cells over 160 m x 24 m (1.25 m x 1.5 m per cell). A vehicle (5 m x 2 m)
covers 4 x 1-2 cells, a lane (4 m) 2-3 cells, so every vehicle, its lane and a gap of one car
length stay distinguishable; +-12 m across reaches every lane of the 3-lane road plus the
auxiliary lane from any lane. The paper's 512 x 64 has 16 times the cells and costs ~13x the
forward time on a CPU (see ``socialdrive bench marl``) for no information the policy needs here.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from socialdrive.traffic.state import TrafficState

CHANNELS = ("ego", "hv", "av", "mission", "road")


@dataclass(frozen=True)
class VelocityMapConfig:
    """alpha, beta: dimensionless; v0: speed threshold [m/s]; extent: (along, across) [m];
    resolution: (W, H) cells (along, across); see_behind: share of ``extent[0]`` behind the ego;
    frames: how many frames a stack holds."""

    alpha: float = 1.0
    beta: float = 0.3
    v0: float = 1.0
    extent: tuple[float, float] = (160.0, 24.0)
    resolution: tuple[int, int] = (128, 16)
    see_behind: float = 0.25
    frames: int = 10

    def __post_init__(self):
        for name in ("alpha", "beta"):
            if not getattr(self, name) > 0:
                raise ValueError(f"velocity map {name}={getattr(self, name)!r} must be > 0")
        if not self.v0 >= 0:
            raise ValueError(f"velocity map v0={self.v0!r} must be >= 0 m/s")
        if len(self.extent) != 2 or not all(e > 0 for e in self.extent):
            raise ValueError(f"velocity map extent={self.extent!r} must be two lengths > 0 m (along, across)")
        if len(self.resolution) != 2 or not all(int(r) == r and r >= 2 for r in self.resolution):
            raise ValueError(f"velocity map resolution={self.resolution!r} must be two integers >= 2 (W, H)")
        if not 0.0 <= self.see_behind < 1.0:
            raise ValueError(f"velocity map see_behind={self.see_behind!r} must be in [0, 1)")
        if int(self.frames) != self.frames or self.frames < 1:
            raise ValueError(f"velocity map frames={self.frames!r} must be an integer >= 1")
        object.__setattr__(self, "extent", tuple(float(e) for e in self.extent))
        object.__setattr__(self, "resolution", tuple(int(r) for r in self.resolution))

    @property
    def shape(self) -> tuple[int, int, int, int]:
        """(channels, frames, H, W)."""
        return (len(CHANNELS), self.frames, self.resolution[1], self.resolution[0])

    def to_dict(self) -> dict:
        return asdict(self)


def speed_to_pixel(v_rel, alpha: float = 1.0, beta: float = 0.3, v0: float = 1.0) -> np.ndarray:
    """Z = 1 - beta log(alpha |v_rel|) 1(|v_rel| - v0), clipped to [0, 1] (equation logmapping).

    >>> speed_to_pixel([0.0, 1.0, np.e], alpha=1.0, beta=0.5, v0=1.0).round(3).tolist()
    [1.0, 1.0, 0.5]
    """
    v = np.abs(np.asarray(v_rel, dtype=float))
    step = (v - v0) >= 0  # Heaviside 1(.) with 1(0) = 1; below v0 the log term is off
    with np.errstate(divide="ignore"):
        log_term = np.where(step, np.log(np.maximum(alpha * v, 1e-12)), 0.0)
    return np.clip(1.0 - beta * log_term, 0.0, 1.0)


def in_perception(state: TrafficState, config: VelocityMapConfig, agents=None) -> np.ndarray:
    """(B, A, N) bools: vehicle n is present and its centre lies inside agent a's grid (the
    perception range), excluding the agent itself. ``agents``: vehicle indices (default the AVs)."""
    agents = np.flatnonzero(state.is_av) if agents is None else np.asarray(agents)
    dx = state.x[:, None, :] - state.x[:, agents, None]
    dy = state.y[:, None, :] - state.y[:, agents, None]
    along, across = config.extent
    behind = along * config.see_behind
    inside = (dx >= -behind) & (dx <= along - behind) & (np.abs(dy) <= across / 2)
    inside &= state.present[:, None, :]
    inside[:, np.arange(len(agents)), agents] = False
    return inside


def _intervals(lo, hi, origin, cell, n):
    """(..., n) bools: cell k (covering [origin + k cell, origin + (k+1) cell)) overlaps [lo, hi]."""
    edges = origin + cell * np.arange(n)
    return (edges + cell > lo[..., None]) & (edges < hi[..., None])


def render(state: TrafficState, config: VelocityMapConfig = VelocityMapConfig(), agents=None) -> np.ndarray:
    """One VelocityMap frame per (episode, agent): float32 (B, A, channels, H, W).

    Rows run across the road (row 0 is the left edge, lane 0 side), columns along it (column 0
    the rear edge). Absent vehicles and the ego itself (outside channel 0) are not drawn.
    """
    agents = np.flatnonzero(state.is_av) if agents is None else np.asarray(agents)
    B, A = state.num_envs, len(agents)
    W, H = config.resolution
    along, across = config.extent
    cw, ch = along / W, across / H
    x0 = -along * config.see_behind  # relative x of the grid's rear edge
    y0 = -across / 2
    ex, ey = state.x[:, agents], state.y[:, agents]  # (B, A)
    dx = state.x[:, None, :] - ex[..., None]  # (B, A, N)
    dy = state.y[:, None, :] - ey[..., None]
    half_l, half_w = state.length / 2, state.width / 2
    cols = _intervals(dx - half_l, dx + half_l, x0, cw, W)  # (B, A, N, W)
    rows = _intervals(dy - half_w, dy + half_w, y0, ch, H)  # (B, A, N, H)
    ego_speed = state.vx[:, agents]
    # float32 before the max: rounding is monotone, so the max of rounded values is the rounded max
    z = speed_to_pixel(state.vx[:, None, :] - ego_speed[..., None], config.alpha, config.beta, config.v0).astype(
        np.float32
    )
    not_self = np.ones((A, state.n_vehicles), dtype=bool)
    not_self[np.arange(A), agents] = False
    seen = state.present[:, None, :] & not_self[None]  # (B, A, N)
    out = np.zeros((B, A, len(CHANNELS), H, W), dtype=np.float32)
    own = np.arange(A)
    out[:, :, 0] = rows[:, own, agents][..., :, None] & cols[:, own, agents][..., None, :]
    # One vehicle at a time, (B, A, H, W) each, only those some agent sees on its grid: a max over
    # footprints without the (B, A, N, H, W) array of all of them.
    on_grid = seen & rows.any(axis=-1) & cols.any(axis=-1)  # (B, A, N)
    channels = [
        [c for c, kind in ((1, not state.is_av[n]), (2, state.is_av[n]), (3, state.is_mission[n])) if kind]
        for n in range(state.n_vehicles)
    ]
    for n in np.flatnonzero(on_grid.any(axis=(0, 1))):
        val = np.where(on_grid[:, :, n], z[:, :, n], np.float32(0.0))[..., None, None]
        fp = np.where(rows[:, :, n, :, None] & cols[:, :, n, None, :], val, np.float32(0.0))
        for c in channels[n]:
            np.maximum(out[:, :, c], fp, out=out[:, :, c])
    out[:, :, 4] = _road(state, config, ex, ey, x0, y0, cw, ch)
    return out


def _road(state, config, ex, ey, x0, y0, cw, ch):
    """Road-layout channel (B, A, H, W): 1 / 0.5 on cells whose centre is on a main / the auxiliary
    lane where that lane exists, else 0."""
    lay = state.layout
    W, H = config.resolution
    cx = ex[..., None] + x0 + cw * (np.arange(W) + 0.5)  # (B, A, W) absolute x of column centres
    cy = ey[..., None] + y0 + ch * (np.arange(H) + 0.5)  # (B, A, H)
    lane_of_row = np.floor(cy / lay.lane_width + 0.5)  # lane index whose band holds the row
    main_row = (lane_of_row >= 0) & (lane_of_row <= lay.lanes - 1)
    main_col = (cx >= 0) & (cx <= lay.length)
    aux_row = lane_of_row == lay.aux_lane
    aux_x0, aux_x1 = lay.kind.aux_extent(lay)
    aux_col = (cx >= aux_x0) & (cx <= aux_x1)
    main = main_row[..., :, None] & main_col[..., None, :]
    aux = aux_row[..., :, None] & aux_col[..., None, :]
    return np.where(main, 1.0, np.where(aux, 0.5, 0.0)).astype(np.float32)


def kinematic_features(
    state: TrafficState, config: VelocityMapConfig = VelocityMapConfig(), agents=None, k_nearest: int = 8
) -> np.ndarray:
    """Kinematic features for the MLP baseline: float32 (B, A, 1 + k_nearest, 7).

    Row 0 is the ego (x / length of the road, lane centre offset, vx/30, vy/30, 1, is_mission,
    lane / lanes); rows 1.. the k nearest perceived vehicles sorted by distance:
    (dx / extent_along, dy / extent_across, dvx/30, dvy/30, is_av, is_mission, 1); absent rows 0.
    """
    agents = np.flatnonzero(state.is_av) if agents is None else np.asarray(agents)
    B, A = state.num_envs, len(agents)
    seen = in_perception(state, config, agents)
    dx = state.x[:, None, :] - state.x[:, agents, None]
    dy = state.y[:, None, :] - state.y[:, agents, None]
    dist = np.where(seen, np.hypot(dx, dy), np.inf)
    order = np.argsort(dist, axis=2, kind="stable")[..., :k_nearest]  # (B, A, k)
    take = lambda a: np.take_along_axis(a, order, axis=2)  # noqa: E731
    feat = np.zeros((B, A, 1 + k_nearest, 7), dtype=np.float32)
    lay = state.layout
    feat[:, :, 0, 0] = state.x[:, agents] / lay.length
    feat[:, :, 0, 1] = (state.y[:, agents] - np.clip(state.lane[:, agents], 0, None) * lay.lane_width) / lay.lane_width
    feat[:, :, 0, 2] = state.vx[:, agents] / 30.0
    feat[:, :, 0, 3] = state.vy[:, agents] / 30.0
    feat[:, :, 0, 4] = 1.0
    feat[:, :, 0, 5] = state.is_mission[agents][None, :]
    feat[:, :, 0, 6] = state.lane[:, agents] / max(lay.lanes, 1)
    ok = take(seen)
    dvx = state.vx[:, None, :] - state.vx[:, agents, None]
    dvy = state.vy[:, None, :] - state.vy[:, agents, None]
    n = order.shape[-1]
    cols = [
        dx / config.extent[0],
        dy / config.extent[1],
        dvx / 30.0,
        dvy / 30.0,
        np.broadcast_to(state.is_av, dist.shape).astype(float),
        np.broadcast_to(state.is_mission, dist.shape).astype(float),
    ]
    for c, v in enumerate(cols):
        feat[:, :, 1 : 1 + n, c] = np.where(ok, take(v), 0.0)
    feat[:, :, 1 : 1 + n, 6] = ok
    return feat


class FrameStack:
    """The last ``frames`` VelocityMap frames per (episode, agent), oldest first, zeros before the
    episode's first frame. ``push(frame)`` with frame (B, A, C, H, W) returns (B, A, C, F, H, W)."""

    def __init__(self, num_envs: int, n_agents: int, config: VelocityMapConfig):
        c, f, h, w = config.shape
        self.stack = np.zeros((num_envs, n_agents, c, f, h, w), dtype=np.float32)

    def reset(self, slots=None) -> None:
        if slots is None:
            self.stack[:] = 0.0
        else:
            self.stack[np.asarray(slots)] = 0.0

    def push(self, frame: np.ndarray) -> np.ndarray:
        self.stack[:, :, :, :-1] = self.stack[:, :, :, 1:]
        self.stack[:, :, :, -1] = frame
        return self.stack
