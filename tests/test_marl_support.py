"""Hand-built TrafficStates for the marl tests (imported by the other test_marl_* files)."""

from __future__ import annotations

import numpy as np

from socialdrive.traffic.scenarios import default_layout
from socialdrive.traffic.state import TrafficState


def make_state(
    x,
    y,
    vx,
    is_av,
    is_mission=None,
    crashed=None,
    time=5.0,
    mission_done=False,
    mission_time=np.nan,
    scenario="merge",
    target_speed=None,
    lane=None,
) -> TrafficState:
    """One episode (B = 1) of N vehicles with the given per-vehicle lists."""
    x = np.asarray(x, dtype=float)[None]
    n = x.shape[1]
    y = np.asarray(y, dtype=float)[None]
    vx = np.asarray(vx, dtype=float)[None]
    is_av = np.asarray(is_av, dtype=bool)
    is_mission = np.zeros(n, bool) if is_mission is None else np.asarray(is_mission, dtype=bool)
    layout = default_layout(scenario)
    lane = np.rint(y / layout.lane_width).astype(np.int64) if lane is None else np.asarray(lane)[None]
    ts = np.where(is_av, vx[0], np.nan)[None] if target_speed is None else np.asarray(target_speed, float)[None]
    return TrafficState(
        x=x,
        y=y,
        vx=vx,
        vy=np.zeros_like(x),
        speed=np.abs(vx),
        heading=np.zeros_like(x),
        lane=lane,
        target_lane=lane.copy(),
        present=np.ones_like(x, dtype=bool),
        crashed=np.zeros_like(x, dtype=bool) if crashed is None else np.asarray(crashed, bool)[None],
        target_speed=ts,
        is_av=is_av,
        is_mission=is_mission,
        time=np.array([float(time)]),
        mission_done=np.array([bool(mission_done)]),
        mission_time=np.array([float(mission_time)]),
        episode=np.array([0]),
        layout=layout,
    )


def test_make_state_shapes():
    s = make_state([0, 10, 20], [0, 4, 8], [25, 20, 30], [True, False, False])
    assert s.x.shape == (1, 3) and s.lane.tolist() == [[0, 1, 2]] and s.n_avs == 1
