"""The training loop of a run's algorithm: ``marl.ddqn.train`` (double DQN, the paper's) or
``marl.a2c.train`` (the Conv3D+A2C comparison row); both take ``(cfg, run, init_from=,
progress=, log=, device=)`` and raise ``marl.ddqn.TrainingDiverged``."""

from __future__ import annotations

from typing import Callable

from .config import TrainConfig


def trainer(cfg: TrainConfig) -> Callable[..., dict]:
    """The ``train`` of ``cfg.learner.algorithm`` (imported here: torch loads on first use)."""
    if cfg.learner.algorithm == "a2c":
        from .a2c import train
    else:
        from .ddqn import train
    return train
