"""``socialdrive bench highway``: policy steps per second of the highway backend (4 AVs + 18 HVs)
beside stock highway-env ``highway-v0`` with the same vehicle counts and frequencies, measured in
the same run, and their ratio. Both run with every AV given the IDLE meta-action each step and
episodes restarted when they end (resets are part of the cost).
"""

from __future__ import annotations

import json
import time

from . import N_AVS, N_HVS, POLICY_HZ, SIM_HZ, single_thread, traffic_settings


def _time_steps(env, steps: int, action, seed: int = 0) -> float:
    """Policy steps per second over ``steps`` steps of ``env`` (gymnasium API)."""
    env.reset(seed=seed)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def stock_env():
    import gymnasium as gym
    import highway_env  # noqa: F401  (registers highway-v0)

    return gym.make(
        "highway-v0",
        config={
            "controlled_vehicles": N_AVS,
            "vehicles_count": N_HVS,
            "simulation_frequency": SIM_HZ,
            "policy_frequency": POLICY_HZ,
            "duration": 40,
            "action": {"type": "MultiAgentAction", "action_config": {"type": "DiscreteMetaAction"}},
            "observation": {"type": "MultiAgentObservation", "observation_config": {"type": "Kinematics"}},
        },
    ).unwrapped


def measure(steps: int) -> dict:
    single_thread()
    from socialdrive.traffic import make_env

    idle = (1,) * N_AVS
    results = {**traffic_settings(), "steps": steps}
    stock = stock_env()
    results["stock_highway_v0_steps_per_s"] = _time_steps(stock, steps, idle)
    stock.close()
    for scenario in ("merge", "exit"):
        env = make_env(
            scenario, "moderate", n_avs=N_AVS, n_hvs=N_HVS, simulation_frequency=SIM_HZ, policy_frequency=POLICY_HZ
        )
        results[f"{scenario}_steps_per_s"] = _time_steps(env, steps, idle)
        results[f"{scenario}_autopilot_steps_per_s"] = _time_steps(env, steps, None)
        env.close()
    results["ratio_merge_vs_stock"] = results["merge_steps_per_s"] / results["stock_highway_v0_steps_per_s"]
    results["ratio_exit_vs_stock"] = results["exit_steps_per_s"] / results["stock_highway_v0_steps_per_s"]
    return results


def run(args) -> int:
    r = measure(40 if getattr(args, "quick", False) else 200)
    if getattr(args, "json", False):
        print(json.dumps({"benchmark": "highway", **r}))
        return 0
    print(
        f"highway backend vs stock highway-env, {N_AVS} AVs + {N_HVS} HVs, {SIM_HZ} Hz simulation, "
        f"{POLICY_HZ} Hz policy, {r['steps']} policy steps each (one process, same run)"
    )
    print(f"  stock highway-v0 (Kinematics obs)   {r['stock_highway_v0_steps_per_s']:8.1f} policy steps/s")
    for scenario in ("merge", "exit"):
        print(
            f"  socialdrive {scenario:5s} (IDLE actions)    {r[f'{scenario}_steps_per_s']:8.1f} policy steps/s  "
            f"x{r[f'ratio_{scenario}_vs_stock']:.2f}"
        )
        print(
            f"  socialdrive {scenario:5s} (autopilot)       {r[f'{scenario}_autopilot_steps_per_s']:8.1f} policy steps/s"
        )
    return 0
