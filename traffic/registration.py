"""gymnasium ids of the scenarios, registered on ``import traffic`` (and so ``import socialdrive``).

The entry points are functions of this module (``make_registered``), so registering imports only
gymnasium: highway-env and the env classes load when an env is made. gymnasium 1.x has no plugin
hook that registers an installed package without an import; its ``"module:env_id"`` form imports
one on the fly instead:

>>> import gymnasium as gym
>>> env = gym.make("socialdrive:socialdrive/merge-v0")
>>> env.unwrapped.scenario, env.unwrapped.config["layout"]
('merge', 'paper')
>>> env.close()
"""

from __future__ import annotations

import functools

import gymnasium as gym

from .defaults import DEFAULT_LAYOUT

#: scenario -> gymnasium id
ENV_IDS = {"merge": "socialdrive/merge-v0", "exit": "socialdrive/exit-v0", "highway": "socialdrive/highway-v0"}
#: scenario -> the env class (module:class)
ENTRY_POINTS = {
    "merge": "socialdrive.traffic.highway.env:MergeEnv",
    "exit": "socialdrive.traffic.highway.env:ExitEnv",
    "highway": "socialdrive.traffic.highway.env:HighwayEnv",
}
#: The ids' defaults under any ``config`` the caller gives: the commands' layout (``paper``, the
#: authors' configuration, with its start rule and counts), so that ``gym.make`` and
#: ``socialdrive simulate`` start the same episodes.
GYM_DEFAULTS = {"layout": DEFAULT_LAYOUT}


def make_registered(scenario: str, config: dict | None = None, render_mode: str | None = None, **options):
    """The env of a gymnasium id: ``GYM_DEFAULTS``, then ``config``, then scenario options given as
    keyword arguments (``gym.make("socialdrive/merge-v0", n_avs=2, traffic="mixed")``)."""
    from .scenarios import default_hv_count

    cfg = {**GYM_DEFAULTS, **(config or {}), **options}
    cfg.setdefault("n_hvs", default_hv_count(cfg["layout"], cfg.get("traffic")))
    # The class by its entry-point string: this module imports no env module (they import it).
    env_class = gym.envs.registration.load_env_creator(ENTRY_POINTS[scenario])
    return env_class(config=cfg, render_mode=render_mode)


def register() -> None:
    """Register every scenario with gymnasium (idempotent)."""
    for scenario, env_id in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=functools.partial(make_registered, scenario))
