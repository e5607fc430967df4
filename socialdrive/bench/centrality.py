"""``socialdrive bench centrality``: closeness centrality of this package against per-frame networkx.

Both sides start from the same positions and end with the same (T, N) closeness array, so the
networkx side includes building each frame's graph (from a numpy distance matrix, the cheapest
route); its closeness call alone is timed too, and the ratio against it is printed as well.
Goals (issue 3): at least 200x networkx on the complete graph, 50x with a 20 m radius (the
calibration default), identical to 1e-9.
"""

from __future__ import annotations

import json
import time

import numpy as np

N_VEHICLES = 22
N_FRAMES = 600
DT = 1.0 / 15.0  # the simulation rate of the scenarios
RADIUS = 20.0  # m, the calibration default
GOALS = {"complete": 200.0, "radius": 50.0}
TOLERANCE = 1e-9


def highway_positions(n_frames: int = N_FRAMES, n: int = N_VEHICLES, seed: int = 0) -> np.ndarray:
    """(T, N, 2) positions of traffic on a 4-lane highway (lanes 4 m apart): consecutive
    vehicles 16-28 m apart along the road (highway-env's spacing for 4 lanes at density 1,
    about 22 m), 20-30 m/s, each changing lane now and then over 2 s; one leaves halfway."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames) * DT
    x0 = np.cumsum(rng.uniform(16.0, 28.0, n))
    speed = rng.uniform(20.0, 30.0, n) + 0.5 * np.sin(rng.uniform(0.2, 1.0, n) * t[:, None])
    x = x0 + np.cumsum(speed, axis=0) * DT
    lane = np.tile(rng.integers(0, 4, n).astype(float), (n_frames, 1))
    for k in range(n):
        for start in rng.uniform(0, t[-1], rng.integers(0, 3)):
            step = rng.choice([-1.0, 1.0])
            step = -step if not 0 <= lane[0, k] + step <= 3 else step
            ramp = np.clip((t - start) / 2.0, 0.0, 1.0)
            lane[:, k] += step * ramp
            lane[:, k] = np.clip(lane[:, k], 0, 3)
    pos = np.stack([x, 4.0 * lane + rng.normal(0.0, 0.1, (n_frames, n))], axis=-1)
    pos[n_frames // 2 :, n - 1] = np.nan
    return pos


def networkx_closeness(pos: np.ndarray, radius: float | None) -> tuple[np.ndarray, float, float]:
    """Per-frame networkx: (T, N) closeness, total seconds, seconds inside closeness_centrality."""
    import networkx as nx

    n_frames, n = pos.shape[:2]
    out = np.full((n_frames, n), np.nan)
    inside = 0.0
    start = time.perf_counter()
    iu, ju = np.triu_indices(n, 1)
    for t in range(n_frames):
        present = ~np.isnan(pos[t]).any(axis=1)
        dist = np.sqrt(((pos[t, :, None, :] - pos[t, None, :, :]) ** 2).sum(axis=-1))
        keep = present[iu] & present[ju]
        if radius is not None:
            keep &= dist[iu, ju] <= radius
        graph = nx.Graph()
        graph.add_nodes_from(np.flatnonzero(present).tolist())
        graph.add_weighted_edges_from(zip(iu[keep].tolist(), ju[keep].tolist(), dist[iu[keep], ju[keep]].tolist()))
        t0 = time.perf_counter()
        values = nx.closeness_centrality(graph, distance="weight")
        inside += time.perf_counter() - t0
        for k, c in values.items():
            out[t, k] = c
    return out, time.perf_counter() - start, inside


def measure(quick: bool = False) -> dict:
    from socialdrive.centrality import closeness_centrality
    from socialdrive.centrality.graph import adjacency, pairs

    pos = highway_positions()
    # Rounds alternate the two sides so that load from other processes hits both alike; each
    # side keeps its best round.
    rounds, inner = (1, 3) if quick else (3, 5)
    closeness_centrality(pos[:10], RADIUS)  # warm up: pair tables, imports, the numba compile
    pr = pairs(N_VEHICLES)
    degree = pr.vehicle_sums(adjacency(pr.squared_distances(pos), RADIUS).astype(float))
    results = {}
    for name, radius in (("complete", None), ("radius", RADIUS)):
        ours_s = nx_s = nx_inside_s = float("inf")
        for _ in range(rounds):
            for _ in range(inner):
                t0 = time.perf_counter()
                ours = closeness_centrality(pos, radius)
                ours_s = min(ours_s, time.perf_counter() - t0)
            reference, total_s, inside_s = networkx_closeness(pos, radius)
            nx_s, nx_inside_s = min(nx_s, total_s), min(nx_inside_s, inside_s)
        same_nan = bool(np.array_equal(np.isnan(ours), np.isnan(reference)))
        diff = float(np.nanmax(np.abs(ours - reference))) if same_nan else float("inf")
        results[name] = {
            "radius_m": radius,
            "package_frames_per_s": N_FRAMES / ours_s,
            "networkx_frames_per_s": N_FRAMES / nx_s,
            "networkx_closeness_only_frames_per_s": N_FRAMES / nx_inside_s,
            "ratio": nx_s / ours_s,
            "ratio_vs_closeness_only": nx_inside_s / ours_s,
            "max_abs_diff": diff,
            "goal_ratio": GOALS[name],
            "met": bool(nx_s / ours_s >= GOALS[name] and diff <= TOLERANCE),
        }
    from socialdrive.centrality import _numba

    return {
        "benchmark": "centrality",
        "n_vehicles": N_VEHICLES,
        "n_frames": N_FRAMES,
        "mean_degree_at_radius": float(np.nanmean(np.where(np.isnan(pos[..., 0]), np.nan, degree))),
        "radius_kernel": "numba" if _numba.kernel() is not None else "numpy",
        "rounds": rounds,
        "package_runs_per_round": inner,
        "tolerance": TOLERANCE,
        "results": results,
        "met": all(r["met"] for r in results.values()),
    }


def run(args) -> int:
    report = measure(quick=getattr(args, "quick", False))
    if getattr(args, "json", False):
        print(json.dumps(report))
    else:
        print(
            f"centrality closeness: N = {N_VEHICLES} vehicles, T = {N_FRAMES} frames of highway-like "
            f"traffic (seed 0, mean degree {report['mean_degree_at_radius']:.1f} at {RADIUS:g} m); "
            f"best of {report['rounds']} alternating rounds (package: {report['package_runs_per_round']} "
            f"runs a round); radius path: {report['radius_kernel']}"
        )
        print(
            f"{'graph':<16}{'package f/s':>13}{'networkx f/s':>14}{'ratio':>8}{'  (closeness-only':>18}"
            f"{'ratio)':>8}{'max |diff|':>12}  goal"
        )
        for name, r in report["results"].items():
            label = "complete" if r["radius_m"] is None else f"radius {r['radius_m']:g} m"
            print(
                f"{label:<16}{r['package_frames_per_s']:>13,.0f}{r['networkx_frames_per_s']:>14,.0f}"
                f"{r['ratio']:>7.0f}x{r['networkx_closeness_only_frames_per_s']:>18,.0f}"
                f"{r['ratio_vs_closeness_only']:>7.0f}x{r['max_abs_diff']:>12.1e}  "
                f">= {r['goal_ratio']:g}x, <= {TOLERANCE:g}: {'met' if r['met'] else 'MISSED'}"
            )
        print(
            "networkx f/s counts building each frame's graph from a numpy distance matrix; "
            "closeness-only counts its closeness_centrality call alone"
        )
    # Speed depends on the machine; a difference beyond the tolerance is a bug.
    return 0 if all(r["max_abs_diff"] <= TOLERANCE for r in report["results"].values()) else 1
