"""The highway backend (the reference): the scenarios as highway-env environments.

``env`` (the gymnasium envs ``socialdrive/merge-v0`` ...), ``road`` (the road network),
``vehicles`` (HVs with per-vehicle DriverParams, AVs with meta-actions) and ``simulator`` (B of
those envs behind the batched ``BatchedSimulator`` interface).
"""

from .env import ENV_CLASSES, ExitEnv, HighwayEnv, MergeEnv, ScenarioEnv, render_episode, write_gif
from .simulator import HighwaySimulator

__all__ = [
    "ENV_CLASSES",
    "ExitEnv",
    "HighwayEnv",
    "MergeEnv",
    "ScenarioEnv",
    "HighwaySimulator",
    "render_episode",
    "write_gif",
]
