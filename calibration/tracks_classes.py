"""Classes, stability and presets of recorded drivers (``calibration.tracks``, step 6): the
parameters a driver is classified with (identified fields only), the classification under a
presets file's protocol, the stability over resamples, the class presets with their ``spread``,
and the two figures.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

from socialdrive.traffic.params import FIELD_RANGES, DriverParams

from .classifier import CLASSES
from .idm_fit import FIT_FIELDS
from .tracks_mobil import MOBIL_FIELDS

if TYPE_CHECKING:  # the configuration lives with the pipeline, which imports this module
    from .tracks import TracksConfig


def driver_params(row, reference: DriverParams, mobil: Mapping[str, float] | None = None) -> DriverParams:
    """The DriverParams that classify a recorded driver: its *identified* fields (``<field>`` where
    ``<field>_identified``), MOBIL fields from ``mobil``, every other field at ``reference`` (the
    class-neutral moderate preset): a field the recording does not pin down must not move the
    class."""
    values = reference.to_dict()
    for name in FIT_FIELDS:
        value = row.get(name, np.nan)
        if bool(row.get(f"{name}_identified", False)) and value is not None and np.isfinite(value):
            values[name] = float(value)
    for name, value in (mobil or {}).items():
        values[name] = float(value)
    return DriverParams(**values)


def neutral_fields(row) -> str:
    """The fitted fields a driver is classified at the class-neutral value for (not identified)."""
    return ", ".join(f for f in FIT_FIELDS if not bool(row.get(f"{f}_identified", False)))


def resample_params(
    row,
    reference: DriverParams,
    rng,
    bounds: Mapping[str, tuple[float, float]],
    mobil: Mapping[str, float] | None = None,
) -> DriverParams:
    """:func:`driver_params` with each identified field drawn from its interval: log-normal,
    median the estimate, log standard deviation ``log(hi / lo) / (2 x 1.96)``, within ``bounds``
    (fields drawn independently: the intervals are marginal)."""
    values = driver_params(row, reference, mobil).to_dict()
    for name in FIT_FIELDS:
        if bool(row.get(f"{name}_identified", False)):
            sd = math.log(float(row[f"{name}_hi"]) / float(row[f"{name}_lo"])) / (2 * 1.96)
            draw = math.exp(math.log(float(row[name])) + sd * rng.standard_normal())
            values[name] = float(np.clip(draw, *bounds[name]))
    return DriverParams(**values)


def classify_drivers(
    params: list[DriverParams],
    presets_path,
    config: TracksConfig,
    progress: bool = True,
    seed_offset: int = 0,
    seeds: int | None = None,
    desc: str = "classify",
):
    """Class of each parameter set by the presets file's classifier, simulated under its protocol
    (seeds ``protocol.seed + seed_offset`` on, ``seeds`` of them, default ``config.seeds``) beside
    the paper presets (``calibration.fit.simulate_beside_anchors``): (classes relative to the
    anchors, stored-rule classes, scores, SLE_l, SLE_o, classifier)."""
    from tqdm.auto import tqdm

    from .classify import load_classifier
    from .fit import relative_class, simulate_beside_anchors
    from .protocol import Protocol

    clf, _ = load_classifier(presets_path)
    protocol = Protocol.from_dict(clf.protocol)
    if seed_offset:
        protocol = protocol.replace(seed=protocol.seed + seed_offset)
    rel, stored, scores, sle_l, sle_o = [], [], [], [], []
    for i in tqdm(range(0, len(params), config.batch), desc=desc, unit="batch", disable=not progress, leave=False):
        scored, anchor_scores, _ = simulate_beside_anchors(
            params[i : i + config.batch], protocol, seeds or config.seeds, clf
        )
        for agg in scored:
            # the two-axis classifier scores the whole figures mapping (its combination, on the
            # anchors' scale); a single-axis one from before scores (SLE_l, SLE_o)
            s = clf.score(agg) if hasattr(clf, "scores") else clf.score(agg["sle_l"], agg["sle_o"])
            scores.append(float(s))
            stored.append(clf.classify_score(s))
            rel.append(relative_class(s, anchor_scores))
            sle_l.append(agg["sle_l"])
            sle_o.append(agg["sle_o"])
    return rel, stored, scores, sle_l, sle_o, clf


def class_stability(
    drivers,
    classes: list[str],
    reference: DriverParams,
    presets_path,
    config: TracksConfig,
    mobil: Mapping[int, Mapping[str, float]] | None = None,
    progress: bool = True,
):
    """(stability per driver, (drivers, resamples) classes): resample ``b`` draws every driver's
    identified fields from their intervals (:func:`resample_params`, seed ``config.fit.seed + b``)
    and classifies the draws on one protocol episode of seed ``protocol.seed + 1000 + b`` (other
    episodes than the classification's); stability = share of resamples giving ``classes``."""
    n, b_total = len(drivers), int(config.resamples)
    table = np.empty((n, b_total), dtype=object)
    records = drivers.to_dict("records")
    for b in range(b_total):
        rng = np.random.default_rng(config.fit.seed + b)
        params = [
            resample_params(r, reference, rng, config.fit.bounds, (mobil or {}).get(int(r["vehicle"]))) for r in records
        ]
        rel, stored, *_ = classify_drivers(
            params,
            presets_path,
            config,
            progress=progress,
            seed_offset=1000 + b,
            seeds=1,
            desc=f"stability {b + 1}/{b_total}",
        )
        table[:, b] = [r if r in CLASSES else s for r, s in zip(rel, stored)]
    if not b_total:
        return np.full(n, np.nan), table
    stability = np.array([float(np.mean(table[i] == classes[i])) for i in range(n)])
    return stability, table


def class_presets(drivers, reference: Mapping[str, DriverParams], mobil: Mapping[str, Mapping[str, Any]]):
    """(class -> DriverParams (medians of identified values), class -> field -> where it came from,
    class -> field -> standard deviation of the identified values (fields with >= 2 such drivers):
    the presets file's ``spread``)."""
    presets, sources, spread = {}, {}, {}
    for name in CLASSES:
        part = drivers[drivers["behavior"] == name]
        values = reference[name].to_dict()
        src = {f: f"reference preset ({name}): not fitted from tracks" for f in FIELD_RANGES}
        spread[name] = {}
        for f in FIT_FIELDS:
            good = part[part[f"{f}_identified"].astype(bool)] if len(part) else part
            if len(good):
                values[f] = float(np.median(good[f]))
                src[f] = f"median of {len(good)} of {len(part)} drivers (identified)"
                if len(good) >= 2:
                    spread[name][f] = float(np.std(good[f].to_numpy(dtype=float), ddof=1))
                    src[f] += f", spread {spread[name][f]:.3g}"
            else:
                src[f] = f"reference preset ({name}): identified for none of its {len(part)} drivers"
        m = mobil.get(name, {})
        for f in MOBIL_FIELDS:
            if m.get("identified"):
                values[f] = float(m[f])
                src[f] = f"MOBIL fit on the class's {m['accepted']} lane changes, {m['rejected']} stays"
            else:
                src[f] = f"reference preset ({name}): {m.get('reason') or 'no MOBIL fit'}"
        presets[name] = DriverParams(**values)
        sources[name] = src
    return presets, sources, {n: v for n, v in spread.items() if v}


def parameter_figure(drivers, path: Path) -> Path:
    """Distributions of the fitted (identified) parameters per class, one panel per field."""
    from .figures import COLORS, _plt, _save

    plt = _plt()
    fig, axes = plt.subplots(1, len(FIT_FIELDS), figsize=(3.0 * len(FIT_FIELDS), 3.0))
    for ax, f in zip(axes, FIT_FIELDS):
        data, labels, colors = [], [], []
        for name in CLASSES:
            part = drivers[(drivers["behavior"] == name) & drivers[f"{f}_identified"].astype(bool)]
            data.append(part[f].to_numpy() if len(part) else np.array([np.nan]))
            labels.append(f"{name[:4]}\n({len(part)})")
            colors.append(COLORS[name])
        parts = ax.boxplot(
            [x[np.isfinite(x)] if np.isfinite(x).any() else [np.nan] for x in data], patch_artist=True, showfliers=True
        )
        for box, c in zip(parts["boxes"], colors):
            box.set_facecolor(c)
            box.set_alpha(0.6)
        ax.set_xticks(range(1, len(labels) + 1), labels, fontsize=7)
        ax.set_title(f, fontsize=9)
    fig.suptitle("Fitted IDM parameters per class (identified drivers only; n per class)", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def sle_figure(drivers, path: Path, title: str, how: str) -> Path:
    """SLE_l vs SLE_o of the recorded drivers, coloured by class."""
    from .figures import COLORS, _plt, _save

    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    for name in CLASSES:
        part = drivers[drivers["behavior"] == name]
        ax.scatter(part["sle_o"], part["sle_l"], s=12, alpha=0.6, color=COLORS[name], label=f"{name} ({len(part)})")
    ax.set_xlabel("SLE_o = |dC_D/dt| [vehicles/s]")
    ax.set_ylabel("SLE_l = |dC_C/dt| [1/(m s)]")
    ax.set_title(f"{title}\n({how})", fontsize=10)
    ax.legend(fontsize=8)
    return _save(fig, path)
