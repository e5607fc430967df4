"""Training configuration: one flat hyper-parameter dataclass and the TOML profiles.

A run is fully described by a ``TrainConfig``. Profiles are data (``marl/profiles/*.toml``):
``smoke`` (minutes, tests), ``standard`` (a 2-core CPU within hours), ``paper`` (the paper's
Table 5 scale). ``load_config(profile=..., path=..., overrides=[...])`` resolves, in order, the
dataclass defaults, the profile or file, and ``key=value`` overrides; an unknown key is a
``ValueError`` that names it.
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass, asdict, fields
from pathlib import Path
from typing import Any, Iterable

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from traffic.scenarios import (AV_TARGET_SPEEDS, BEHAVIORS, LAYOUTS, SCENARIOS, URGENT_MERGE_BRAKING,
                               check_av_target_speeds, check_urgent_merge, default_av_target_speeds)

from .reward import AUTHORS_REWARD, SVOConfig as _SVO
from .safety import COORDINATION

PROFILE_DIR = Path(__file__).with_name("profiles")
PROFILES = ("smoke", "standard", "paper")
MODES = ("AV_S", "AV_E", "SAA")
#: ``chapter``: an episode ends when the mission vehicle or every AV crashed; ``authors``: in
#: training any crash for a run with altruists (AV_S, SAA) and any AV's crash for egoists (AV_E),
#: in testing any crash (``marl.env.scenario_options``).
TERMINATIONS = ("chapter", "authors")
#: SVOConfig field -> TrainConfig field.
SVO_FIELDS = {"phi": "phi", "theta": "theta", "lam": "lam", "mu": "mu", "w_hv": "w_hv", "w_av": "w_av",
              "omega_speed": "omega_speed", "omega_crash": "omega_crash", "mission_weight": "mission_weight",
              "mission_window": "mission_window", "social_speed_offset": "social_speed_offset",
              "speed_range": "reward_speed_range", "lane_bonus": "lane_bonus", "mission_signal": "mission_signal",
              "social_scope": "social_scope", "normalize": "normalize_reward"}
ALGORITHMS = ("ddqn", "a2c")
TRAINING = ("semi_sequential", "simultaneous")


@dataclass
class TrainConfig:
    # --- scenario (traffic) ---
    scenario: str = "merge"
    layout: str = "dense"              # road and start: dense | paper (traffic.scenarios.LAYOUTS)
    behavior: str = "aggressive"
    presets: str = ""                  # a presets JSON file; empty: the paper's presets
    n_avs: int = 4
    n_hvs: int = 18
    backend: str = "auto"              # auto: fast when available, else highway
    num_envs: int = 4                  # episodes stepped together during training
    duration: float = 0.0              # episode length [s]; 0: the scenario's default
    av_target_speeds: tuple = AV_TARGET_SPEEDS  # [m/s] the AVs' FASTER / SLOWER grid, e.g. 0,5,...,30
    urgent_merge_distance: float = 0.0  # [m] merge: the merger forces in this close to the lane end; 0 off
    urgent_merge_braking: float = URGENT_MERGE_BRAKING  # [m/s^2] ... accepting a follower braking up to this
    # --- social reward (equations sympcoop .. missionreward) ---
    mode: str = "AV_S"                 # AV_S: phi = phi; AV_E: phi = 0; SAA: only av_0 altruistic
    # The defaults are SVOConfig's (marl/reward.py), the one place they are defined.
    phi: float = _SVO.phi              # phi* of AV_S [rad]
    theta: float = _SVO.theta
    lam: float = _SVO.lam
    mu: float = _SVO.mu
    w_hv: float = _SVO.w_hv
    w_av: float = _SVO.w_av
    omega_speed: float = _SVO.omega_speed
    omega_crash: float = _SVO.omega_crash
    mission_weight: float = _SVO.mission_weight
    mission_window: float = _SVO.mission_window
    social_speed_offset: float = _SVO.social_speed_offset  # 0: paper-literal; 1: others' speed deficit
    reward_speed_range: tuple = _SVO.speed_range  # [m/s] speeds mapped onto [0, 1]
    lane_bonus: float = _SVO.lane_bonus           # omega_lane: on the rightmost main lane (the authors' 0.3)
    mission_signal: str = _SVO.mission_signal     # g(v) after the mission's completion | "decision" (authors')
    social_scope: str = _SVO.social_scope         # perceived vehicles | "all" (W x the mean, authors')
    normalize_reward: bool = _SVO.normalize       # map R_i onto [0, 1] (authors')
    termination: str = "chapter"       # chapter: mission vehicle or all AVs crashed; authors: see marl.env
    # --- safety prioritizer (Algorithms 2, 3) ---
    safe_th: float = 1.5               # [s]; 0 disables
    n_steps: int = 12
    plan_dt: float = 0.25
    r_unsafe: float = -5.0
    safety_coordination: str = "none"  # none: Algorithm 2 as written; sequential: AVs check in turn (marl.safety)
    # --- VelocityMap ---
    vm_alpha: float = 1.0
    vm_beta: float = 0.3
    vm_v0: float = 1.0
    extent_along: float = 160.0
    extent_across: float = 24.0
    grid_w: int = 128
    grid_h: int = 16
    see_behind: float = 0.25
    frames: int = 10
    k_nearest: int = 8                 # kinematic features of the MLP baseline
    # --- learner ---
    architecture: str = "conv3d"       # conv3d | conv2d | mlp
    algorithm: str = "ddqn"            # ddqn | a2c
    training: str = "semi_sequential"  # semi_sequential (Algorithm 1) | simultaneous
    n_iterations: int = 50             # policy steps a learner keeps w+ before w- <- w+
    store: str = "all"                 # replay: "all" agents' transitions or only the "learner"'s
    net_width: int = 8
    net_features: int = 256
    net_kernel_along: int = 5          # Conv3D first layer, along the road: kernel and stride (cells)
    net_stride_along: int = 4
    episodes: int = 10000
    prefill_episodes: int = 50
    buffer_size: int = 8000
    batch_size: int = 32
    lr: float = 5e-4
    gamma: float = 0.95
    target_update: int = 300           # gradient steps between target-network copies
    eps_start: float = 1.0
    eps_end: float = 0.05
    eps_decay_episodes: int = 5000     # linear decay over this many episodes after the pre-fill
    updates_per_step: int = 1          # gradient steps per batched environment step
    rare_fraction: float = 0.25        # share of each mini-batch drawn from crash/mission transitions
    grad_clip: float = 10.0
    a2c_rollout: int = 5               # A2C: policy steps per update
    a2c_entropy: float = 0.01
    a2c_value: float = 0.5
    # --- run ---
    seed: int = 0
    threads: int = 1
    checkpoint_episodes: int = 50
    checkpoint_seconds: float = 60.0   # also checkpoint when this much wall time has passed

    def validate(self) -> "TrainConfig":
        def choice(name, options):
            if getattr(self, name) not in options:
                raise ValueError(f"{name}={getattr(self, name)!r} is not accepted; accepted: {', '.join(options)}")
        choice("scenario", SCENARIOS)
        choice("layout", LAYOUTS)
        choice("behavior", BEHAVIORS)
        choice("mode", MODES)
        choice("algorithm", ALGORITHMS)
        choice("training", TRAINING)
        choice("architecture", ("conv3d", "conv2d", "mlp"))
        choice("backend", ("auto", "fast", "highway"))
        choice("store", ("all", "learner"))
        choice("safety_coordination", COORDINATION)
        choice("termination", TERMINATIONS)
        self.reward_speed_range = tuple(float(v) for v in self.reward_speed_range)
        _SVO(**{k: getattr(self, f) for k, f in SVO_FIELDS.items()})  # the reward options' own checks
        if not 0.0 <= self.social_speed_offset <= 1.0:
            raise ValueError(f"social_speed_offset={self.social_speed_offset!r} must be in [0, 1]")
        if self.safety_coordination != "none" and self.algorithm == "a2c":
            raise ValueError("safety_coordination='sequential' is implemented for algorithm='ddqn' only")
        self.av_target_speeds = check_av_target_speeds(self.av_target_speeds)
        if self.layout != "dense" and self.av_target_speeds == AV_TARGET_SPEEDS:
            # Left at the dense default: the layout's own grid (paper: 10 / 22.5 / 35 m/s).
            self.av_target_speeds = default_av_target_speeds(self.layout)
        check_urgent_merge(self.urgent_merge_distance, self.urgent_merge_braking)
        if self.net_kernel_along < self.net_stride_along:
            raise ValueError(f"net_kernel_along={self.net_kernel_along} must be >= net_stride_along="
                             f"{self.net_stride_along} (a stride beyond the kernel skips cells)")
        if self.algorithm == "a2c" and self.architecture != "conv3d":
            raise ValueError("algorithm='a2c' runs on the conv3d features; set architecture='conv3d'")
        positive = ("n_avs", "n_hvs", "num_envs", "episodes", "buffer_size", "batch_size", "lr",
                    "target_update", "eps_decay_episodes", "n_iterations", "frames", "grid_w", "grid_h",
                    "checkpoint_episodes", "checkpoint_seconds", "threads", "net_width", "net_features",
                    "a2c_rollout", "n_steps", "plan_dt", "k_nearest")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}={getattr(self, name)!r} must be > 0")
        for name in ("prefill_episodes", "updates_per_step", "seed", "safe_th", "duration"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name}={getattr(self, name)!r} must be >= 0")
        for name in ("gamma", "eps_start", "eps_end", "rare_fraction"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"{name}={getattr(self, name)!r} must be in [0, 1]")
        return self

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def key_dict(self) -> dict[str, Any]:
        """``to_dict`` without the ``LATER_FIELDS`` that hold the value runs had before the field
        existed: what identifies a run (``reports``' runner shares and reuses runs by its hash),
        so runs trained before a field was added keep their identity."""
        return {k: v for k, v in self.to_dict().items() if not (k in LATER_FIELDS and v == LATER_FIELDS[k])}

    @property
    def grid_key(self) -> dict[str, Any]:
        """What a checkpoint must match to be loaded into this configuration."""
        return {k: getattr(self, k) for k in ("architecture", "algorithm", "grid_w", "grid_h", "frames",
                                             "extent_along", "extent_across", "see_behind", "net_width",
                                             "net_features", "net_kernel_along", "net_stride_along",
                                             "k_nearest")}


FIELDS = {f.name: f for f in fields(TrainConfig)}
#: Fields added after runs were already trained and shipped, with the value those runs used
#: (pinned here, not read from the defaults, so a later change of a default cannot re-read them).
LATER_FIELDS: dict[str, Any] = {"av_target_speeds": (20.0, 25.0, 30.0), "social_speed_offset": 0.0,
                                 "safety_coordination": "none", "urgent_merge_distance": 0.0,
                                 "urgent_merge_braking": 12.0, "layout": "dense",
                                 "reward_speed_range": (20.0, 30.0), "lane_bonus": 0.0, "mission_signal": "completed",
                                 "social_scope": "perceived", "normalize_reward": False, "termination": "chapter"}


def _coerce(name: str, value: Any) -> Any:
    if name not in FIELDS:
        raise ValueError(f"unknown config key {name!r}; accepted keys: {', '.join(FIELDS)}")
    kind = type(getattr(TrainConfig(), name))
    if kind is tuple:  # a list of numbers: "0,5,10" on the command line, a list in TOML / JSON
        items = value.strip("()[] ").split(",") if isinstance(value, str) else value
        try:
            return tuple(float(x) for x in items)
        except (TypeError, ValueError):
            raise ValueError(f"config key {name!r}: {value!r} is not a list of numbers (e.g. 0,5,10)") from None
    if isinstance(value, str) and kind is not str:
        text = value.strip()
        try:
            if kind is bool:
                return {"true": True, "false": False, "1": True, "0": False}[text.lower()]
            if kind is int:
                return int(float(text)) if float(text) == int(float(text)) else int(text)
            if kind is float:
                return float(eval(text, {"__builtins__": {}}, {"pi": math.pi}))  # allows pi/4
        except Exception:
            raise ValueError(f"config key {name!r}: {value!r} is not a valid {kind.__name__}") from None
    if kind is float and isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if kind is int and isinstance(value, float) and value == int(value):
        return int(value)
    if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
        raise ValueError(f"config key {name!r}: {value!r} is not a valid {kind.__name__}")
    return value


def parse_overrides(items: Iterable[str]) -> dict[str, Any]:
    """``["key=value", ...]`` -> dict (values coerced to the key's type)."""
    out = {}
    for item in items or ():
        if "=" not in item:
            raise ValueError(f"--set {item!r} must look like key=value")
        k, v = item.split("=", 1)
        out[k.strip()] = _coerce(k.strip(), v)
    return out


def read_toml(path: str | Path) -> dict[str, Any]:
    """A profile or config file's values; a ``reward_preset`` key is expanded into the reward
    fields (``reward_preset``), the file's own keys winning."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"config file {str(path)!r} does not exist")
    try:
        doc = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"config file {str(path)!r} is not valid TOML: {exc}") from None
    flat: dict[str, Any] = {}
    for k, v in doc.items():  # tables are allowed for grouping; their keys are the flat keys
        if isinstance(v, dict):
            flat.update(v)
        else:
            flat[k] = v
    preset = flat.pop("reward_preset", None)
    flat = {**(reward_preset(preset) if preset is not None else {}), **flat}
    return {k: _coerce(k, v) for k, v in flat.items()}


def profile_path(name: str) -> Path:
    if name not in PROFILES:
        raise ValueError(f"unknown profile {name!r}; accepted: {', '.join(PROFILES)}")
    return PROFILE_DIR / f"{name}.toml"


#: ``reward_preset`` in a profile or config file: named reward settings, expanded into the
#: TrainConfig fields before the file's own keys and the overrides (which win).
REWARD_PRESETS = ("authors",)


def reward_preset(name: str) -> dict[str, Any]:
    """The TrainConfig reward fields of a named preset: ``authors`` is ``marl.reward.AUTHORS_REWARD``
    (their weights in the chapter's terms) with ``termination = "authors"``."""
    if name not in REWARD_PRESETS:
        raise ValueError(f"unknown reward_preset {name!r}; accepted: {', '.join(REWARD_PRESETS)}")
    return {**{SVO_FIELDS[k]: v for k, v in AUTHORS_REWARD.items()}, "termination": "authors"}


def load_config(profile: str | None = None, path: str | Path | None = None,
                overrides: Iterable[str] | dict | None = None) -> TrainConfig:
    values: dict[str, Any] = {}
    if profile and path:
        raise ValueError("give either a profile or a config file, not both")
    if profile:
        values.update(read_toml(profile_path(profile)))
    elif path:
        values.update(read_toml(path))
    if isinstance(overrides, dict):
        values.update({k: _coerce(k, v) for k, v in overrides.items()})
    else:
        values.update(parse_overrides(overrides or ()))
    return TrainConfig(**values).validate()


def from_dict(values: dict[str, Any]) -> TrainConfig:
    """A config from a resolved dict (a run's config.json); a field added later that the dict
    lacks takes the value runs had before it existed (``LATER_FIELDS``)."""
    values = {**{k: v for k, v in LATER_FIELDS.items() if k not in values}, **values}
    return TrainConfig(**{k: _coerce(k, v) for k, v in values.items()}).validate()
