"""Social multi-agent RL for AVs: VelocityMap observations, the SVO reward, the safety
prioritizer, Q-networks, double DQN / A2C training with semi-sequential sharing, evaluation.

Imports ``traffic`` only. Heavy modules (torch) load when used.
"""

from .config import TrainConfig, load_config
from .reward import SVOConfig, svo_reward
from .safety import SafetyConfig, prioritize, safety_scores
from .velocity_map import CHANNELS, FrameStack, VelocityMapConfig, render, speed_to_pixel

__all__ = [
    "TrainConfig",
    "load_config",
    "SVOConfig",
    "svo_reward",
    "SafetyConfig",
    "prioritize",
    "safety_scores",
    "CHANNELS",
    "FrameStack",
    "VelocityMapConfig",
    "render",
    "speed_to_pixel",
    "parallel_env",
]


def parallel_env(scenario: str = "merge", behavior: str = "aggressive", n_avs: int = 4, n_hvs: int = 18, **config):
    """PettingZoo ParallelEnv of a scenario (agents av_0 .. av_{n-1}); see ``marl.env.parallel_env``."""
    from .env import parallel_env as _parallel_env

    return _parallel_env(scenario, behavior, n_avs=n_avs, n_hvs=n_hvs, **config)
