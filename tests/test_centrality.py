"""centrality: traffic graph, closeness (against hand values and networkx), degree, SLE, validation."""

import ast
import math
import re
import sys
import tracemalloc
from itertools import combinations
from pathlib import Path

import networkx as nx
import numpy as np
import pytest

import socialdrive.centrality._numba as accel
from socialdrive import centrality
from socialdrive.centrality import closeness_centrality, degree_centrality, sle, style_estimates, traffic_graph
from socialdrive.centrality.graph import frame_chunks


@pytest.fixture(params=["numpy", "numba"])
def radius_path(request, monkeypatch):
    """Run a test on the numpy path and, when numba is installed, on the compiled kernel."""
    if request.param == "numpy":
        monkeypatch.setattr(accel, "_kernel", False)
    elif accel.kernel() is None:
        pytest.skip("numba is not installed")
    yield request.param
    if request.param == "numba":
        assert accel._kernel, "the numba kernel failed and the numpy path ran instead"


def frames(*rows):
    """Positions (T, N, 2) from per-frame lists of (x, y) (None: absent)."""
    out = np.full((len(rows), len(rows[0]), 2), np.nan)
    for t, row in enumerate(rows):
        for k, xy in enumerate(row):
            if xy is not None:
                out[t, k] = xy
    return out


def random_positions(rng, n_frames, n, absent=0.15, length=120.0):
    """Highway-like clusters: x along a stretch, y over four 4 m lanes, some vehicles absent."""
    pos = np.stack(
        [
            rng.uniform(0, length, (n_frames, n)),
            4.0 * rng.integers(0, 4, (n_frames, n)) + rng.normal(0, 0.5, (n_frames, n)),
        ],
        axis=-1,
    )
    pos[rng.random((n_frames, n)) < absent] = np.nan
    return pos


def networkx_closeness(frame, radius):
    """Per-frame reference: networkx on the graph of the present vehicles."""
    present = [k for k in range(len(frame)) if not np.isnan(frame[k]).any()]
    graph = nx.Graph()
    graph.add_nodes_from(present)
    for a, b in combinations(present, 2):
        d = math.dist(frame[a], frame[b])
        if radius is None or d <= radius:
            graph.add_edge(a, b, weight=d)
    values = nx.closeness_centrality(graph, distance="weight")
    return np.array([values.get(k, np.nan) for k in range(len(frame))])


def naive_degree(pos, speeds, radius):
    """The degree equation read literally, one frame and one pair at a time."""
    n_frames, n = speeds.shape
    present = ~np.isnan(pos).any(axis=-1)
    first = np.where(present.any(axis=0), present.argmax(axis=0), -1)
    seen = np.zeros((n, n), dtype=bool)
    count = np.zeros(n)
    out = np.full((n_frames, n), np.nan)
    for t in range(n_frames):
        adjacent = np.zeros((n, n), dtype=bool)
        for k in range(n):
            for m in range(n):
                if k != m and present[t, k] and present[t, m]:
                    adjacent[k, m] = radius is None or math.dist(pos[t, k], pos[t, m]) <= radius
        for k in range(n):
            for m in range(n):
                if (
                    adjacent[k, m]
                    and not seen[k, m]
                    and t != first[k]
                    and t != first[m]
                    and speeds[t, m] <= speeds[t, k]
                ):
                    count[k] += 1
        seen |= adjacent
        out[t, present[t]] = count[present[t]]
    return out


# -- traffic graph --------------------------------------------------------------------------
def test_traffic_graph_distances_within_radius():
    pos = frames([(0, 0), (3, 4), (30, 0), None])
    a = traffic_graph(pos, radius=10.0)[0]
    expected = np.zeros((4, 4))
    expected[0, 1] = expected[1, 0] = 5.0
    np.testing.assert_array_equal(a, expected)
    full = traffic_graph(pos)[0]
    assert full[0, 2] == 30.0 and full[1, 2] == pytest.approx(math.hypot(27, 4))
    assert np.all(full[3] == 0) and np.all(full[:, 3] == 0) and np.all(np.diag(full) == 0)


def test_traffic_graph_radius_is_inclusive():
    a = traffic_graph(frames([(0, 0), (20, 0)]), radius=20.0)[0]
    assert a[0, 1] == 20.0


# -- closeness: hand-computed frames ----------------------------------------------------------
def test_three_vehicles_on_a_line(radius_path):
    pos = frames([(0, 0), (10, 0), (30, 0)])
    # complete graph: (N - 1) / sum of distances
    np.testing.assert_allclose(closeness_centrality(pos)[0], [2 / 40, 2 / 30, 2 / 50], rtol=1e-15)
    # radius 15: edge 0-1 only; r = 2 of n = 3 -> (1 / 10) * (1 / 2); vehicle 2 isolated -> 0
    np.testing.assert_allclose(closeness_centrality(pos, radius=15.0)[0], [0.05, 0.05, 0.0], rtol=1e-15)


def test_shortest_path_goes_through_the_middle_vehicle(radius_path):
    # 0-1 and 1-2 are 10 m apart, 0-2 is 14.1 m: out of a 12 m radius, so 0 -> 2 is 20 m via 1
    pos = frames([(0, 0), (10, 0), (10, 10)])
    np.testing.assert_allclose(closeness_centrality(pos, radius=12.0)[0], [2 / 30, 2 / 20, 2 / 30], rtol=1e-15)
    np.testing.assert_allclose(
        closeness_centrality(pos)[0], [2 / (10 + 200**0.5), 2 / 20, 2 / (10 + 200**0.5)], rtol=1e-15
    )


def test_disconnected_pairs_use_wasserman_faust_scaling(radius_path):
    pos = frames([(0, 0), (5, 0), (100, 0), (108, 0)])
    # each reaches r = 2 of n = 4: (1 / d) * (1 / 3)
    np.testing.assert_allclose(closeness_centrality(pos, radius=10.0)[0], [1 / 15, 1 / 15, 1 / 24, 1 / 24], rtol=1e-15)


def test_absent_isolated_and_lonely_vehicles(radius_path):
    pos = frames(
        [(0, 0), None, (50, 0)],  # far apart: both isolated
        [(0, 0), None, None],  # alone in the frame
        [None, None, None],  # empty frame
        [(0, 0), (1, 0), (2, 0)],
    )
    for radius in (None, 10.0):
        c = closeness_centrality(pos, radius)
        assert np.isnan(c[0, 1]) and np.isnan(c[1, 1:]).all() and np.isnan(c[2]).all()
        assert c[1, 0] == 0.0
        assert np.isfinite(c[3]).all() and (c[3] > 0).all()
    assert (closeness_centrality(pos, 10.0)[0, [0, 2]] == 0).all()
    assert closeness_centrality(pos)[0, 0] == pytest.approx(1 / 50)


def test_coincident_vehicles_are_adjacent_at_zero_distance(radius_path):
    pos = frames([(0, 0), (0, 0), (4, 0)])
    # networkx with a 0-weight edge: vehicle 0 reaches 1 at 0 m and 2 at 4 m
    np.testing.assert_allclose(closeness_centrality(pos, radius=5.0)[0], networkx_closeness(pos[0], 5.0))


# -- closeness: networkx agreement --------------------------------------------------------------
@pytest.mark.parametrize("radius", [None, 4.0, 12.0, 25.0, 60.0])
def test_closeness_equals_networkx_on_random_frames(radius, radius_path):
    rng = np.random.default_rng(7)
    pos = random_positions(rng, 40, 14)
    pos[5] = np.nan  # an all-NaN frame is fine
    ours = closeness_centrality(pos, radius)
    reference = np.array([networkx_closeness(frame, radius) for frame in pos])
    np.testing.assert_array_equal(np.isnan(ours), np.isnan(reference))
    np.testing.assert_allclose(ours, reference, rtol=0, atol=1e-12, equal_nan=True)


def test_long_chains_match_networkx(radius_path):
    # vehicles 8 m apart in one lane, radius 10 m: paths of up to 11 hops
    pos = np.zeros((3, 12, 2))
    pos[:, :, 0] = 8.0 * np.arange(12) + np.array([[0.0], [0.3], [-0.2]])
    pos[1, 5] = np.nan  # breaks the chain into two components
    for frame, ours in zip(pos, closeness_centrality(pos, 10.0)):
        np.testing.assert_allclose(ours, networkx_closeness(frame, 10.0), atol=1e-12)


def test_numpy_path_and_kernel_agree(monkeypatch):
    rng = np.random.default_rng(2)
    pos = random_positions(rng, 30, 12, length=80.0)
    monkeypatch.setattr(accel, "_kernel", False)
    reference = closeness_centrality(pos, 10.0)
    # the kernel's source, run as plain Python (no numba needed)
    present = ~np.isnan(pos).any(axis=-1)
    total, reach = np.zeros((30, 12)), np.ones((30, 12), dtype=np.int64)
    accel.radius_path_sums(pos[:, :, 0].copy(), pos[:, :, 1].copy(), present, 100.0, total, reach)
    n = present.sum(axis=1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        python = np.where(total > 0, (reach - 1) / total * ((reach - 1) / (n - 1)), 0.0)
    python[~present] = np.nan
    np.testing.assert_allclose(python, reference, rtol=0, atol=1e-13)
    monkeypatch.setattr(accel, "_kernel", None)
    if accel.kernel() is not None:
        np.testing.assert_allclose(closeness_centrality(pos, 10.0), reference, rtol=0, atol=1e-13)


def test_numba_can_be_switched_off(monkeypatch):
    monkeypatch.setattr(accel, "_kernel", None)
    monkeypatch.setenv("SOCIALDRIVE_NUMBA", "0")
    assert accel.kernel() is None


def test_works_without_numba(monkeypatch):
    monkeypatch.setattr(accel, "_kernel", None)
    monkeypatch.setitem(sys.modules, "numba", None)  # import numba now raises ImportError
    pos = frames([(0, 0), (10, 0), (10, 10)])
    np.testing.assert_allclose(closeness_centrality(pos, radius=12.0)[0], [2 / 30, 2 / 20, 2 / 30], rtol=1e-15)
    assert accel._kernel is False


def test_centrality_is_a_leaf_package():
    allowed = {"numpy", "scipy", "pandas", "numba", "math", "numbers", "os", "warnings", "__future__"}
    for path in Path(centrality.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module]
            else:
                continue
            for name in names:
                assert name.split(".")[0] in allowed, (path.name, name)


# -- degree -------------------------------------------------------------------------------------
def overtaking(n_frames=40):
    """Vehicle 0 (30 m/s, lane 0) passes vehicles 1 and 2 (20 m/s, lane 1, 60 m apart)."""
    t = np.arange(n_frames) * 0.5
    x = np.stack([30 * t, 40 + 20 * t, 100 + 20 * t], axis=1)
    y = np.tile([0.0, 4.0, 4.0], (n_frames, 1))
    speeds = np.tile([30.0, 20.0, 20.0], (n_frames, 1))
    return np.stack([x, y], axis=-1), speeds


def test_faster_vehicle_passing_two_slower_ones_counts_two():
    pos, speeds = overtaking()
    c = degree_centrality(pos, speeds, radius=20.0)
    assert c[-1].tolist() == [2.0, 0.0, 0.0]
    assert c[0].tolist() == [0.0, 0.0, 0.0]
    assert np.all(np.diff(c[:, 0]) >= 0) and set(np.diff(c[:, 0])) == {0.0, 1.0}
    # the first increment is the frame vehicle 1 first comes within 20 m
    gap = np.hypot(*(pos[:, 0] - pos[:, 1]).T)
    assert np.argmax(c[:, 0] > 0) == np.argmax(gap <= 20.0)
    np.testing.assert_array_equal(c, naive_degree(pos, speeds, 20.0))


def test_neighbour_seen_again_is_not_counted_again():
    pos, speeds = overtaking()
    # vehicle 0 falls back behind vehicle 1 and passes it a second time
    back = pos[::-1].copy()
    back[:, :, 0] -= back[0, 0, 0] - pos[-1, 0, 0]
    pos = np.concatenate([pos, back, pos[1:] + (pos[-1] - pos[0])])
    speeds = np.concatenate([speeds, speeds, speeds[1:]])
    c = degree_centrality(pos, speeds, radius=20.0)
    assert c[-1, 0] == 2.0


def test_vehicles_adjacent_at_their_first_frame_are_not_counted():
    pos = frames(
        [(0, 0), (5, 0), None],
        [(1, 0), (6, 0), (9, 0)],  # vehicle 2 enters next to both
        [(2, 0), (7, 0), (9, 0)],
    )
    speeds = np.array([[30.0, 10.0, np.nan], [30.0, 10.0, 5.0], [30.0, 10.0, 5.0]])
    c = degree_centrality(pos, speeds, radius=20.0)
    np.testing.assert_array_equal(c, [[0, 0, np.nan], [0, 0, 0], [0, 0, 0]])


def test_absent_vehicle_keeps_its_seen_pairs_and_count():
    pos = frames(
        [(0, 0), (100, 0)],
        [(90, 0), (100, 0)],  # 0 comes near 1 and counts it
        [None, (100, 0)],  # 0 leaves ...
        [(95, 0), (100, 0)],
    )  # ... and comes back next to 1: already seen
    speeds = np.array([[30.0, 10.0], [30.0, 10.0], [np.nan, 10.0], [30.0, 10.0]])
    c = degree_centrality(pos, speeds, radius=20.0)
    np.testing.assert_array_equal(c, [[0, 0], [1, 0], [np.nan, 0], [1, 0]])


def test_equal_speeds_count_for_both_and_radius_none_counts_newcomers_only():
    pos = frames([(0, 0), (100, 0)], [(90, 0), (100, 0)])
    speeds = np.full((2, 2), 20.0)
    assert degree_centrality(pos, speeds, 20.0)[-1].tolist() == [1.0, 1.0]
    assert degree_centrality(pos, speeds, None)[-1].tolist() == [0.0, 0.0]  # adjacent from frame 0


@pytest.mark.parametrize("radius", [None, 10.0, 30.0])
def test_degree_equals_the_literal_equation_on_random_traffic(radius):
    rng = np.random.default_rng(3)
    n_frames, n = 60, 9
    x = np.cumsum(rng.uniform(15, 30, (n_frames, n)) * 0.2, axis=0) + rng.uniform(0, 150, n)
    y = 4.0 * rng.integers(0, 3, (n_frames, n))
    pos = np.stack([x, y], axis=-1)
    pos[rng.random((n_frames, n)) < 0.1] = np.nan
    pos[:10, 0] = np.nan  # a vehicle that enters late
    speeds = rng.uniform(15, 30, (n_frames, n))
    np.testing.assert_array_equal(degree_centrality(pos, speeds, radius), naive_degree(pos, speeds, radius))


# -- SLE ----------------------------------------------------------------------------------------
def test_sle_of_a_linear_series_is_its_slope():
    t = np.arange(50) * 0.2
    np.testing.assert_allclose(sle(3.0 - 2.5 * t, dt=0.2), 2.5, rtol=1e-12)
    series = np.stack([1.0 + 0.7 * t, 4.0 * t], axis=1)
    np.testing.assert_allclose(sle(series, dt=0.2), np.broadcast_to([0.7, 4.0], series.shape), rtol=1e-12)


def test_sle_differentiates_each_present_run_on_its_own():
    s = np.array([0.0, 1.0, 2.0, np.nan, 10.0, np.nan, 5.0, 3.0, 1.0])
    out = sle(s, dt=1.0)
    np.testing.assert_array_equal(out, [1, 1, 1, np.nan, np.nan, np.nan, 2, 2, 2])
    np.testing.assert_array_equal(out[6:], np.abs(np.gradient(s[6:], 1.0)))


def test_sle_smoothing():
    rng = np.random.default_rng(0)
    t = np.arange(200) * 0.1
    noisy = 2.0 * t + rng.normal(0, 0.05, t.size)
    raw, smoothed = sle(noisy, 0.1), sle(noisy, 0.1, smooth=(21, 1))
    assert np.abs(smoothed - 2.0).max() < 0.5 * np.abs(raw - 2.0).max()
    from scipy.signal import savgol_filter

    np.testing.assert_allclose(smoothed, np.abs(np.gradient(savgol_filter(noisy, 21, 1), 0.1)), rtol=1e-12)
    # a quadratic passes an order-2 filter unchanged
    quad = 0.5 * t**2
    np.testing.assert_allclose(sle(quad, 0.1, smooth=(7, 2)), sle(quad, 0.1), atol=1e-9)
    # a run shorter than the window is left as it is
    short = np.array([0.0, 1.0, 3.0, np.nan])
    np.testing.assert_array_equal(sle(short, 1.0, smooth=(5, 2)), sle(short, 1.0))


def test_style_estimates_table():
    pos, speeds = overtaking()
    dt = 0.5
    table = style_estimates(pos, speeds, dt=dt, radius=20.0)
    assert list(table.columns) == ["sle_l_max", "sle_o_max", "sle_l_mean", "sle_o_mean", "frames"]
    assert table.index.name == "vehicle" and len(table) == 3
    assert table["frames"].tolist() == [40, 40, 40]
    sle_o = sle(degree_centrality(pos, speeds, 20.0), dt)
    sle_l = sle(closeness_centrality(pos, 20.0), dt)
    np.testing.assert_allclose(table["sle_o_max"], sle_o.max(axis=0))
    np.testing.assert_allclose(table["sle_l_mean"], sle_l.mean(axis=0))
    assert table.loc[0, "sle_o_max"] == pytest.approx(1.0)  # a step of 1 over 2 frames of 0.5 s
    assert table.loc[1, "sle_o_max"] == 0.0
    # a window: frames with start <= t < stop
    part = style_estimates(pos, speeds, dt=dt, radius=20.0, window=(2.0, 5.0))
    assert part["frames"].tolist() == [6, 6, 6]
    np.testing.assert_allclose(part["sle_l_max"], sle_l[4:10].max(axis=0))


def test_style_estimates_of_a_vehicle_never_present():
    pos, speeds = overtaking(10)
    pos[:, 2] = np.nan
    table = style_estimates(pos, speeds, dt=0.5, radius=20.0)
    assert table.loc[2, "frames"] == 0 and np.isnan(table.loc[2, ["sle_l_max", "sle_o_mean"]].astype(float)).all()


# -- validation ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "call,words",
    [
        (lambda: closeness_centrality(np.zeros((5, 3))), "(T, N, 2)"),
        (lambda: closeness_centrality(np.zeros((5, 3, 3))), "(T, N, 2)"),
        (lambda: traffic_graph(np.zeros((5, 3, 2)), radius=-1.0), ">= 0"),
        (lambda: closeness_centrality(np.zeros((5, 3, 2)), radius=float("nan")), ">= 0"),
        (lambda: closeness_centrality(np.full((5, 3, 2), np.inf)), "finite"),
        (lambda: closeness_centrality(np.zeros((5, 3, 2)), radius="far"), "radius"),
        (lambda: degree_centrality(np.zeros((5, 3, 2)), np.zeros((4, 3)), 20.0), "(T, N) = (5, 3)"),
        (lambda: degree_centrality(np.zeros((5, 3, 2)), np.zeros((5, 2)), 20.0), "(T, N) = (5, 3)"),
        (lambda: degree_centrality(np.zeros((5, 3, 2)), np.full((5, 3), np.nan), 20.0), "finite"),
        (lambda: degree_centrality(np.zeros((5, 3, 2)), np.zeros((5, 3)), -3), ">= 0"),
        (lambda: sle(np.zeros(5), dt=0.0), "> 0"),
        (lambda: sle(np.zeros(5), dt=-0.1), "> 0"),
        (lambda: sle(np.zeros((5, 2, 2)), dt=0.1), "(T,) or (T, N)"),
        (lambda: sle(np.zeros(5), dt=0.1, smooth=(4, 1)), "odd"),
        (lambda: sle(np.zeros(5), dt=0.1, smooth=(5, 5)), "order < window"),
        (lambda: sle(np.zeros(5), dt=0.1, smooth=5), "(window, order)"),
        (lambda: style_estimates(np.zeros((5, 3, 2)), np.zeros((5, 3)), 0, 20.0), "dt"),
        (lambda: style_estimates(np.zeros((5, 3, 2)), np.zeros((5, 3)), 0.1, 20.0, window=(3, 1)), "start < stop"),
        (lambda: closeness_centrality(np.zeros((5, 3, 2)), chunk_frames=0), "chunk_frames"),
    ],
)
def test_bad_input_raises_value_error_naming_the_expectation(call, words):
    with pytest.raises(ValueError) as err:
        call()
    assert words in str(err.value)


def test_empty_inputs():
    assert closeness_centrality(np.zeros((0, 4, 2))).shape == (0, 4)
    assert degree_centrality(np.zeros((3, 0, 2)), np.zeros((3, 0)), 5.0).shape == (3, 0)
    one = closeness_centrality(np.zeros((2, 1, 2)), 5.0)
    assert one.tolist() == [[0.0], [0.0]]
    assert degree_centrality(np.zeros((0, 3, 2)), np.zeros((0, 3)), 5.0).shape == (0, 3)
    assert sle(np.zeros((0, 3)), 0.1).shape == (0, 3) and np.isnan(sle([1.0], 0.1)).all()
    table = style_estimates(np.zeros((0, 2, 2)), np.zeros((0, 2)), 0.1, 5.0)
    assert table["frames"].tolist() == [0, 0] and table["sle_l_max"].isna().all()


# -- chunking and memory ------------------------------------------------------------------------
def test_chunked_and_unchunked_results_are_identical(radius_path):
    rng = np.random.default_rng(11)
    n_frames, n = 500, 50
    assert len(list(frame_chunks(n_frames, n))) > 1  # the default chunking crosses chunks here
    pos = random_positions(rng, n_frames, n, length=400.0)
    speeds = rng.uniform(15, 30, (n_frames, n))
    for radius in (None, 20.0):
        whole = closeness_centrality(pos, radius, chunk_frames=n_frames)
        for chunk in (None, 1, 7, 64):
            np.testing.assert_array_equal(closeness_centrality(pos, radius, chunk_frames=chunk), whole)
            np.testing.assert_array_equal(
                degree_centrality(pos, speeds, radius, chunk_frames=chunk),
                degree_centrality(pos, speeds, radius, chunk_frames=n_frames),
            )
    np.testing.assert_array_equal(traffic_graph(pos[:40], 20.0, chunk_frames=3), traffic_graph(pos[:40], 20.0))


def _peak_extra_bytes(func, *args):
    tracemalloc.start()
    try:
        out = func(*args)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return peak - out.nbytes


def test_peak_memory_does_not_grow_with_the_number_of_frames():
    rng = np.random.default_rng(5)
    pos = random_positions(rng, 4000, 50, length=600.0)
    speeds = rng.uniform(15, 30, (4000, 50))
    for func, args in (
        (closeness_centrality, (20.0,)),
        (closeness_centrality, (None,)),
        (degree_centrality, (speeds, 20.0)),
    ):
        small = _peak_extra_bytes(func, pos[:1000], *[a[:1000] if isinstance(a, np.ndarray) else a for a in args])
        large = _peak_extra_bytes(func, pos, *args)
        # 4x the frames: temporaries stay chunk-sized (per-frame bookkeeping such as the
        # presence mask, 1 byte per vehicle-frame, is all that may grow)
        assert large < small + 4000 * 50 * 2, (func.__name__, small, large)


@pytest.mark.slow
def test_hundred_thousand_frames_of_fifty_vehicles_under_one_gigabyte():
    rng = np.random.default_rng(0)
    n_frames, n = 100_000, 50
    pos = random_positions(rng, n_frames, n, absent=0.05, length=600.0)
    speeds = rng.uniform(15, 30, (n_frames, n))
    tracemalloc.start()
    try:
        table = style_estimates(pos, speeds, dt=0.2, radius=20.0)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert len(table) == n and peak < 1 << 30


def test_public_names():
    """The package exports exactly the functions its docstring lists, each importable."""
    documented = set(re.findall(r":func:`(\w+)`", centrality.__doc__ or ""))
    assert set(centrality.__all__) == documented
    assert all(callable(getattr(centrality, name)) for name in documented)
