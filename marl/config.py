"""Training configuration: one nested dataclass whose sections are the TOML profiles' tables.

A run is fully described by a ``TrainConfig``::

    TrainConfig
      scenario_options  traffic.ScenarioOptions [scenario] the traffic the AVs train in
      simulation        SimulationConfig    [scenario]    presets file, backend, num_envs (marl's)
      reward            marl.reward.SVOConfig   [reward]  equations sympcoop .. missionreward
      safety            marl.safety.SafetyConfig [safety] Algorithms 2 and 3
      observation       marl.velocity_map.VelocityMapConfig [observation]
      learner           LearnerConfig (+ LearnerConfig.a2c: A2CConfig) [learner]
      run               RunConfig           [run]         seed, threads, checkpoints
      mode, termination                     [reward]      who is altruistic, which crash ends an episode

Each default is stated once, in the dataclass that uses it, and each section validates its own
fields on construction. (The section of the ``[scenario]`` table is ``scenario_options``
because the flat key ``scenario`` is the scenario's name, ``merge`` or ``exit``, as runs have
always stored it. marl sets a few of the scenario options itself: ``behavior`` is a preset name,
``av_target_speeds`` is stored resolved, ``end_on_crash`` follows ``termination`` and ``mode``,
a run's ``duration`` 0 is the option's None, the layout's length; the options marl does not
name keep traffic's defaults.)

Every setting also has one flat name, unique across the sections (``safe_th``, ``grid_w``,
``a2c_rollout`` ...; ``FLAT``): ``key=value`` overrides, a run's ``config.json``, the run
identity (``key_dict``) use it, so runs from before the sections still load; inside the code a
setting is read by its place (``cfg.safety.safe_th``). A run's ``config.json`` carries a
``schema_version``; older documents load through ``MIGRATIONS``. Profiles are data (``marl/profiles/*.toml``): ``smoke``
(minutes, tests), ``standard`` (a 2-core CPU within hours), ``paper`` (the paper's Table 5
scale). ``load_config(profile=..., path=..., overrides=[...])`` resolves, in order, the dataclass
defaults, the profile or file, and the overrides; an unknown key is a ``ValueError`` naming it.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

from socialdrive.traffic.checks import check_choice, check_int, read_document
from socialdrive.traffic.option_checks import check_hv_count
from socialdrive.traffic.options import ScenarioOptions
from socialdrive.traffic.scenarios import AV_TARGET_SPEEDS, BEHAVIORS, default_av_target_speeds

from .config_keys import (
    _CODECS,
    _TABLE_ALIASES,
    FLAT,
    LATER_FIELDS,
    NET_FIELDS,
    TABLES,
    later_value,
    parse_float,
)
from .reward import AUTHORS_REWARD, SVOConfig
from .safety import SafetyConfig
from .velocity_map import VelocityMapConfig

PROFILE_DIR = Path(__file__).with_name("profiles")
PROFILES = ("smoke", "standard", "paper")
MODES = ("AV_S", "AV_E", "SAA")
#: ``chapter``: an episode ends when the mission vehicle or every AV crashed; ``authors``: in
#: training any crash for a run with altruists (AV_S, SAA) and any AV's crash for egoists (AV_E),
#: in testing any crash (``marl.config.end_on_crash``).
TERMINATIONS = ("chapter", "authors")
ALGORITHMS = ("ddqn", "a2c")
TRAINING = ("semi_sequential", "simultaneous")
ARCHITECTURES = ("conv3d", "conv2d", "mlp")
BACKENDS = ("auto", "fast", "highway")
STORES = ("all", "learner")


def _check_positive(name: str, value) -> float:
    if not value > 0:
        raise ValueError(f"{name}={value!r} must be > 0")
    return float(value)


def _check_unit(name: str, value) -> float:
    if not 0 <= value <= 1:
        raise ValueError(f"{name}={value!r} must be in [0, 1]")
    return float(value)


def _set(obj, name: str, value) -> None:
    object.__setattr__(obj, name, value)  # normalising a frozen dataclass's field in __post_init__


def _check_ints(obj, low: int, names: tuple[str, ...], prefix: str = "") -> None:
    """Each field of ``names`` an integer >= ``low`` (stored as int); messages name the flat key."""
    for name in names:
        _set(obj, name, check_int(prefix + name, getattr(obj, name), low=low))


@dataclass(frozen=True)
class SimulationConfig:
    """How a run's episodes are simulated (marl's, not scenario options): presets, a presets
    JSON file the HVs drive (empty: the paper's); backend: auto (fast when available) | fast |
    highway; num_envs: episodes stepped together in training."""

    presets: str = ""
    backend: str = "auto"
    num_envs: int = 4

    def __post_init__(self):
        check_choice("backend", self.backend, BACKENDS)
        _check_ints(self, 1, ("num_envs",))


def _training_scenario() -> ScenarioOptions:
    # The chapter's base case trains among aggressive HVs (traffic's own default is moderate).
    return ScenarioOptions(behavior="aggressive")


@dataclass(frozen=True)
class A2CConfig:
    """The A2C baseline: rollout policy steps per update, entropy and value loss weights."""

    rollout: int = 5
    entropy: float = 0.01
    value: float = 0.5

    def __post_init__(self):
        _check_ints(self, 1, ("rollout",), prefix="a2c_")


@dataclass(frozen=True)
class LearnerConfig:
    """The learner (paper Table 5, Algorithm 1): network, double DQN (or A2C) and its budget.

    architecture: conv3d | conv2d | mlp (k_nearest vehicles' kinematic features); training:
    semi_sequential (Algorithm 1: a learner keeps w+ for n_iterations policy steps before
    w- <- w+) | simultaneous; store: the replay holds "all" agents' transitions or only the
    "learner"'s; net_kernel_along / net_stride_along: the Conv3D first layer along the road
    (cells); target_update: gradient steps between target-network copies; eps_decay_episodes:
    linear decay after the pre-fill; updates_per_step: gradient steps per batched environment
    step; rare_fraction: share of each mini-batch drawn from crash/mission transitions."""

    architecture: str = "conv3d"
    algorithm: str = "ddqn"
    training: str = "semi_sequential"
    n_iterations: int = 50
    store: str = "all"
    net_width: int = 8
    net_features: int = 256
    net_kernel_along: int = 5
    net_stride_along: int = 4
    k_nearest: int = 8
    episodes: int = 10000
    prefill_episodes: int = 50
    buffer_size: int = 8000
    batch_size: int = 32
    lr: float = 5e-4
    gamma: float = 0.95
    target_update: int = 300
    eps_start: float = 1.0
    eps_end: float = 0.05
    eps_decay_episodes: int = 5000
    updates_per_step: int = 1
    rare_fraction: float = 0.25
    grad_clip: float = 10.0
    a2c: A2CConfig = field(default_factory=A2CConfig)

    def __post_init__(self):
        for name, accepted in (
            ("architecture", ARCHITECTURES),
            ("algorithm", ALGORITHMS),
            ("training", TRAINING),
            ("store", STORES),
        ):
            check_choice(name, getattr(self, name), accepted)
        _check_ints(
            self,
            1,
            (
                "n_iterations",
                *NET_FIELDS,
                "k_nearest",
                "episodes",
                "buffer_size",
                "batch_size",
                "target_update",
                "eps_decay_episodes",
            ),
        )
        _check_ints(self, 0, ("prefill_episodes", "updates_per_step"))
        _check_positive("lr", self.lr)
        for name in ("gamma", "eps_start", "eps_end", "rare_fraction"):
            _check_unit(name, getattr(self, name))
        if self.net_kernel_along < self.net_stride_along:
            raise ValueError(
                f"net_kernel_along={self.net_kernel_along} must be >= net_stride_along="
                f"{self.net_stride_along} (a stride beyond the kernel skips cells)"
            )
        if self.algorithm == "a2c" and self.architecture != "conv3d":
            raise ValueError("algorithm='a2c' runs on the conv3d features; set architecture='conv3d'")


@dataclass(frozen=True)
class RunConfig:
    """seed; threads (torch); a checkpoint every checkpoint_episodes episodes or
    checkpoint_seconds of wall time, whichever comes first."""

    seed: int = 0
    threads: int = 1
    checkpoint_episodes: int = 50
    checkpoint_seconds: float = 60.0

    def __post_init__(self):
        _check_ints(self, 0, ("seed",))
        _check_ints(self, 1, ("threads", "checkpoint_episodes"))
        _check_positive("checkpoint_seconds", self.checkpoint_seconds)


def _get(obj, path: tuple):
    for step in path:
        obj = obj[step] if isinstance(step, int) else getattr(obj, step)
    return obj


#: Scenario options left at None take the layout's value; the flat settings (config.json, the run
#: identity) hold the resolved one, so a run's config says what it ran.
_RESOLVED = {"traffic": "resolved_traffic", "speed_floor": "resolved_speed_floor", "exit_rule": "resolved_exit_rule"}


def _flat_value(cfg, name: str):
    if name in _RESOLVED:
        return getattr(cfg.scenario_options, _RESOLVED[name])
    value = _get(cfg, FLAT[name])
    return _CODECS[name][0](value) if name in _CODECS else value


@dataclass(frozen=True)
class TrainConfig:
    """A run's configuration (see the module docstring): the sections, ``mode`` (AV_S: every
    AV at phi*, AV_E: phi = 0, SAA: only av_0 altruistic) and ``termination`` (``TERMINATIONS``).
    Inside the code a setting is read by its place (``cfg.safety.safe_th``); the flat names
    (``safe_th``) exist only at the edges: ``from_flat`` / ``to_dict``, ``--set``, TOML, grids."""

    scenario_options: ScenarioOptions = field(default_factory=_training_scenario)
    simulation: SimulationConfig = field(default_factory=SimulationConfig)
    reward: SVOConfig = field(default_factory=SVOConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    observation: VelocityMapConfig = field(default_factory=VelocityMapConfig)
    learner: LearnerConfig = field(default_factory=LearnerConfig)
    run: RunConfig = field(default_factory=RunConfig)
    mode: str = "AV_S"
    termination: str = "chapter"

    def __post_init__(self):
        check_choice("mode", self.mode, MODES)
        check_choice("termination", self.termination, TERMINATIONS)
        opts = self.scenario_options
        check_choice("behavior", opts.behavior, BEHAVIORS)  # a name: it is stored in config.json
        check_int("n_avs", opts.n_avs, low=1)
        check_int("n_hvs", opts.max_hvs, low=1)
        # The AVs' grid is stored resolved; left at the dense default it is the layout's own.
        speeds = opts.av_target_speeds
        if speeds is None or (opts.layout != "dense" and speeds == AV_TARGET_SPEEDS):
            speeds = default_av_target_speeds(opts.layout)  # paper: 10 / 22.5 / 35 m/s
        if (speeds, opts.end_on_crash) != (opts.av_target_speeds, end_on_crash(self)):
            _set(self, "scenario_options", opts.replace(av_target_speeds=speeds, end_on_crash=end_on_crash(self)))
        # The prioritizer plans on the AVs' own grid of target speeds: one value, the scenario's.
        if self.safety.target_speeds != speeds:
            _set(self, "safety", dataclasses.replace(self.safety, target_speeds=speeds))
        if self.safety.coordination != "none" and self.learner.algorithm == "a2c":
            raise ValueError("safety_coordination='sequential' is implemented for algorithm='ddqn' only")

    @classmethod
    def from_flat(cls, values: dict[str, Any]) -> "TrainConfig":
        """A config from flat ``name: value`` settings (already coerced, ``_coerce``); the rest
        keep their defaults."""
        unknown = [k for k in values if k not in FLAT]
        if unknown:
            raise ValueError(f"unknown config key {unknown[0]!r}; accepted keys: {', '.join(FLAT)}")
        tree: dict = {}
        for name, value in values.items():
            node = tree
            *head, last = FLAT[name]
            for step in head:
                node = node.setdefault(step, {})
            node[last] = _CODECS[name][1](value) if name in _CODECS else value
        try:
            return _build(cls(), tree)
        except ValueError as exc:
            raise ValueError(_with_flat_key(str(exc), values)) from None

    def to_dict(self) -> dict[str, Any]:
        """The flat settings: what a run's ``config.json`` holds."""
        return {name: _flat_value(self, name) for name in FLAT}

    def key_dict(self) -> dict[str, Any]:
        """``to_dict`` without the ``LATER_FIELDS`` that hold the value runs had before the field
        existed: what identifies a run (``reports``' runner shares and reuses runs by its hash),
        so runs trained before a field was added keep their identity."""
        flat = self.to_dict()
        return {k: v for k, v in flat.items() if not (k in LATER_FIELDS and v == later_value(k, flat))}

    @property
    def grid_key(self) -> dict[str, Any]:
        """What a checkpoint must match to be loaded into this configuration."""
        return {
            k: _flat_value(self, k)
            for k in (
                "architecture",
                "algorithm",
                "grid_w",
                "grid_h",
                "frames",
                "extent_along",
                "extent_across",
                "see_behind",
                *NET_FIELDS,
                "k_nearest",
            )
        }


def end_on_crash(cfg: "TrainConfig", testing: bool = False) -> str:
    """Which crash ends an episode (the scenario option ``end_on_crash``): ``chapter``
    termination: the mission vehicle's or every AV's (``all_avs``); ``authors``: any crash in
    testing and in the training of a run with altruists (an altruist is answerable for
    everybody's crash), an AV's crash in an egoist (AV_E) run's training. ``scenario_options``
    holds the training rule."""
    if cfg.termination == "chapter":
        return "all_avs"
    # An egoist's training episode ends on an AV's crash only, not on the merger's (their rule).
    return "any" if testing or cfg.mode != "AV_E" else "av_only"


def _with_flat_key(message: str, names) -> str:
    """A section checks its own field (``dt=0.0 must be > 0 s``); prefix the flat key the user
    set (``plan_dt``) where the two names differ, so the message names what was typed."""
    sections = {section: table for table, section in TABLES.items()}
    for name in names:
        path = FLAT[name]
        leaf = path[-2] if isinstance(path[-1], int) else path[-1]
        if name != leaf and name not in message and re.search(rf"\b{re.escape(leaf)}\b", message):
            return f"{name} ([{sections.get(path[0], path[0])}] {leaf}): {message}"
    return message


def _build(base, tree: dict):
    """``base`` (a dataclass) with the settings of ``tree`` by field name; a tuple field given
    by index keeps its other elements, a dataclass field is updated from its sub-tree."""
    changes = {}
    for name, value in tree.items():
        current = getattr(base, name)
        if isinstance(value, dict) and dataclasses.is_dataclass(current):
            value = _build(current, value)
        elif isinstance(value, dict):  # elements of a tuple, e.g. resolution[0] = grid_w
            value = tuple(value.get(i, d) for i, d in enumerate(current))
        changes[name] = value
    return dataclasses.replace(base, **changes)


#: Flat names of the defaults, with their types (for parsing ``key=value`` text).
FIELDS: dict[str, type] = {k: type(v) for k, v in TrainConfig().to_dict().items()}


def _coerce(name: str, value: Any) -> Any:
    if name not in FIELDS:
        raise ValueError(f"unknown config key {name!r}; accepted keys: {', '.join(FIELDS)}")
    if name == "n_hvs":  # a count, or a range "LO-HI" drawn per episode (traffic = "mixed")
        return check_hv_count(value)
    if value is None and name in _RESOLVED:  # the layout's value
        return None
    kind = FIELDS[name]
    if kind is tuple:  # a list of numbers: "0,5,10" on the command line, a list in TOML / JSON
        items = value.strip("()[] ").split(",") if isinstance(value, str) else value
        try:
            return tuple(float(x) for x in items)
        except (TypeError, ValueError):
            raise ValueError(f"config key {name!r}: {value!r} is not a list of numbers (e.g. 0,5,10)") from None
    if isinstance(value, str) and kind is not str:
        text = value.strip()
        if kind is float:
            return parse_float(name, text)
        try:
            if kind is bool:
                return {"true": True, "false": False, "1": True, "0": False}[text.lower()]
            return check_int(name, float(text))
        except (KeyError, ValueError):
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
    """A profile or config file's values by flat name. Keys may stand at the top or in any
    table; in a section's own table its field names work too (``[safety] dt`` is ``plan_dt``).
    A ``reward_preset`` key is expanded into the reward fields (``reward_preset``), the file's
    own keys winning."""
    doc = read_document(Path(path), "config file")
    if not isinstance(doc, dict):
        raise ValueError(f"config file {str(path)!r} must hold a table of settings, not a {type(doc).__name__}")
    flat: dict[str, Any] = {}
    for k, v in doc.items():
        if isinstance(v, dict):
            aliases = _TABLE_ALIASES.get(k, {})
            flat.update({(key if key in FIELDS else aliases.get(key, key)): val for key, val in v.items()})
        else:
            flat[k] = v
    preset = flat.pop("reward_preset", None)
    flat = {**(reward_preset(preset) if preset is not None else {}), **flat}
    return {k: _coerce(k, v) for k, v in flat.items()}


def profile_path(name: str) -> Path:
    return PROFILE_DIR / f"{check_choice('profile', name, PROFILES)}.toml"


#: ``reward_preset`` in a profile or config file: named reward settings, expanded into the
#: flat reward keys before the file's own keys and the overrides (which win).
REWARD_PRESETS = ("authors",)


def reward_preset(name: str) -> dict[str, Any]:
    """The flat reward settings of a named preset: ``authors`` is ``marl.reward.AUTHORS_REWARD``
    (their weights in the chapter's terms) with ``termination = "authors"``."""
    check_choice("reward_preset", name, REWARD_PRESETS)
    by_field = {path[1]: flat for flat, path in FLAT.items() if path[0] == "reward"}
    return {**{by_field[k]: v for k, v in AUTHORS_REWARD.items()}, "termination": "authors"}


def load_config(
    profile: str | None = None, path: str | Path | None = None, overrides: Iterable[str] | dict | None = None
) -> TrainConfig:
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
    return TrainConfig.from_flat(values)


#: The version of a run's ``config.json`` (the key ``schema_version``). 1: the flat settings
#: without the key, every run written before it; 2: the same with the key. A new version adds a
#: function to ``MIGRATIONS`` that turns the previous version's document into its own.
CONFIG_VERSION = 2


def _migrate_v1(values: dict[str, Any]) -> dict[str, Any]:
    # A field added after a run was written takes the value runs had before it existed.
    return {**{k: later_value(k, values) for k in LATER_FIELDS if k not in values}, **values}


#: version -> the function taking a document of that version to the next one.
MIGRATIONS = {1: _migrate_v1}


def config_document(cfg: TrainConfig) -> dict[str, Any]:
    """What a run's ``config.json`` holds: the flat settings and ``schema_version``."""
    return {"schema_version": CONFIG_VERSION, **cfg.to_dict()}


def from_dict(values: dict[str, Any]) -> TrainConfig:
    """A config from a run's ``config.json`` document (``config_document``), of any version:
    documents of older versions go through ``MIGRATIONS`` first, so shipped runs load as they
    were trained (a field they lack takes ``LATER_FIELDS``' value, their identity unchanged).

    >>> from_dict({"scenario": "merge", "safe_th": 2.0}).safety.safe_th  # a version-1 document
    2.0
    """
    values = dict(values)
    version = values.pop("schema_version", 1)
    if not isinstance(version, int) or not 1 <= version <= CONFIG_VERSION:
        raise ValueError(
            f"config schema_version {version!r} is not one this socialdrive reads "
            f"(1..{CONFIG_VERSION}); a newer socialdrive wrote it"
        )
    for v in range(version, CONFIG_VERSION):
        values = MIGRATIONS[v](values)
    return TrainConfig.from_flat({k: _coerce(k, v) for k, v in values.items()})
