"""``socialdrive bench sim``: vehicle-steps per second of the simulators, measured in one run.

A vehicle-step is one vehicle advanced by one simulation step (1/15 s). Measured, one after the
other in this process: stock highway-env ``highway-v0`` (4 controlled + 18 IDM vehicles,
Kinematics observation), the highway backend (``traffic.make_simulator(..., backend="highway")``,
merge, 4 AVs + 18 HVs), and the fast backend at B = 1, 64 and 256, with the peak memory of the
B = 256 simulator (numpy allocations traced from construction through stepping). All AVs take
the IDLE meta-action each policy step (1 Hz); episodes that end are restarted (resets count).
"""
from __future__ import annotations

import json
import os
import time
import tracemalloc

import numpy as np

N_AVS, N_HVS = 4, 18
SIM_HZ, POLICY_HZ = 15, 1
SCENARIO, BEHAVIOR = "merge", "moderate"


def _single_thread() -> None:
    try:
        import torch
        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover
        pass


def stock_vehicle_steps(steps: int) -> float:
    """Stock highway-v0 with the same vehicle counts and frequencies."""
    from reports.bench_highway import _time_steps, stock_env

    env = stock_env()
    rate = _time_steps(env, steps, (1,) * N_AVS)  # policy steps per second
    env.close()
    return rate * (SIM_HZ // POLICY_HZ) * (N_AVS + N_HVS)


def simulator_vehicle_steps(backend: str, num_envs: int, steps: int, seed: int = 0) -> float:
    from traffic import make_simulator

    sim = make_simulator(SCENARIO, BEHAVIOR, num_envs=num_envs, n_avs=N_AVS, n_hvs=N_HVS, backend=backend,
                         seed=seed, simulation_frequency=SIM_HZ, policy_frequency=POLICY_HZ)
    sim.reset(seed)
    idle = np.ones((num_envs, N_AVS), dtype=np.int64)
    sim.step(idle)  # warm-up (first-call costs)
    start = time.perf_counter()
    for _ in range(steps):
        sim.step(idle)
    elapsed = time.perf_counter() - start
    if hasattr(sim, "close"):
        sim.close()
    return steps * num_envs * (SIM_HZ // POLICY_HZ) * (N_AVS + N_HVS) / elapsed


def fast_peak_memory(num_envs: int, steps: int) -> float:
    """Peak traced memory [bytes] of a fast simulator of ``num_envs`` slots, built and stepped."""
    from traffic import make_simulator

    tracemalloc.start()
    try:
        sim = make_simulator(SCENARIO, BEHAVIOR, num_envs=num_envs, n_avs=N_AVS, n_hvs=N_HVS, backend="fast", seed=0)
        sim.reset(0)
        idle = np.ones((num_envs, N_AVS), dtype=np.int64)
        for _ in range(steps):
            sim.step(idle)
        return float(tracemalloc.get_traced_memory()[1])
    finally:
        tracemalloc.stop()


def measure(quick: bool = False) -> dict:
    _single_thread()
    s = (lambda full, short: short if quick else full)  # noqa: E731
    r = {"scenario": SCENARIO, "behavior": BEHAVIOR, "n_avs": N_AVS, "n_hvs": N_HVS,
         "simulation_frequency": SIM_HZ, "policy_frequency": POLICY_HZ, "cpu_count": os.cpu_count()}
    r["stock_highway_v0"] = stock_vehicle_steps(s(30, 6))
    r["highway_backend"] = simulator_vehicle_steps("highway", 1, s(30, 6))
    r["fast_b1"] = simulator_vehicle_steps("fast", 1, s(200, 40))
    r["fast_b64"] = simulator_vehicle_steps("fast", 64, s(40, 8))
    r["fast_b256"] = simulator_vehicle_steps("fast", 256, s(20, 4))
    r["fast_b256_peak_bytes"] = fast_peak_memory(256, s(21, 3))
    for key in ("fast_b1", "fast_b64", "fast_b256"):
        r[f"ratio_{key}_vs_highway_backend"] = r[key] / r["highway_backend"]
    r["ratio_highway_backend_vs_stock"] = r["highway_backend"] / r["stock_highway_v0"]
    return r


def run(args) -> int:
    r = measure(quick=getattr(args, "quick", False))
    if getattr(args, "json", False):
        print(json.dumps({"benchmark": "sim", **r}))
        return 0
    hb = r["highway_backend"]
    print(f"simulators, {N_AVS} AVs + {N_HVS} HVs ({SCENARIO}, {BEHAVIOR}), {SIM_HZ} Hz simulation, "
          f"{POLICY_HZ} Hz policy, one process, vehicle-steps per second (same run)")
    rows = [("stock highway-env highway-v0", r["stock_highway_v0"]), ("highway backend (B = 1)", hb),
            ("fast backend, B = 1", r["fast_b1"]), ("fast backend, B = 64", r["fast_b64"]),
            ("fast backend, B = 256", r["fast_b256"])]
    for name, v in rows:
        print(f"  {name:30s} {v:12,.0f}   x{v / hb:7.1f} vs highway backend")
    print(f"  fast backend B = 256 peak memory {r['fast_b256_peak_bytes'] / 2**20:.1f} MiB (traced numpy allocations)")
    print("  goals: B = 64 >= 100x, B = 1 >= 10x the highway backend; B = 256 under 1 GB")
    return 0
