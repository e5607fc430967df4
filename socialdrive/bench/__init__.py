"""``socialdrive bench TARGET``: one module per target, each with ``run(args) -> int``; speed is
measured against a reference in the same run (``socialdrive.commands.bench``)."""


def single_thread() -> None:
    """One torch thread: the timings compare one core with one core."""
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover
        pass
