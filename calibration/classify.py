"""Classify any parameter set with the classifier stored in a calibrated presets file.

The presets file written by a sweep holds the classifier (``calibration.classifier``) and the
probe protocol it was fitted under; ``classify_params`` simulates that protocol for the given
``DriverParams`` and applies the rule, so a new parameter set is judged exactly as the sweep's
samples were.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Mapping

from socialdrive.traffic import presets as _presets
from socialdrive.traffic.checks import check_int
from socialdrive.traffic.params import DriverParams

from . import classifier as _classifier
from .classifier import Classifier, StyleClassifier
from .protocol import Protocol, aggregate, run_sample


def shipped_presets(scenario: str) -> Path:
    """The calibrated presets file shipped for a scenario: package data
    ``calibration/presets/SCENARIO.json``, found through ``importlib.resources`` so that a regular
    (non-editable) install has it too."""
    from importlib.resources import files

    return Path(str(files(__package__) / "presets" / f"{scenario}.json"))


def parse_params(text: str) -> DriverParams:
    """A JSON object of DriverParams fields; missing fields take the moderate preset's values."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(
            f"--params is not valid JSON ({exc.msg} at position {exc.pos}); "
            "give an object such as '{\"time_headway\": 0.5}'"
        ) from None
    if not isinstance(data, dict):
        raise ValueError("--params must be a JSON object such as '{\"time_headway\": 0.5}'")
    return DriverParams.from_dict(data, base=_presets.paper()["moderate"])


def as_driver_params(params: DriverParams | Mapping[str, float]) -> DriverParams:
    """``params`` as a DriverParams: one as is, a dict of its fields with the missing ones taken
    from the moderate preset (as ``--params``); an unknown field is a ``ValueError`` naming the
    accepted ones, anything else a ``TypeError``.

    >>> as_driver_params({"time_headway": 0.5}).time_headway
    0.5
    """
    if isinstance(params, DriverParams):
        return params
    if isinstance(params, Mapping):
        return DriverParams.from_dict(params, base=_presets.paper()["moderate"])
    raise TypeError(
        f'params must be a DriverParams or a dict of its fields (e.g. {{"time_headway": 0.5}}), '
        f"got {type(params).__name__}"
    )


def load_classifier(
    path: str | Path, scenario: str | None = None
) -> tuple[Classifier | StyleClassifier, dict[str, Any]]:
    """The classifier and provenance of a calibrated presets file (a ``PresetsFileError`` /
    ``ValueError`` naming the file when it is not one, or was calibrated on another scenario)."""
    doc = _presets.read(path)
    raw = doc.get("classifier")
    if raw is None:
        raise _presets.PresetsFileError(
            f"{str(path)!r} holds presets but no classifier (write one with `socialdrive calibrate`)"
        )
    try:
        clf = _classifier.from_dict(raw)
        Protocol.from_dict(clf.protocol)
    except (ValueError, TypeError) as exc:
        raise _presets.PresetsFileError(f"{str(path)!r}: classifier: {exc}") from None
    provenance = doc.get("provenance") or {}
    calibrated_on = clf.protocol.get("scenario")
    if scenario is not None and calibrated_on != scenario:
        raise ValueError(
            f"{str(path)!r} was calibrated on scenario {calibrated_on!r}, not {scenario!r}; "
            f"give --presets of a {scenario} sweep"
        )
    return clf, provenance


def classify_params(
    params: DriverParams | Mapping[str, float],
    scenario: str,
    presets_path: str | Path | None = None,
    seeds: int | None = None,
    backend: str | None = None,
) -> dict[str, Any]:
    """Simulate the stored protocol for ``params`` and classify.

    Returns ``{"behavior", "lateral", "longitudinal", "score", "score_lateral",
    "score_longitudinal", "thresholds", "seeds", "backend", "presets"}`` and the figures
    (``sle_l``, ``sle_o``, the lateral ones, ``lane_changes_per_vehicle_minute`` ...).
    ``behavior`` is the single label: the combination of the two axes (scores in moderate bands,
    classes at -1/2, +1/2; ``calibration.classifier``). A presets file with a one-score
    classifier (format 1) gives ``lateral`` = ``longitudinal`` = None. ``params``: a DriverParams
    or a dict of its fields (``as_driver_params``)."""
    params = as_driver_params(params)
    path = Path(presets_path) if presets_path else shipped_presets(scenario)
    clf, _ = load_classifier(path, scenario)
    protocol = Protocol.from_dict(clf.protocol)
    if backend is not None:
        protocol = protocol.replace(backend=backend)
    n = check_int("seeds", seeds if seeds is not None else (clf.seeds or 3), low=1)
    agg = aggregate(run_sample(params, protocol, n), protocol.aggregate)
    figures = {k: agg[k] for k in agg}
    if isinstance(clf, StyleClassifier):
        s = clf.scores(agg)
        classes = clf.classes(agg)
        head = {
            "behavior": classes["behavior"],
            "lateral": classes["lateral"],
            "longitudinal": classes["longitudinal"],
            "score": float(s["combined"]),
            "score_lateral": float(s["lateral"]),
            "score_longitudinal": float(s["longitudinal"]),
        }
    else:
        score = clf.score(agg["sle_l"], agg["sle_o"])
        head = {
            "behavior": clf.classify_score(score),
            "lateral": None,
            "longitudinal": None,
            "score": float(score),
            "score_lateral": None,
            "score_longitudinal": None,
        }
    return {
        **head,
        "thresholds": list(clf.thresholds),
        "seeds": n,
        "backend": protocol.backend,
        "presets": str(path),
        **figures,
    }


def classify_presets(
    presets: Mapping[str, DriverParams], scenario: str, presets_path: str | Path | None = None, seeds: int | None = None
) -> dict[str, str]:
    """Class (the single label) of each named parameter set (e.g. the paper's Table 3)."""
    return {name: classify_params(p, scenario, presets_path, seeds)["behavior"] for name, p in presets.items()}


def classify_axes(
    presets: Mapping[str, DriverParams], scenario: str, presets_path: str | Path | None = None, seeds: int | None = None
) -> dict[str, dict[str, str]]:
    """``{"lateral", "longitudinal", "behavior"}`` classes of each named parameter set."""
    out = {}
    for name, p in presets.items():
        r = classify_params(p, scenario, presets_path, seeds)
        out[name] = {k: r[k] for k in ("lateral", "longitudinal", "behavior")}
    return out
