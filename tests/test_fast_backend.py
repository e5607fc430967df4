"""The fast backend on its own: interface, auto-reset, determinism, mechanics, bad input.

Agreement with the highway backend is in tests/test_validate_backends.py.
"""

from fractions import Fraction

import numpy as np
import pytest

from socialdrive.traffic import make_simulator
from socialdrive.traffic.fast import FastSimulator
from socialdrive.traffic.fast import kernels as K
from socialdrive.traffic.scenarios import AV_TARGET_SPEEDS as TARGET_SPEEDS
from socialdrive.traffic.state import FASTER, IDLE, LANE_LEFT, SLOWER, TrafficState
from socialdrive.traffic.trajectory import Trajectory

SHORT = dict(duration=3)


def test_reset_and_step_shapes():
    sim = FastSimulator("merge", "moderate", num_envs=3, n_avs=2, n_hvs=5, seed=1, **SHORT)
    state = sim.reset()
    assert isinstance(state, TrafficState)
    assert state.x.shape == (3, 7) and state.is_av.tolist() == [True, True] + [False] * 5
    assert state.is_mission.sum() == 1 and state.is_mission[2]  # the mission HV is vehicle n_avs
    assert state.episode.tolist() == [0, 1, 2]
    assert np.all(state.present) and not state.crashed.any()
    assert np.isnan(state.target_speed[:, 2:]).all() and np.isin(state.target_speed[:, :2], TARGET_SPEEDS).all()
    state, info = sim.step(np.full((3, 2), IDLE))
    assert state.time.tolist() == [1.0, 1.0, 1.0]
    assert info.terminated.shape == (3,) and info.truncated.shape == (3,)
    assert sim.policy_dt == 1.0 and sim.n_vehicles == 7 and sim.layout.scenario == "merge"


def test_every_array_of_the_running_episodes_is_a_field_of_the_state():
    """The simulator holds no loose (B, ...) array: they are the fields of its ``FastState``, which
    allocates them and resets a slot from one list; the static ``FastRoad`` is read-only."""
    from dataclasses import fields

    from socialdrive.traffic.fast.state import FastState

    B = 7  # unlike any other leading size here (vehicles, target speeds)
    sim = FastSimulator("merge", "moderate", num_envs=B, n_avs=2, n_hvs=5, seed=1, **SHORT)
    sim.reset()
    sim.step(np.full((B, 2), FASTER))
    assert [k for k, v in vars(sim).items() if isinstance(v, np.ndarray) and v.shape[:1] == (B,)] == []
    fresh = FastState.allocate(B, sim.road)
    sim.state.clear_slot(3)
    for f in fields(FastState):
        got, want = getattr(sim.state, f.name), getattr(fresh, f.name)
        assert got.shape == want.shape and got.dtype == want.dtype, f.name
        slot = np.s_[:, 3] if f.name == "params" else np.s_[3]
        np.testing.assert_array_equal(got[slot], want[slot], err_msg=f.name)
    with pytest.raises(ValueError, match="read-only"):
        sim.road.lane_y[0] = 1.0


def test_make_simulator_builds_the_fast_backend():
    sim = make_simulator("exit", "aggressive", num_envs=2, n_avs=1, n_hvs=4, backend="fast", seed=0, **SHORT)
    assert isinstance(sim, FastSimulator)
    assert sim.reset().x.shape == (2, 5)


def test_auto_reset_takes_the_next_episode_and_reports_metrics():
    sim = FastSimulator("exit", "moderate", num_envs=2, n_avs=1, n_hvs=4, seed=3, record=True, duration=2)
    sim.reset()
    _, info = sim.step(None)
    assert not (info.terminated | info.truncated).any()
    assert info.episode_metrics == [None, None]
    state, info = sim.step(None)
    assert info.truncated.all()
    assert state.episode.tolist() == [2, 3] and state.time.tolist() == [0.0, 0.0]
    for b in range(2):
        m = info.episode_metrics[b]
        assert {"crashed", "mission_failed", "distance_travelled_av", "mean_speed_hv", "lane_changes"} <= set(m)
        traj = info.trajectories[b]
        assert isinstance(traj, Trajectory) and traj.n_frames == 3 and traj.dt == 1.0
        assert traj.meta["episode"] == b and info.final_state[b].time.tolist() == [2.0]


def _run(num_envs, episodes, seed=5, scenario="merge", behavior="aggressive", n_avs=2, actions=None):
    """Trajectories of episodes 0..episodes-1, whatever slots they ran in."""
    sim = FastSimulator(scenario, behavior, num_envs=num_envs, n_avs=n_avs, n_hvs=8, seed=seed, record=True, **SHORT)
    sim.reset()
    out = {}
    rng = np.random.default_rng(0)
    while len([k for k in out if k < episodes]) < episodes:
        a = None if actions is None else rng.integers(0, 5, size=(num_envs, n_avs))
        _, info = sim.step(a)
        for b, tr in enumerate(info.trajectories):
            if tr is not None:
                out[int(info.final_state[b].episode[0])] = tr
    return out


def test_same_seed_same_trajectory():
    a, b = _run(2, 2), _run(2, 2)
    for k in (0, 1):
        np.testing.assert_array_equal(a[k].x, b[k].x)
        np.testing.assert_array_equal(a[k].y, b[k].y)
        assert a[k].mission_status == b[k].mission_status
    other = _run(2, 2, seed=6)
    assert not np.array_equal(a[0].x, other[0].x)


def test_episode_outcome_does_not_depend_on_batch_size_or_slot():
    alone = _run(1, 3)  # episodes 0, 1, 2 one after the other in slot 0
    batch = _run(2, 3)  # episode 2 runs in whichever slot ended first
    wide = _run(4, 3)  # episode 2 in slot 2
    for k in range(3):
        for other in (batch, wide):
            np.testing.assert_array_equal(alone[k].x, other[k].x)
            np.testing.assert_array_equal(alone[k].crashed, other[k].crashed)
            assert alone[k].mission_status == other[k].mission_status


def test_free_road_acceleration_is_euler_of_idm():
    """A lone HV (the exit's mission vehicle on lane 0, nobody to change lanes for) integrates
    dv/dt = a_max (1 - (v/v0)^delta) with explicit Euler at 15 Hz."""
    sim = FastSimulator("exit", "moderate", n_avs=0, n_hvs=1, seed=0, lanes=1, duration=6)
    state = sim.reset()
    v = float(state.speed[0, 0])
    p = sim.presets["moderate"]
    for _ in range(5):
        state, _ = sim.step(None)
        for _ in range(15):
            v += p.max_accel * (1 - (v / p.desired_speed) ** p.accel_exponent) / 15
        assert state.speed[0, 0] == pytest.approx(v, abs=1e-9)
        assert state.y[0, 0] == 0.0 and state.lane[0, 0] == 0


def test_av_meta_actions_and_lane_change():
    sim = FastSimulator("exit", "moderate", n_avs=1, n_hvs=1, seed=2, duration=10)
    state = sim.reset()
    lane0 = int(state.lane[0, 0])
    action = LANE_LEFT if lane0 > 0 else 2  # toward a lane that exists
    state, _ = sim.step(np.array([[action]]))
    assert state.target_lane[0, 0] == lane0 + (-1 if action == LANE_LEFT else 1)
    for _ in range(4):
        state, _ = sim.step(np.array([[IDLE]]))
    assert state.lane[0, 0] == state.target_lane[0, 0]
    assert abs(state.y[0, 0] - state.lane[0, 0] * sim.layout.lane_width) < 0.2  # settled on the centre line

    def index(speed):  # MDPVehicle.speed_to_index on the default grid 20, 25, 30 m/s
        return int(np.clip(np.round((speed - 20) / 5), 0, 2))

    v = float(state.speed[0, 0])
    state, _ = sim.step(np.array([[FASTER]]))
    assert state.target_speed[0, 0] == TARGET_SPEEDS[min(index(v) + 1, 2)] == 30.0
    # SLOWER: one step below the grid speed closest to the current speed, down to the grid's floor
    for want in (25.0, 20.0, 20.0):
        v = float(state.speed[0, 0])
        state, _ = sim.step(np.array([[SLOWER]]))
        assert state.target_speed[0, 0] == TARGET_SPEEDS[max(index(v) - 1, 0)] == want, (v, state.target_speed)


def test_av_target_speeds_option_lets_an_av_stop():
    """With the default grid SLOWER never goes below 20 m/s; with 0..30 m/s it reaches a stop."""
    for grid, floor in (((20, 25, 30), 20.0), ((0, 5, 10, 15, 20, 25, 30), 0.0)):
        sim = FastSimulator("exit", "moderate", n_avs=1, n_hvs=1, seed=3, duration=12, lanes=1, av_target_speeds=grid)
        state = sim.reset()
        for _ in range(10):
            state, _ = sim.step(np.array([[SLOWER]]))
        assert state.target_speed[0, 0] == floor
        assert abs(state.speed[0, 0] - floor) < 0.5


@pytest.mark.parametrize("bad", [(20,), (30, 25, 20), (0, 5, 20), (-5, 0, 5), ("a", "b"), (0, 50), "123"])
def test_av_target_speeds_rejects_bad_grids(bad):
    with pytest.raises(ValueError, match="av_target_speeds"):
        FastSimulator("merge", "moderate", n_avs=1, n_hvs=1, av_target_speeds=bad)


def test_crashed_vehicles_brake_to_a_stop():
    """Two vehicles placed on top of each other crash and then lose speed as v (1 - dt)^k."""
    sim = FastSimulator("exit", "moderate", n_avs=0, n_hvs=2, seed=0, lanes=1, duration=3)
    sim.reset()
    s = sim.state
    s.x[0, 1] = s.x[0, 0] + 1.0
    v0 = s.speed[0, :2].copy()
    sim._act(True)
    sim._integrate()
    sim._collide()
    assert s.crashed[0, :2].all()
    v1 = s.speed[0, :2].copy()
    sim._act(True)
    sim._integrate()
    np.testing.assert_allclose(s.speed[0, :2], v1 * (1 - 1 / 15), rtol=1e-12)
    assert np.all(v1 != v0)


def test_merge_succeeds_in_conservative_traffic():
    """The README's HV-only figure for merge among conservative HVs: the mission vehicle merges in
    97 % of 100 episodes (seed 0; 95 % CI [.92, .99]). Measured on this setting: 97 of 100 for
    seed 0 (3 crashes), 97-97.5 % over 200 episodes of each of seeds 0-2, every one of episodes
    0-7; asserted with the CI's lower bound as the margin."""
    from socialdrive.traffic.av_policies import run_episodes

    # A moderate mission driver: a conservative one (acc_max 1 m/s^2) rarely reaches the gap in 20 s.
    sim = FastSimulator("merge", "conservative", num_envs=50, n_avs=0, n_hvs=18, seed=0, mission_behavior="moderate")
    done = run_episodes(sim, 100)
    assert len(done) == 100
    success = np.mean([m["mission_success"] for m in done])
    assert success >= 0.92, success
    assert all(m["mission_success"] for m in done[:8])
    assert np.mean([m["crashed"] for m in done]) <= 0.05


def test_fma_is_a_single_rounding():
    rng = np.random.default_rng(0)
    a, b, c = rng.normal(size=(3, 2000)) * np.exp(rng.normal(size=(3, 2000)))
    got = K.fma(a, b, c)
    want = np.array([float(Fraction(x) * Fraction(y) + Fraction(z)) for x, y, z in zip(a, b, c)])
    np.testing.assert_array_equal(got, want)


def test_rectangle_test_matches_highway_env():
    from highway_env import utils

    rng = np.random.default_rng(1)
    m = 400
    xa, ya, ha = rng.uniform(0, 5, m), rng.uniform(-2, 2, m), rng.normal(0, 0.3, m)
    xb, yb, hb = xa + rng.uniform(-7, 7, m), ya + rng.uniform(-4, 4, m), rng.normal(0, 0.3, m)
    va, vb, dt = rng.uniform(0, 30, m), rng.uniform(0, 30, m), 1 / 15

    def car(x, y, h, v):
        """``rectangles_collide``'s arguments for one side: a 5 m x 2 m box at (x, y), heading h, speed v."""
        return x, y, h, 5.0, 2.0, v * np.cos(h), v * np.sin(h)

    inter, will, tx, ty = K.rectangles_collide(*car(xa, ya, ha, va), *car(xb, yb, hb, vb), dt)

    def polygon(x, y, h):
        pts = np.array([[-2.5, -1.0], [-2.5, 1.0], [2.5, 1.0], [2.5, -1.0]]).T
        r = np.array([[np.cos(h), -np.sin(h)], [np.sin(h), np.cos(h)]])
        p = (r @ pts).T + np.tile([x, y], (4, 1))
        return np.vstack([p, p[:1]])

    for k in range(m):
        i, w, t = utils.are_polygons_intersecting(
            polygon(xa[k], ya[k], ha[k]),
            polygon(xb[k], yb[k], hb[k]),
            va[k] * np.array([np.cos(ha[k]), np.sin(ha[k])]) * dt,
            vb[k] * np.array([np.cos(hb[k]), np.sin(hb[k])]) * dt,
        )
        assert (i, w) == (inter[k], will[k])
        if w:
            # To rounding, not to the bit: highway-env rotates the corners with a numpy matrix
            # product, whose rounding (fused multiply-adds or not) depends on the CPU's kernels; on
            # an AVX-512 machine the two agreed bit for bit, on an AVX2 one they differ in the last bit.
            np.testing.assert_allclose(t, (tx[k], ty[k]), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("bad", [0, -1, 1.5, True])
def test_bad_num_envs(bad):
    with pytest.raises(ValueError, match="num_envs"):
        FastSimulator("merge", "moderate", num_envs=bad)


def test_bad_actions():
    sim = FastSimulator("merge", "moderate", num_envs=2, n_avs=2, n_hvs=4, seed=0, **SHORT)
    sim.reset()
    with pytest.raises(ValueError, match="shape"):
        sim.step(np.zeros((2, 3), dtype=int))
    with pytest.raises(ValueError, match="shape"):
        sim.step(np.zeros(2, dtype=int))
    with pytest.raises(ValueError, match="0..4"):
        sim.step(np.full((2, 2), 5))
    with pytest.raises(ValueError, match="0..4"):
        sim.step(np.full((2, 2), -1))
    with pytest.raises(ValueError, match="0..4"):
        sim.step(np.full((2, 2), 1.0))


@pytest.mark.parametrize(
    "match, options",
    [
        ("wheels", {"wheels": 3}),
        ("scenario", {"scenario": "roundabout"}),
        ("behavior", {"behavior": "reckless"}),
        ("lanes", {"lanes": 9}),
        ("mission_behavior", {"mission_behavior": "reckless"}),
        ("do not fit", {"n_hvs": 200}),
    ],
)
def test_bad_options(match, options):
    with pytest.raises(ValueError, match=match):
        FastSimulator(**{"scenario": "merge", "behavior": "moderate", **options})


def test_step_before_reset_is_an_error():
    with pytest.raises(RuntimeError, match="reset"):
        FastSimulator("merge", "moderate", n_avs=0, n_hvs=2).step(None)


def test_b256_memory_is_small():
    import tracemalloc

    tracemalloc.start()
    sim = FastSimulator("merge", "moderate", num_envs=256, seed=0, duration=2)
    sim.reset()
    sim.step(np.ones((256, 4), dtype=int))
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 200e6


@pytest.mark.skipif(
    not __import__("socialdrive.traffic.fast.numba_kernels", fromlist=["AVAILABLE"]).AVAILABLE,
    reason="numba not installed",
)
@pytest.mark.parametrize("scenario", ["merge", "exit"])
def test_numba_and_numpy_kernels_give_the_same_bits(scenario):
    runs = {}
    for kernels in ("numpy", "numba"):
        sim = FastSimulator(scenario, "aggressive", num_envs=3, n_avs=4, n_hvs=18, seed=4, duration=6, kernels=kernels)
        assert sim.kernels.name == kernels
        sim.reset()
        rng = np.random.default_rng(0)
        frames = []
        for _ in range(6):
            state, _ = sim.step(rng.integers(0, 5, size=(3, 4)))
            frames.append((state.x.copy(), state.y.copy(), state.crashed.copy(), state.target_lane.copy()))
        runs[kernels] = frames
    for a, b in zip(runs["numpy"], runs["numba"]):
        for u, v in zip(a, b):
            np.testing.assert_array_equal(u, v)


def test_kernel_choice_from_the_environment(monkeypatch):
    # SOCIALDRIVE_NUMBA is the one numba switch of the project (centrality reads it too).
    monkeypatch.setenv("SOCIALDRIVE_NUMBA", "0")
    assert FastSimulator("merge", "moderate", n_avs=0, n_hvs=2).kernels.name == "numpy"
    monkeypatch.setenv("SOCIALDRIVE_NUMBA", "gpu")
    with pytest.raises(ValueError, match="SOCIALDRIVE_NUMBA"):
        FastSimulator("merge", "moderate", n_avs=0, n_hvs=2)
    with pytest.raises(ValueError, match="unknown kernels 'gpu'; accepted: numpy, numba"):
        FastSimulator("merge", "moderate", n_avs=0, n_hvs=2, kernels="gpu")


def test_slot_behaviors_and_chosen_episodes_match_separate_runs():
    """A batch whose slots drive their own behaviour and start chosen episodes gives each slot
    exactly what a run of that behaviour alone gives for that episode."""
    from socialdrive.traffic import presets
    from socialdrive.traffic.fast import FastSimulator

    p = presets.paper()
    kw = dict(n_avs=0, n_hvs=8, seed=5, record=True, duration=4, policy_frequency=5)
    behaviors = [p["aggressive"], p["conservative"], "mixed"]
    sim = FastSimulator("merge", "moderate", num_envs=3, slot_behaviors=behaviors, **kw)
    state = sim.reset(episodes=[2, 2, 7])
    assert state.episode.tolist() == [2, 2, 7]
    finished = {}
    while len(finished) < 3:
        state, info = sim.step(None)
        for b, tr in enumerate(info.trajectories):
            if tr is not None and b not in finished:
                finished[b] = tr
    for b, (behavior, episode) in enumerate(zip(behaviors, [2, 2, 7])):
        alone = FastSimulator("merge", behavior, num_envs=episode + 1, **kw)
        alone.reset()
        while True:
            _, info = alone.step(None)
            if info.trajectories[episode] is not None:
                np.testing.assert_array_equal(info.trajectories[episode].x, finished[b].x)
                break
    with pytest.raises(ValueError, match="slot_behaviors must hold one behaviour per slot"):
        FastSimulator("merge", "moderate", num_envs=2, slot_behaviors=["moderate"])
    with pytest.raises(ValueError, match="episodes must hold 3 episode indices"):
        sim.reset(episodes=[0, 1])
