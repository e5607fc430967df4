"""From a finished sweep's rows to the two-axis classifier, the calibrated presets and the outputs.

The classifier (``calibration.classifier.StyleClassifier``): a longitudinal axis on SLE_l, SLE_o
anchored on the moderate preset with each paper preset's IDM fields, a lateral axis on the
lane-change figures anchored on the moderate preset with each paper preset's MOBIL fields
(``calibration.sweep.axis_anchors``); every sample gets ``(lateral, longitudinal)`` classes and
the single label of their combination.

Representative preset of a class, in two steps:

1. *Candidates*: the class's ``CANDIDATES`` samples nearest the paper preset of that name in the
   plane of the two band-unit scores (``StyleClassifier.z``), among the samples of that class on
   both axes (else among those whose combined label is the class; else the nearest to the paper
   preset's combined score, noted).
2. *Selection on fresh episodes*: the candidates and the three paper presets are simulated on
   episodes the sweep did not use (run seed + 1, ``max(12, 2 seeds)`` episodes); the preset is
   the candidate nearest (in that plane) to its paper preset on those same episodes among the
   candidates whose class there, relative to the paper presets (``relative_class``: the anchor
   rule with the anchors re-measured, on the combined score), is their own; if none is, the
   nearest of all (noted in ``notes``).

Then *confirmation* on a third set of episodes (run seed + 2), again beside the paper presets:
``validation`` records for each preset its figures, its classes by the stored rule (``lateral``,
``longitudinal``, ``behavior``) and relative to the paper presets on those episodes
(``behavior_relative``).

Why not simpler. Per-field medians of the members: for the tail classes (aggressive,
conservative) each field's median lies nearer the boundary than the members, and the median
aggressive preset of a 1,000-sample merge sweep re-simulated as moderate. The member nearest
the median of the members: a tail class's members crowd at its boundary, so its median does
too, and a sample measured on 3 episodes was partly lucky to be in the class. The anchor lies as
deep in its class as the rule allows.
Why relative: which episodes are used shifts every figure together (some starts leave more
slower traffic to pass), so a fixed threshold carries the sweep's episode set with it; the order
relative to the paper presets under the same traffic does not. Fields neither score responds to
(``calibration.identifiability``: across its range the field moves neither axis score by a fifth
of the moderate band, or not beyond noise) would keep the chosen sample's arbitrary draw; they
take the paper preset's value instead, before the confirmation, and ``summary.md`` and the
provenance list them.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from socialdrive.traffic import presets as _presets
from socialdrive.traffic.params import FIELD_RANGES, DriverParams

from . import classifier as _classifier
from .protocol import (
    FEATURES,
    LATERAL_FEATURES,
    LONGITUDINAL_FEATURES,
    TRAFFIC_FIGURES,
    Protocol,
    aggregate,
    score_trajectory,
    simulate_many,
)

VALIDATION_SEEDS = 12
CANDIDATES = 8  # samples per class tried as its representative
SELECTION_SEEDS = 12  # fresh episodes on which the candidates are compared
AGGREGATE_COLUMNS = (*FEATURES, *TRAFFIC_FIGURES)
#: the band-unit score columns of a fitted sweep's samples, and the class column of each
SCORE_COLUMNS = {"score_lateral": "lateral", "score_longitudinal": "longitudinal", "score": "behavior"}


def package_version() -> str:
    try:
        from importlib.metadata import version

        return version("socialdrive")
    except Exception:
        return "unknown"


def aggregate_samples(rows, how: str = "trimmed"):
    """One row per sample: parameters, role, name and ``calibration.protocol.aggregate``'s figures."""
    import pandas as pd

    out = []
    for sid, group in rows.groupby("sample", sort=False):
        first = group.iloc[0]
        rec = {
            "sample": int(sid),
            "role": first["role"],
            "name": first["name"],
            **{f: float(first[f]) for f in FIELD_RANGES},
            "seeds": int(len(group)),
        }
        rec.update(aggregate(group.to_dict("records"), how))
        out.append(rec)
    return pd.DataFrame(out)


def _figures(frame) -> dict[str, np.ndarray]:
    return {f: frame[f].to_numpy(dtype=float) for f in FEATURES}


def fit_classifier(
    samples,
    protocol: Protocol,
    seeds: int,
    lateral_features=LATERAL_FEATURES,
    longitudinal_features=LONGITUDINAL_FEATURES,
) -> _classifier.StyleClassifier:
    """The two axes fitted on the sweep rows of ``samples`` with the axis anchors' rows as anchors;
    the paper presets' figures and band-unit scores stored as the classifier's ``anchors``."""
    sweep = samples[samples["role"] == "sweep"]

    def anchors(role: str, names) -> dict[str, dict[str, float]]:
        part = samples[samples["role"] == role]
        return {r["name"]: {f: float(r[f]) for f in names} for _, r in part.iterrows()}

    axes = {}
    for axis, role, names in (
        ("lateral", "anchor_lateral", tuple(lateral_features)),
        ("longitudinal", "anchor_longitudinal", tuple(longitudinal_features)),
    ):
        axes[axis] = _classifier.fit_axis(
            {f: sweep[f] for f in names},
            names,
            anchors=anchors(role, names),
            protocol=protocol.to_dict(),
            seeds=seeds,
            axis=axis,
        )
    clf = _classifier.StyleClassifier(**axes, protocol=protocol.to_dict(), seeds=seeds)
    paper = anchors("anchor", tuple(dict.fromkeys((*lateral_features, *longitudinal_features))))
    stored = {
        n: {**v, **{f"score_{k}" if k != "combined" else "score": s for k, s in clf.scores(v).items()}}
        for n, v in paper.items()
    }
    return _classifier.StyleClassifier(
        **axes,
        anchors=stored,
        protocol=protocol.to_dict(),
        seeds=seeds,
        note="; ".join(n for n in (axes["lateral"].note, axes["longitudinal"].note) if n),
    )


def score_samples(samples, clf: _classifier.StyleClassifier):
    """``samples`` with the band-unit scores (``SCORE_COLUMNS``) and the classes ``lateral``,
    ``longitudinal``, ``behavior`` added."""
    samples = samples.copy()
    s = clf.scores(_figures(samples))
    samples["score_lateral"], samples["score_longitudinal"], samples["score"] = (
        s["lateral"],
        s["longitudinal"],
        s["combined"],
    )
    for column, label in SCORE_COLUMNS.items():
        samples[label] = _classifier.classify_band_units(samples[column].to_numpy())
    return samples


def candidates(samples, clf: _classifier.StyleClassifier, k: int) -> tuple[dict[str, list[int]], list[str]]:
    """Class -> row positions (in the sweep rows, sorted by sample id) of its ``k`` samples
    nearest the paper preset of that name in the (lateral, longitudinal) band-unit plane, nearest
    first; and notes (module docstring)."""
    sweep = samples[samples["role"] == "sweep"].reset_index(drop=True)
    z = clf.z(_figures(sweep))
    out, notes = {}, []
    for name in _classifier.CLASSES:
        anchor = clf.anchors.get(name)
        both = ((sweep["lateral"] == name) & (sweep["longitudinal"] == name)).to_numpy()
        member = both if both.any() else (sweep["behavior"] == name).to_numpy()
        if not both.any() and member.any():
            notes.append(
                f"no sample is {name} on both axes; {name} candidates are samples whose combined label is {name}"
            )
        if member.any():
            centre = (
                np.array([anchor["score_lateral"], anchor["score_longitudinal"]])
                if anchor
                else np.median(z[member], axis=0)
            )
            dist = np.where(member, np.linalg.norm(z - centre, axis=1), np.inf)
        else:
            target = anchor["score"] if anchor else 0.0
            dist = np.abs(sweep["score"].to_numpy() - target)
            notes.append(f"no sample classified {name}; its candidates are the samples nearest its anchor's score")
        order = np.argsort(dist, kind="stable")  # ties: the lowest sample id
        out[name] = [int(i) for i in order[:k] if np.isfinite(dist[i])]
    return out, notes


def _params_of(row) -> DriverParams:
    return DriverParams(**{f: float(row[f]) for f in FIELD_RANGES})


def _score_in_process(params: list[DriverParams], protocol: Protocol, seeds: int) -> list[list[dict]]:
    return [[score_trajectory(tr, protocol) for tr in trajs] for trajs in simulate_many(params, protocol, seeds)]


def _combined(clf, agg: Mapping[str, float]) -> float:
    """The single-label score of one sample's figures, for either kind of classifier."""
    if isinstance(clf, _classifier.StyleClassifier):
        return float(clf.score(agg))
    return float(clf.score(agg["sle_l"], agg["sle_o"]))


def simulate_beside_anchors(params: list[DriverParams], protocol: Protocol, seeds: int, clf, score_many=None):
    """Simulate ``params`` and the paper presets on the same episodes: (aggregates of params,
    anchor scores, anchor aggregates). Scores are the single label's (the combined band-unit score
    of a two-axis classifier). ``score_many(params, protocol, seeds)`` -> per parameter set its
    per-episode rows (default: in this process; the sweep passes its executor)."""
    paper = _presets.paper()
    score_many = score_many or _score_in_process
    per_set = score_many(list(params) + [paper[n] for n in _classifier.CLASSES], protocol, seeds)
    scored = [aggregate(rows, protocol.aggregate) for rows in per_set]
    anchors = dict(zip(_classifier.CLASSES, scored[len(params) :]))
    anchor_scores = {n: _combined(clf, a) for n, a in anchors.items()}
    return scored[: len(params)], anchor_scores, anchors


def representative_presets(
    samples, clf: _classifier.StyleClassifier, protocol: Protocol, seeds: int, score_many=None
) -> tuple[dict[str, DriverParams], dict[str, dict[str, Any]], list[str]]:
    """Class -> calibrated DriverParams, class -> how it was chosen, notes (module docstring)."""
    sweep = samples[samples["role"] == "sweep"].reset_index(drop=True)
    cands, notes = candidates(samples, clf, CANDIDATES)
    flat = [(name, i) for name in _classifier.CLASSES for i in cands[name]]
    select = protocol.replace(seed=protocol.seed + 1)
    scored, anchor_scores, anchor_aggs = simulate_beside_anchors(
        [_params_of(sweep.loc[i]) for _, i in flat], select, seeds, clf, score_many
    )
    presets, chosen = {}, {}
    for name in _classifier.CLASSES:
        tried = [(i, agg) for (n, i), agg in zip(flat, scored) if n == name]
        # Nearest, on the fresh episodes, to the paper preset on the same episodes, among the
        # candidates that are in their class there; the nearest of all if none is.
        target = clf.z(anchor_aggs[name])[0]
        dist = np.array([np.linalg.norm(clf.z(a)[0] - target) for _, a in tried])
        ok = np.array([relative_class(clf.score(a), anchor_scores) == name for _, a in tried])
        if not ok.any():
            notes.append(f"no {name} candidate stayed {name} on fresh episodes; took the one nearest its anchor there")
        j = int(np.argmin(np.where(ok, dist, np.inf))) if ok.any() else int(np.argmin(dist))
        i = tried[j][0]
        presets[name] = _params_of(sweep.loc[i])
        chosen[name] = {
            "sample": int(sweep.loc[i, "sample"]),
            "candidate": j + 1,
            "candidates": len(tried),
            "selection_run_seed": select.seed,
        }
    return presets, chosen, notes


def relative_class(score: float, anchor_scores: Mapping[str, float]) -> str:
    """The class by the anchor rule with the anchors measured on the same episodes as ``score``:
    midpoints between the conservative, moderate and aggressive anchor scores."""
    c, m, a = (anchor_scores[n] for n in ("conservative", "moderate", "aggressive"))
    if not c < m < a:
        return "unordered anchors"
    return "conservative" if score < (c + m) / 2 else "aggressive" if score > (m + a) / 2 else "moderate"


def sle_series(trajectory, protocol: Protocol, vehicle: int):
    """(time, SLE_l(t), SLE_o(t)) of one vehicle of a trajectory."""
    from socialdrive.centrality import closeness_centrality, degree_centrality, sle

    cc = closeness_centrality(trajectory.positions, protocol.radius)[:, vehicle]
    cd = degree_centrality(trajectory.positions, trajectory.speeds, protocol.radius)[:, vehicle]
    ok = ~np.isnan(cc)
    t = trajectory.time[ok]
    return t, sle(cc[ok], trajectory.dt), sle(cd[ok], trajectory.dt)


def identifiability(samples, names, bins: int = 10):
    """Axis -> the ``calibration.identifiability.sensitivity`` table of each band-unit score
    (``lateral``, ``longitudinal``, ``combined``) over the sweep rows of a scored ``samples``, and
    field -> identified (on either axis)."""
    from .identifiability import sensitivity

    sweep = samples[samples["role"] == "sweep"]
    tables = {}
    for column, axis_features, label in (
        ("score_lateral", LATERAL_FEATURES, "lateral"),
        ("score_longitudinal", LONGITUDINAL_FEATURES, "longitudinal"),
        ("score", LONGITUDINAL_FEATURES + LATERAL_FEATURES, "combined"),
    ):
        tables[label] = sensitivity(sweep, names, band=1.0, bins=bins, score=column, features=axis_features)
    identified = {
        f: any(bool(t.set_index("field").loc[f, "identified"]) for k, t in tables.items() if k != "combined")
        for f in names
    }
    return tables, identified


def finish(config, out_dir: str | Path, figures: bool = True, score_many=None) -> dict[str, Any]:
    """Fit the classifier on the sweep in ``out_dir`` and write sweep.parquet, samples.parquet,
    presets.json, figures/ and summary.md. Returns the fit's figures (classes, anchors,
    validation). ``score_many``: how the validation episodes are simulated (default: in this process)."""
    from socialdrive.traffic.atomic import atomic_parquet

    from . import figures as _figures
    from .anchors import ANCHOR_ROLES
    from .identifiability import keep_identified
    from .parts import read_rows
    from .summary import write_summary

    out = Path(out_dir)
    rows = read_rows(out)
    expected = config.samples if config.sampler != "grid" else len(config.space.sample(config.samples, "grid"))
    samples = aggregate_samples(rows, config.protocol.aggregate)
    n_sweep = int((samples["role"] == "sweep").sum()) if len(samples) else 0
    n_anchors = sum(len(v) for v in ANCHOR_ROLES.values())
    n_anchor = int(samples["role"].isin(list(ANCHOR_ROLES)).sum()) if len(samples) else 0
    if n_sweep < expected or n_anchor < n_anchors:
        raise ValueError(
            f"the sweep in {str(out)!r} is not finished ({n_sweep} of {expected} samples, "
            f"{n_anchor} of {n_anchors} anchors); run the same command again to resume"
        )
    protocol = config.protocol
    clf = fit_classifier(samples, protocol, config.seeds)
    samples = score_samples(samples, clf)
    n_valid = max(VALIDATION_SEEDS, config.seeds)
    presets, chosen, notes = representative_presets(
        samples, clf, protocol, max(SELECTION_SEEDS, 2 * config.seeds), score_many
    )
    # Fields neither axis score responds to keep the paper preset's value, not the sample's draw.
    tables, identified = identifiability(samples, config.space.names)
    presets, kept = keep_identified(presets, _presets.paper(), identified)

    # Confirmation on a third set of episodes, beside the paper presets.
    confirm = protocol.replace(seed=protocol.seed + 2)
    names = list(presets)
    scored, anchor_scores, anchor_aggs = simulate_beside_anchors(
        [presets[n] for n in names], confirm, n_valid, clf, score_many
    )
    # One recorded episode per preset for the SLE time-series figure (the confirmation's first).
    first = simulate_many([presets[n] for n in names], confirm, 1)
    validation, series = {}, {}
    for name, agg, trajs in zip(names, scored, first):
        s = clf.scores(agg)
        validation[name] = {
            **agg,
            "score": s["combined"],
            "score_lateral": s["lateral"],
            "score_longitudinal": s["longitudinal"],
            **clf.classes(agg),
            "behavior_relative": relative_class(s["combined"], anchor_scores),
            **chosen[name],
            "run_seed": confirm.seed,
            "seeds": n_valid,
        }
        series[name] = sle_series(trajs[0], confirm, int(protocol.probe_vehicles[0]))
    validation_anchors = {
        n: {
            "score": anchor_scores[n],
            **{f"score_{k}": v for k, v in clf.scores(a).items() if k != "combined"},
            **clf.classes(a),
            "lane_changes_per_vehicle_minute": a["lane_changes_per_vehicle_minute"],
        }
        for n, a in anchor_aggs.items()
    }

    sweep_rows = samples["role"] == "sweep"
    provenance = {
        "scenario": protocol.scenario,
        "samples": config.samples,
        "seeds": config.seeds,
        "backend": protocol.backend,
        "package_version": package_version(),
        "sampler": config.sampler,
        "sampler_seed": int(config.seed),
        "space": config.space.to_dict(),
        "protocol": protocol.to_dict(),
        "representative": "the nearest of the class's samples to the paper preset in the (lateral, "
        "longitudinal) score plane that stays in its class on fresh episodes, "
        "relative to the paper presets",
        "class_counts": {n: int((samples.loc[sweep_rows, "behavior"] == n).sum()) for n in _classifier.CLASSES},
        "axis_class_counts": {
            axis: {n: int((samples.loc[sweep_rows, axis] == n).sum()) for n in _classifier.CLASSES}
            for axis in _classifier.AXES
        },
        "validation": {
            n: {k: (float(v) if not isinstance(v, str) else v) for k, v in d.items()} for n, d in validation.items()
        },
        "validation_anchors": validation_anchors,
        "identifiability": {
            "method": "effect of each varied field on each band-unit score (range of its "
            "10 quantile-bin means, fields in order of eta^2, each one's effect "
            "removed before the next) above its 99 % permutation quantile and "
            ">= 0.2 moderate bands; a field is kept when identified on the "
            "lateral or the longitudinal score",
            "scores": {
                axis: {
                    r["field"]: {k: (bool(v) if k == "identified" else float(v)) for k, v in r.items() if k != "field"}
                    for r in t.to_dict("records")
                }
                for axis, t in tables.items()
            },
            "fields": {f: {"identified": bool(v)} for f, v in identified.items()},
            "reference_values_kept": kept,
        },
        "notes": notes,
    }
    os.chmod(_presets.save(presets, out / "presets.json", classifier=clf.to_dict(), provenance=provenance), 0o644)

    table = rows.merge(samples[["sample", *SCORE_COLUMNS, *SCORE_COLUMNS.values()]], on="sample", how="left")
    atomic_parquet(table, out / "sweep.parquet")
    atomic_parquet(samples, out / "samples.parquet")

    if figures:
        fig_dir = out / "figures"
        sweep_view = samples[sweep_rows]
        paper_points = {n: (a["sle_l"], a["sle_o"]) for n, a in clf.anchors.items()}
        _figures.sle_scatter(
            sweep_view,
            paper_points,
            {n: (v["sle_l"], v["sle_o"]) for n, v in validation.items()},
            fig_dir / "sle_scatter.png",
            title=f"{protocol.scenario}: SLE of {len(sweep_view)} samples",
            how=f"{protocol.statistic} over the episode, {protocol.aggregate} over probes and seeds; "
            "colour: the combined class",
        )
        _figures.params_vs_score(
            sweep_view, config.space.names, fig_dir / "params_vs_score.png", _classifier.BAND_THRESHOLDS
        )
        for axis in _classifier.AXES:
            view = sweep_view.assign(score=sweep_view[f"score_{axis}"], behavior=sweep_view[axis])
            _figures.params_vs_score(
                view, config.space.names, fig_dir / f"params_vs_{axis}_score.png", _classifier.BAND_THRESHOLDS
            )
        _figures.sle_timeseries(series, fig_dir / "sle_timeseries.png")
    write_summary(out / "summary.md", config, samples, clf, presets, validation, provenance)
    return {
        "classifier": clf.to_dict(),
        "presets": {n: p.to_dict() for n, p in presets.items()},
        "validation": validation,
        "class_counts": provenance["class_counts"],
        "axis_class_counts": provenance["axis_class_counts"],
    }
