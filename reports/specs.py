"""The cells of an experiment: ``TrainSpec`` (one training run) and ``EvalSpec`` (one evaluation of
a trained run in a test domain), each identified by a hash of what it resolves to, so studies and
ablations that ask for the same configuration share one run (``reports.runner`` executes them).
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from .profiles import fingerprint

#: ``EvalSpec.options`` -> the ``socialdrive evaluate`` flag that sets it: the test traffic's
#: counts and the scenario options a network can be tested under (start rule, failure physics ...)
EVAL_OPTIONS = {
    "n_avs": "--n-avs",
    "n_hvs": "--n-hvs",
    "traffic": "--traffic",
    "speed_floor": "--speed-floor",
    "driver_spread": "--driver-spread",
    "exit_rule": "--exit-rule",
}


def _eval_option(name: str, value: Any) -> Any:
    """An evaluation option as it is hashed: counts as int (a range "LO-HI" as text), the rest as
    given (a speed floor as float)."""
    if name in ("n_avs", "n_hvs") and not isinstance(value, str):
        return int(value)
    if name in ("speed_floor", "driver_spread"):
        return float(value)
    return value


REPO_ROOT = Path(__file__).resolve().parent.parent
EXTERNAL = "checkpoint"  # TrainSpec.profile of an existing run folder


def repo_path(value: str | os.PathLike) -> Path:
    """A path a grid or profile names: as given when absolute, else under the repository (grids
    name shipped presets and networks from there, whatever the working directory)."""
    path = Path(value)
    return path if path.is_absolute() else REPO_ROOT / path


def _canonical(value: Any) -> Any:
    """Values as they appear in a config hash: floats that are integers stay distinct from ints
    only through their type, so 1 and 1.0 hash the same (both mean the same to the trainer)."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _canonical(v) for k, v in value.items()}
    return str(value)


def _freeze(mapping: Mapping[str, Any] | None) -> tuple[tuple[str, Any], ...]:
    items = []
    for k, v in sorted((mapping or {}).items()):
        items.append((str(k), tuple(v) if isinstance(v, list) else v))
    return tuple(items)


def marl_profile_file(profile: str) -> Path:
    return REPO_ROOT / "marl" / "profiles" / f"{profile}.toml"


def resolve_training_config(profile: str, overrides: Mapping[str, Any]) -> dict[str, Any]:
    """The training configuration a ``socialdrive train --profile P --set k=v ...`` call runs.

    Uses marl's own resolver (``marl.config.load_config``: dataclass defaults, then the profile,
    then the overrides), so two spellings of the same configuration share one run; an unknown or
    invalid key is marl's ``ValueError`` naming it. Without marl (tests of the machinery) the
    profile file's content hash plus the overrides stand in, which still changes whenever the
    profile does, so a stale run is never reused for a changed profile."""
    try:
        from socialdrive.marl.config import load_config  # type: ignore
    except ImportError:
        load_config = None
    if load_config is not None and marl_profile_file(profile).exists():
        return {"resolved": _canonical(load_config(profile=profile, overrides=dict(overrides)).key_dict())}
    path = marl_profile_file(profile)
    text = path.read_text() if path.exists() else ""
    return {"profile": profile, "profile_sha": fingerprint(text, 16), "set": _canonical(dict(overrides))}


@functools.lru_cache(maxsize=4096)
def _resolved_cached(profile: str, overrides: tuple) -> dict[str, Any]:
    return resolve_training_config(profile, {k: (list(v) if isinstance(v, tuple) else v) for k, v in overrides})


@dataclass(frozen=True)
class TrainSpec:
    """One training run: ``socialdrive train --profile PROFILE --set k=v ... [--init-from RUN]``."""

    profile: str
    overrides: tuple[tuple[str, Any], ...] = ()
    init_from: "TrainSpec | None" = None

    @classmethod
    def make(
        cls, profile: str, overrides: Mapping[str, Any] | None = None, init_from: "TrainSpec | None" = None
    ) -> "TrainSpec":
        return cls(profile=profile, overrides=_freeze(overrides), init_from=init_from)

    @classmethod
    def checkpoint(cls, path: str | os.PathLike) -> "TrainSpec":
        """An existing run folder (e.g. a shipped checkpoint under data/reference/): evaluated,
        never trained."""
        return cls(profile=EXTERNAL, overrides=(("path", str(Path(path).resolve())),))

    @property
    def external(self) -> bool:
        return self.profile == EXTERNAL

    @property
    def settings(self) -> dict[str, Any]:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.overrides}

    def resolved(self) -> dict[str, Any]:
        if self.external:
            path = Path(self.settings["path"])
            cfg_file = path / "config.json"
            return {
                "checkpoint": str(path),
                "config_sha": fingerprint(cfg_file.read_text(), 16) if cfg_file.exists() else None,
            }
        cfg = dict(_resolved_cached(self.profile, self.overrides))
        if self.init_from is not None:
            cfg["init_from"] = self.init_from.key
        return cfg

    @property
    def key(self) -> str:
        return fingerprint(self.resolved())

    def depends_on(self) -> list["TrainSpec"]:
        return [] if self.init_from is None else [self.init_from]


@dataclass(frozen=True)
class EvalSpec:
    """One evaluation: ``socialdrive evaluate --checkpoint RUN --scenario S --behavior B ...``.

    ``labels`` become columns of the results table (e.g. ``mode``, ``level``, ``n_avs``)."""

    study: str
    cell: str
    train: TrainSpec
    scenario: str
    behavior: str
    episodes: int
    seed: int = 0
    safe_th: float | None = None
    presets: str | None = None
    labels: tuple[tuple[str, Any], ...] = ()
    options: tuple[tuple[str, Any], ...] = ()  # further evaluate settings: EVAL_OPTIONS

    @classmethod
    def make(
        cls,
        study: str,
        cell: str,
        train: TrainSpec,
        scenario: str,
        behavior: str,
        episodes: int,
        seed: int = 0,
        safe_th: float | None = None,
        presets: str | None = None,
        labels: Mapping[str, Any] | None = None,
        options: Mapping[str, Any] | None = None,
    ) -> "EvalSpec":
        if int(episodes) < 1:
            raise ValueError(f"episodes={episodes!r} must be >= 1")
        unknown = set(options or {}) - set(EVAL_OPTIONS)
        if unknown:
            raise ValueError(
                f"unknown evaluation option(s) {', '.join(sorted(unknown))}; accepted: {', '.join(EVAL_OPTIONS)}"
            )
        return cls(
            study=study,
            cell=cell,
            train=train,
            scenario=scenario,
            behavior=behavior,
            episodes=int(episodes),
            seed=int(seed),
            safe_th=None if safe_th is None else float(safe_th),
            presets=presets,
            labels=_freeze(labels),
            options=_freeze({k: _eval_option(k, v) for k, v in (options or {}).items() if v is not None}),
        )

    @property
    def key(self) -> str:
        """Identifies what is evaluated (not which study asks), so studies share evaluations."""
        presets_sha = fingerprint(Path(self.presets).read_text(), 16) if self.presets else None
        ident = {
            "train": self.train.key,
            "scenario": self.scenario,
            "behavior": self.behavior,
            "episodes": self.episodes,
            "seed": self.seed,
            "safe_th": self.safe_th,
            "presets": presets_sha,
        }
        if self.options:  # only when set, so the keys of evaluations without options stay as they were
            ident["options"] = dict(self.options)
        return fingerprint(ident)
