"""``socialdrive bench sim``: vehicle-steps per second of the simulators, measured in one run.

A vehicle-step is one vehicle advanced by one simulation step (1/15 s). Measured, one after the
other in this process: stock highway-env ``highway-v0`` (4 controlled + 18 IDM vehicles,
Kinematics observation), the highway backend (``traffic.make_simulator(..., backend="highway")``,
merge, 4 AVs + 18 HVs), and the fast backend at B = 1, 64 and 256, with the peak memory of the
B = 256 simulator (numpy allocations traced from construction through stepping). All AVs take
the IDLE meta-action each policy step (1 Hz); episodes that end are restarted (resets count).
Rates are per CPU-second of this process (``time.process_time``: every simulator here runs on
one core), so other processes on a shared machine do not change them; each figure is the best of
``ROUNDS`` rounds, the rounds of all simulators interleaved.
"""

from __future__ import annotations

import json
import os
import time
import tracemalloc

import numpy as np

from . import N_AVS, N_HVS, POLICY_HZ, SIM_HZ, single_thread, traffic_settings

SCENARIO, BEHAVIOR = "merge", "moderate"
ROUNDS = 3


class StockTimer:
    """Stock highway-v0 with the same vehicle counts and frequencies."""

    def __init__(self):
        from .highway import stock_env

        self.env = stock_env()
        self.env.reset(seed=0)

    def __call__(self, steps: int) -> float:
        idle = (1,) * N_AVS
        start = time.process_time()
        for _ in range(steps):
            _, _, terminated, truncated, _ = self.env.step(idle)
            if terminated or truncated:
                self.env.reset()
        return steps * (SIM_HZ // POLICY_HZ) * (N_AVS + N_HVS) / (time.process_time() - start)


class SimulatorTimer:
    """A ``traffic.make_simulator`` simulator of ``num_envs`` slots on ``backend``."""

    def __init__(self, backend: str, num_envs: int, seed: int = 0):
        from socialdrive.traffic import make_simulator

        self.num_envs = num_envs
        self.sim = make_simulator(
            SCENARIO,
            BEHAVIOR,
            num_envs=num_envs,
            n_avs=N_AVS,
            n_hvs=N_HVS,
            backend=backend,
            seed=seed,
            simulation_frequency=SIM_HZ,
            policy_frequency=POLICY_HZ,
        )
        self.sim.reset(seed)
        self.idle = np.ones((num_envs, N_AVS), dtype=np.int64)
        self.sim.step(self.idle)  # warm-up (first-call costs, compiled kernels)

    def __call__(self, steps: int) -> float:
        start = time.process_time()
        for _ in range(steps):
            self.sim.step(self.idle)
        elapsed = time.process_time() - start
        return steps * self.num_envs * (SIM_HZ // POLICY_HZ) * (N_AVS + N_HVS) / elapsed


def fast_peak_memory(num_envs: int, steps: int) -> float:
    """Peak traced memory [bytes] of a fast simulator of ``num_envs`` slots, built and stepped."""
    from socialdrive.traffic import make_simulator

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
    single_thread()
    s = lambda full, short: short if quick else full  # noqa: E731
    r = {"scenario": SCENARIO, "behavior": BEHAVIOR, **traffic_settings(), "cpu_count": os.cpu_count()}
    timers = {
        "stock_highway_v0": (StockTimer(), s(20, 5)),
        "highway_backend": (SimulatorTimer("highway", 1), s(20, 5)),
        "fast_b1": (SimulatorTimer("fast", 1), s(100, 25)),
        "fast_b64": (SimulatorTimer("fast", 64), s(20, 5)),
        "fast_b256": (SimulatorTimer("fast", 256), s(8, 2)),
    }
    for key in timers:
        r[key] = 0.0
    rounds = 1 if quick else ROUNDS
    for _ in range(rounds):
        for key, (timer, steps) in timers.items():
            r[key] = max(r[key], timer(steps))
    r["rounds"] = rounds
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
    print(
        f"simulators, {N_AVS} AVs + {N_HVS} HVs ({SCENARIO}, {BEHAVIOR}), {SIM_HZ} Hz simulation, "
        f"{POLICY_HZ} Hz policy, one process, vehicle-steps per CPU-second (same run, best of {r['rounds']})"
    )
    rows = [
        ("stock highway-env highway-v0", r["stock_highway_v0"]),
        ("highway backend (B = 1)", hb),
        ("fast backend, B = 1", r["fast_b1"]),
        ("fast backend, B = 64", r["fast_b64"]),
        ("fast backend, B = 256", r["fast_b256"]),
    ]
    for name, v in rows:
        print(f"  {name:30s} {v:12,.0f}   x{v / hb:7.1f} vs highway backend")
    print(f"  fast backend B = 256 peak memory {r['fast_b256_peak_bytes'] / 2**20:.1f} MiB (traced numpy allocations)")
    print("  goals: B = 64 >= 100x, B = 1 >= 10x the highway backend; B = 256 under 1 GB")
    return 0
