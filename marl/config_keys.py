"""The flat names of the training settings: the one table of the edges (``key=value``
overrides, TOML profiles and grids, a run's ``config.json``), and their history.

Inside the code a setting is read by its place in ``marl.config.TrainConfig``
(``cfg.safety.safe_th``); ``FLAT`` maps each flat name to that place. ``LATER_FIELDS`` pins the
value runs had before a field existed, so shipped runs keep their identity; ``parse_float``
reads a number as typed on the command line.
"""

from __future__ import annotations

import math
import re
from typing import Any

#: The learner fields that size its network (``marl.networks.make_network``); a checkpoint's
#: ``grid_key`` holds them.
NET_FIELDS = ("net_width", "net_features", "net_kernel_along", "net_stride_along")

#: flat name -> path of the setting in ``TrainConfig`` (attribute names; an integer indexes a
#: tuple). In the order the flat config always had (messages list the keys in it).
FLAT: dict[str, tuple] = {
    "scenario": ("scenario_options", "scenario"),
    "layout": ("scenario_options", "layout"),
    "behavior": ("scenario_options", "behavior"),
    "presets": ("simulation", "presets"),
    "n_avs": ("scenario_options", "n_avs"),
    "n_hvs": ("scenario_options", "n_hvs"),
    "backend": ("simulation", "backend"),
    "num_envs": ("simulation", "num_envs"),
    "duration": ("scenario_options", "duration"),
    "av_target_speeds": ("scenario_options", "av_target_speeds"),
    "urgent_merge_distance": ("scenario_options", "urgent_merge_distance"),
    "urgent_merge_braking": ("scenario_options", "urgent_merge_braking"),
    **{k: ("scenario_options", k) for k in ("traffic", "speed_floor", "driver_spread", "gap_scale", "exit_rule")},
    "mode": ("mode",),
    **{
        k: ("reward", k)
        for k in (
            "phi",
            "theta",
            "lam",
            "mu",
            "w_hv",
            "w_av",
            "omega_speed",
            "omega_crash",
            "mission_weight",
            "mission_window",
            "social_speed_offset",
        )
    },
    "reward_speed_range": ("reward", "speed_range"),
    "lane_bonus": ("reward", "lane_bonus"),
    "mission_signal": ("reward", "mission_signal"),
    "social_scope": ("reward", "social_scope"),
    "normalize_reward": ("reward", "normalize"),
    "termination": ("termination",),
    "safe_th": ("safety", "safe_th"),
    "n_steps": ("safety", "n_steps"),
    "plan_dt": ("safety", "dt"),
    "r_unsafe": ("safety", "r_unsafe"),
    "safety_coordination": ("safety", "coordination"),
    "vm_alpha": ("observation", "alpha"),
    "vm_beta": ("observation", "beta"),
    "vm_v0": ("observation", "v0"),
    "extent_along": ("observation", "extent", 0),
    "extent_across": ("observation", "extent", 1),
    "grid_w": ("observation", "resolution", 0),
    "grid_h": ("observation", "resolution", 1),
    "see_behind": ("observation", "see_behind"),
    "frames": ("observation", "frames"),
    **{
        k: ("learner", k)
        for k in (
            "k_nearest",
            "architecture",
            "algorithm",
            "training",
            "n_iterations",
            "store",
            *NET_FIELDS,
            "episodes",
            "prefill_episodes",
            "buffer_size",
            "batch_size",
            "lr",
            "gamma",
            "target_update",
            "eps_start",
            "eps_end",
            "eps_decay_episodes",
            "updates_per_step",
            "rare_fraction",
            "grad_clip",
        )
    },
    "a2c_rollout": ("learner", "a2c", "rollout"),
    "a2c_entropy": ("learner", "a2c", "entropy"),
    "a2c_value": ("learner", "a2c", "value"),
    **{k: ("run", k) for k in ("seed", "threads", "checkpoint_episodes", "checkpoint_seconds")},
}
#: The TOML table of each section (``[scenario]`` holds ``scenario_options``).
TABLES = {
    "scenario": "scenario_options",
    "simulation": "simulation",
    "reward": "reward",
    "safety": "safety",
    "observation": "observation",
    "learner": "learner",
    "run": "run",
}
#: Section field -> flat name, per table, where the two differ (``[safety] dt`` is ``plan_dt``).
_TABLE_ALIASES = {
    table: {path[-1]: flat for flat, path in FLAT.items() if len(path) == 2 and path[0] == section and path[1] != flat}
    for table, section in TABLES.items()
}


#: Flat settings whose flat value differs from the section's: (to flat, from flat). A run's
#: ``duration`` 0 is ScenarioOptions' None (the layout's length).
_CODECS = {"duration": (lambda v: 0.0 if v is None else v, lambda v: None if v == 0 else v)}


#: Fields added after runs were already trained and shipped, with the value those runs used
#: (pinned here, not read from the defaults, so a later change of a default cannot re-read them).
LATER_FIELDS: dict[str, Any] = {
    "av_target_speeds": (20.0, 25.0, 30.0),
    "social_speed_offset": 0.0,
    "safety_coordination": "none",
    "urgent_merge_distance": 0.0,
    "urgent_merge_braking": 12.0,
    "layout": "dense",
    "reward_speed_range": (20.0, 30.0),
    "lane_bonus": 0.0,
    "mission_signal": "completed",
    "social_scope": "perceived",
    "normalize_reward": False,
    "termination": "chapter",
    "speed_floor": 0.0,
    "driver_spread": 0.0,
    "gap_scale": (0.8, 1.6),
    "exit_rule": "lane_change",
    "traffic": "slots",
}
#: Later fields whose value before the field existed depended on another setting: (setting,
#: {its value: the later field's value}). Runs on the paper layout before the ``traffic`` option
#: started from the platoon spread to equilibrium gaps (``traffic.starts.EquilibriumStart``).
LATER_BY: dict[str, tuple[str, dict[str, Any]]] = {"traffic": ("layout", {"paper": "equilibrium"})}


def later_value(name: str, flat: dict[str, Any]) -> Any:
    """The value a run from before ``name`` existed had, given its other flat settings."""
    by = LATER_BY.get(name)
    if by is not None and flat.get(by[0], LATER_FIELDS.get(by[0])) in by[1]:
        return by[1][flat.get(by[0], LATER_FIELDS.get(by[0]))]
    return LATER_FIELDS[name]


_NUMBER = r"(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?"
_PI_FORM = re.compile(rf"^([+-]?)\s*(?:({_NUMBER})\s*\*?\s*)?(pi)?\s*(?:/\s*({_NUMBER}))?$")


def parse_float(name: str, text: str) -> float:
    """A number written as ``0.785``, ``1e-3``, ``pi``, ``pi/4``, ``3*pi/8``, ``-pi/4`` or
    ``1/3`` (angles are in radians); anything else is a ``ValueError`` naming ``name``.

    >>> parse_float("phi", "3*pi/8") == 3 * math.pi / 8
    True
    """
    m = _PI_FORM.match(text.strip())
    if not m or not (m.group(2) or m.group(3)):
        raise ValueError(f"config key {name!r}: {text!r} is not a number (e.g. 0.785, pi/4, 3*pi/8)")
    sign, coef, pi, denom = m.groups()
    value = float(coef) if coef else 1.0
    if pi:
        value = value * math.pi if coef else math.pi
    if denom:
        if float(denom) == 0:
            raise ValueError(f"config key {name!r}: {text!r} divides by zero")
        value = value / float(denom)
    return -value if sign == "-" else value
