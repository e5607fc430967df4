"""``socialdrive bench TARGET``: one module per target, each with ``run(args) -> int``; speed is
measured against a reference in the same run (``socialdrive.commands.bench``)."""

#: The traffic the simulator benchmarks step: 4 AVs + 18 HVs, 15 simulation steps a second, one
#: policy step a second (``highway`` and ``sim`` alike, so their figures compare).
N_AVS, N_HVS = 4, 18
SIM_HZ, POLICY_HZ = 15, 1


def traffic_settings() -> dict:
    """That traffic, as the benchmarks' JSON records it."""
    return {"n_avs": N_AVS, "n_hvs": N_HVS, "simulation_frequency": SIM_HZ, "policy_frequency": POLICY_HZ}


def single_thread() -> None:
    """One torch thread: the timings compare one core with one core."""
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover
        pass
