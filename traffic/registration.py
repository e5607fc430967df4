"""gymnasium ids of the scenarios, registered on ``import traffic`` (and so ``import socialdrive``).

The entry points are strings, so registering imports only gymnasium: highway-env and the env
classes load when an env is made. gymnasium 1.x has no plugin hook that registers an installed
package without an import; its ``"module:env_id"`` form imports one on the fly instead:

>>> import gymnasium as gym
>>> env = gym.make("socialdrive:socialdrive/merge-v0")  # doctest: +SKIP
"""
from __future__ import annotations

import gymnasium as gym

#: scenario -> gymnasium id
ENV_IDS = {"merge": "socialdrive/merge-v0", "exit": "socialdrive/exit-v0", "highway": "socialdrive/highway-v0"}
#: scenario -> entry point (module:class)
ENTRY_POINTS = {"merge": "traffic.highway.env:MergeEnv", "exit": "traffic.highway.env:ExitEnv",
                "highway": "traffic.highway.env:HighwayEnv"}


def register() -> None:
    """Register every scenario with gymnasium (idempotent)."""
    for scenario, env_id in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=ENTRY_POINTS[scenario])
