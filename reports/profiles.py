"""Profiles and experiment grids: data files, read and validated here.

A profile (``smoke`` | ``standard`` | ``paper``) names a scale of the whole experimental suite.
Its shared settings live in ``reports/grids/profiles.toml``; each study's grid is
``reports/grids/STUDY.toml`` with one section per profile. ``load_grid(study, profile)`` returns
the study's section laid over the shared one (the study's keys win; ``train`` tables merge).

>>> g = load_grid("adaptation", "smoke")
>>> g["profile"], g["train_profile"], isinstance(g["eval_episodes"], int)
('smoke', 'smoke', True)
"""

from __future__ import annotations

import copy
import hashlib
import json
from pathlib import Path
from typing import Any

from socialdrive.traffic.checks import check_choice, read_document

GRIDS_DIR = Path(__file__).resolve().parent / "grids"
PROFILES = ("smoke", "standard", "paper")
#: the studies in the order the report shows them
STUDIES = (
    "calibration",
    "adaptation",
    "sensitivity",
    "coordination",
    "transfer",
    "safety",
    "comparison",
    "qualitative",
)
#: keys every profile must set in profiles.toml
_REQUIRED = ("train_profile", "eval_episodes", "eval_seed", "workers")


def check_study(study: str) -> str:
    """A study's name; the message lists ``all`` too, which ``expand_studies`` takes."""
    if study not in STUDIES:
        raise ValueError(f"unknown study {study!r}; accepted: {', '.join(STUDIES)}, all")
    return study


def check_profile(profile: str) -> str:
    return check_choice("profile", profile, PROFILES)


def expand_studies(name: str) -> list[str]:
    """``"all"`` -> every study; ``"a,b"`` -> [a, b]; each name validated."""
    if name == "all":
        return list(STUDIES)
    names = [n.strip() for n in str(name).split(",") if n.strip()]
    if not names:
        raise ValueError(f"no study given; accepted: {', '.join(STUDIES)}, all")
    return [check_study(n) for n in names]


def read_toml(path: Path) -> dict[str, Any]:
    """A grid file's content; a missing file or bad TOML is a one-line ``ValueError`` naming it."""
    return read_document(path, "grid file")


def profile_settings(profile: str, grids_dir: Path | None = None) -> dict[str, Any]:
    """The shared settings of ``profile`` from ``profiles.toml``."""
    check_profile(profile)
    path = Path(grids_dir or GRIDS_DIR) / "profiles.toml"
    doc = read_toml(path)
    if profile not in doc:
        raise ValueError(f"{str(path)!r} has no [{profile}] section")
    section = dict(doc[profile])
    missing = [k for k in _REQUIRED if k not in section]
    if missing:
        raise ValueError(f"{str(path)!r} [{profile}] lacks {', '.join(missing)}")
    section.setdefault("train", {})
    if int(section["eval_episodes"]) < 1:
        raise ValueError(f"{str(path)!r} [{profile}] eval_episodes={section['eval_episodes']!r} must be >= 1")
    return section


def load_grid(study: str, profile: str, grids_dir: Path | None = None) -> dict[str, Any]:
    """The resolved grid of ``study`` under ``profile`` (shared settings + the study's section)."""
    check_study(study)
    grid = copy.deepcopy(profile_settings(profile, grids_dir))
    path = Path(grids_dir or GRIDS_DIR) / f"{study}.toml"
    doc = read_toml(path)
    if profile not in doc:
        raise ValueError(f"grid {str(path)!r} has no [{profile}] section; it defines {', '.join(doc) or 'none'}")
    section = copy.deepcopy(doc[profile])
    train = {**grid.get("train", {}), **section.pop("train", {})}
    grid.update(section)
    grid["train"] = train
    grid["study"] = study
    grid["profile"] = profile
    grid["grid_file"] = str(path)
    return grid


def fingerprint(obj: Any, length: int = 12) -> str:
    """Short, stable hash of a JSON-serialisable object (sorted keys), e.g. a resolved config."""
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:length]
