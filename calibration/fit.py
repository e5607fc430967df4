"""From a finished sweep's rows to the classifier, the calibrated presets and the outputs.

Representative preset of a class, in two steps:

1. *Candidates*: the class's ``CANDIDATES`` samples nearest the class centre in SLE space
   (Euclidean distance of the standardised (z_l, z_o)). The centre is the class's anchor (the
   paper preset of that name under the same protocol): the anchor rule is a nearest-anchor rule
   along the score, so each anchor is the generator of its class; with the tertile rule, the
   per-feature median of the class's members.
2. *Selection on fresh episodes*: the candidates and the three paper presets are simulated on
   episodes the sweep did not use (run seed + 1, ``max(12, 2 seeds)`` episodes); the preset is
   the candidate nearest (z space) to its anchor on those same episodes among the candidates
   whose class there, relative to the paper presets (``relative_class``: the anchor rule with
   the anchors re-measured), is their own; if none is, the nearest of all (noted in ``notes``).

Then *confirmation* on a third set of episodes (run seed + 2), again beside the paper presets:
``validation`` records for each preset its figures, its class by the stored rule
(``behavior``) and relative to the paper presets on those episodes (``behavior_relative``).

Why not simpler. Per-field medians of the members: for the tail classes (aggressive,
conservative) each field's median lies nearer the boundary than the members, and the median
aggressive preset of a 1,000-sample merge sweep re-simulated as moderate. The member nearest
the median of the members: a tail class's members crowd at its boundary, so its median does
too, and a sample measured on 3 episodes was partly lucky to be in the class; on exit the
chosen aggressive preset confirmed as moderate. The anchor lies as deep in its class as the
rule allows.
Why relative: which episodes are used shifts every SLE together (some starts leave more slower
traffic to pass), so a fixed threshold carries the sweep's episode set with it; the order
relative to the paper presets under the same traffic does not. Fields the style estimates do not
respond to (``calibration.identifiability``: across its range the field moves the score by less
than a fifth of the moderate band, or not beyond noise) would keep the chosen sample's arbitrary draw; they take the paper preset's value
instead, before the confirmation, and ``summary.md`` and the provenance list them.
A class without any sample takes the samples nearest its anchor's score as candidates.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from traffic import presets as _presets
from traffic.params import DriverParams, FIELD_RANGES

from . import classifier as _classifier
from .protocol import Protocol, aggregate, score_trajectory, simulate_many

VALIDATION_SEEDS = 12
CANDIDATES = 8  # samples per class tried as its representative
SELECTION_SEEDS = 12  # fresh episodes on which the candidates are compared
AGGREGATE_COLUMNS = ("sle_l", "sle_o", "mean_speed", "lane_changes_per_vehicle_minute", "min_ttc", "crash_rate")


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
        rec = {"sample": int(sid), "role": first["role"], "name": first["name"],
               **{f: float(first[f]) for f in FIELD_RANGES}, "seeds": int(len(group))}
        rec.update(aggregate(group.to_dict("records"), how))
        out.append(rec)
    return pd.DataFrame(out)


def candidates(samples, clf: _classifier.Classifier, k: int) -> tuple[dict[str, list[int]], list[str]]:
    """Class -> row positions (in the sweep rows, sorted by sample id) of its ``k`` samples
    nearest the class centre (its anchor, or the members' median) in z space, nearest first;
    and notes."""
    sweep = samples[samples["role"] == "sweep"].reset_index(drop=True)
    z = clf.z(sweep["sle_l"].to_numpy(), sweep["sle_o"].to_numpy())
    out, notes = {}, []
    for name in _classifier.CLASSES:
        member = (sweep["behavior"] == name).to_numpy()
        if member.any():
            anchor = clf.anchors.get(name)
            if clf.rule == "anchors" and anchor:
                centre = clf.z(anchor["sle_l"], anchor["sle_o"])[0]
            else:
                centre = np.median(z[member], axis=0)
            dist = np.where(member, np.linalg.norm(z - centre, axis=1), np.inf)
        else:
            target = clf.anchors.get(name, {}).get("score", 0.0)
            dist = np.abs(sweep["score"].to_numpy() - target)
            notes.append(f"no sample classified {name}; its candidates are the samples nearest its anchor's score")
        order = np.argsort(dist, kind="stable")  # ties: the lowest sample id
        out[name] = [int(i) for i in order[:k] if np.isfinite(dist[i])]
    return out, notes


def _params_of(row) -> DriverParams:
    return DriverParams(**{f: float(row[f]) for f in FIELD_RANGES})


def _score_in_process(params: list[DriverParams], protocol: Protocol, seeds: int) -> list[list[dict]]:
    return [[score_trajectory(tr, protocol) for tr in trajs] for trajs in simulate_many(params, protocol, seeds)]


def simulate_beside_anchors(params: list[DriverParams], protocol: Protocol, seeds: int, clf, score_many=None):
    """Simulate ``params`` and the paper presets on the same episodes: (aggregates of params,
    anchor scores, anchor aggregates). ``score_many(params, protocol, seeds)`` -> per parameter
    set its per-episode rows (default: in this process; the sweep passes its executor)."""
    paper = _presets.paper()
    score_many = score_many or _score_in_process
    per_set = score_many(list(params) + [paper[n] for n in _classifier.CLASSES], protocol, seeds)
    scored = [aggregate(rows, protocol.aggregate) for rows in per_set]
    anchors = dict(zip(_classifier.CLASSES, scored[len(params):]))
    anchor_scores = {n: clf.score(a["sle_l"], a["sle_o"]) for n, a in anchors.items()}
    return scored[:len(params)], anchor_scores, anchors


def representative_presets(samples, clf: _classifier.Classifier, protocol: Protocol, seeds: int, score_many=None
                           ) -> tuple[dict[str, DriverParams], dict[str, dict[str, Any]], list[str]]:
    """Class -> calibrated DriverParams, class -> how it was chosen, notes (module docstring)."""
    sweep = samples[samples["role"] == "sweep"].reset_index(drop=True)
    cands, notes = candidates(samples, clf, CANDIDATES)
    flat = [(name, i) for name in _classifier.CLASSES for i in cands[name]]
    select = protocol.replace(seed=protocol.seed + 1)
    scored, anchor_scores, anchor_aggs = simulate_beside_anchors(
        [_params_of(sweep.loc[i]) for _, i in flat], select, seeds, clf, score_many)
    presets, chosen = {}, {}
    for name in _classifier.CLASSES:
        tried = [(i, agg) for (n, i), agg in zip(flat, scored) if n == name]
        # Nearest, on the fresh episodes, to the anchor on the same episodes (z space), among the
        # candidates that are in their class there; the nearest of all if none is.
        target = clf.z(anchor_aggs[name]["sle_l"], anchor_aggs[name]["sle_o"])[0]
        dist = np.array([np.linalg.norm(clf.z(a["sle_l"], a["sle_o"])[0] - target) for _, a in tried])
        ok = np.array([relative_class(clf.score(a["sle_l"], a["sle_o"]), anchor_scores) == name for _, a in tried])
        if not ok.any():
            notes.append(f"no {name} candidate stayed {name} on fresh episodes; took the one nearest its anchor there")
        j = int(np.argmin(np.where(ok, dist, np.inf))) if ok.any() else int(np.argmin(dist))
        i = tried[j][0]
        presets[name] = _params_of(sweep.loc[i])
        chosen[name] = {"sample": int(sweep.loc[i, "sample"]), "candidate": j + 1, "candidates": len(tried),
                        "selection_run_seed": select.seed}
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
    from centrality import closeness_centrality, degree_centrality, sle

    cc = closeness_centrality(trajectory.positions, protocol.radius)[:, vehicle]
    cd = degree_centrality(trajectory.positions, trajectory.speeds, protocol.radius)[:, vehicle]
    ok = ~np.isnan(cc)
    t = trajectory.time[ok]
    return t, sle(cc[ok], trajectory.dt), sle(cd[ok], trajectory.dt)


def finish(config, out_dir: str | Path, figures: bool = True, score_many=None) -> dict[str, Any]:
    """Fit the classifier on the sweep in ``out_dir`` and write sweep.parquet, presets.json,
    figures/ and summary.md. Returns the fit's figures (classes, anchors, validation).
    ``score_many``: how the validation episodes are simulated (default: in this process)."""
    from .summary import write_summary
    from traffic.atomic import atomic_parquet

    from .parts import read_rows
    from . import figures as _figures

    out = Path(out_dir)
    rows = read_rows(out)
    expected = config.samples if config.sampler != "grid" else len(config.space.sample(config.samples, "grid"))
    samples = aggregate_samples(rows, config.protocol.aggregate)
    n_sweep = int((samples["role"] == "sweep").sum()) if len(samples) else 0
    n_anchor = int((samples["role"] == "anchor").sum()) if len(samples) else 0
    if n_sweep < expected or n_anchor < 3:
        raise ValueError(f"the sweep in {str(out)!r} is not finished ({n_sweep} of {expected} samples, "
                         f"{n_anchor} of 3 anchors); run the same command again to resume")
    protocol = config.protocol
    sweep = samples[samples["role"] == "sweep"]
    anchors = {r["name"]: (r["sle_l"], r["sle_o"]) for _, r in samples[samples["role"] == "anchor"].iterrows()}
    clf = _classifier.fit(sweep["sle_l"], sweep["sle_o"], anchors=anchors, protocol=protocol.to_dict(),
                          seeds=config.seeds)
    samples["score"] = clf.score(samples["sle_l"].to_numpy(), samples["sle_o"].to_numpy())
    samples["behavior"] = clf.classify_score(samples["score"].to_numpy())
    n_valid = max(VALIDATION_SEEDS, config.seeds)
    presets, chosen, notes = representative_presets(samples, clf, protocol, max(SELECTION_SEEDS, 2 * config.seeds),
                                                    score_many)
    # Fields the style estimates do not respond to keep the paper preset's value, not the sample's draw.
    from .identifiability import keep_identified, sensitivity

    sens = sensitivity(samples[samples["role"] == "sweep"], config.space.names, band=clf.thresholds[1] - clf.thresholds[0])
    presets, kept = keep_identified(presets, _presets.paper(), dict(zip(sens["field"], sens["identified"])))

    # Confirmation on a third set of episodes, beside the paper presets.
    confirm = protocol.replace(seed=protocol.seed + 2)
    names = list(presets)
    scored, anchor_scores, _ = simulate_beside_anchors([presets[n] for n in names], confirm, n_valid, clf, score_many)
    # One recorded episode per preset for the SLE time-series figure (the confirmation's first).
    first = simulate_many([presets[n] for n in names], confirm, 1)
    validation, series = {}, {}
    for name, agg, trajs in zip(names, scored, first):
        score = clf.score(agg["sle_l"], agg["sle_o"])
        validation[name] = {**agg, "score": score, "behavior": clf.classify_score(score),
                            "behavior_relative": relative_class(score, anchor_scores),
                            **chosen[name], "run_seed": confirm.seed, "seeds": n_valid}
        series[name] = sle_series(trajs[0], confirm, int(protocol.probe_vehicles[0]))
    validation_anchors = {n: {"score": s, "behavior": clf.classify_score(s)} for n, s in anchor_scores.items()}

    provenance = {"scenario": protocol.scenario, "samples": config.samples, "seeds": config.seeds,
                  "backend": protocol.backend, "package_version": package_version(),
                  "sampler": config.sampler, "sampler_seed": int(config.seed),
                  "space": config.space.to_dict(), "protocol": protocol.to_dict(),
                  "representative": "the nearest of the class's samples to its anchor in SLE space that stays in "
                                    "its class on fresh episodes, relative to the paper presets",
                  "class_counts": {n: int((samples.loc[samples["role"] == "sweep", "behavior"] == n).sum())
                                   for n in _classifier.CLASSES},
                  "validation": {n: {k: (float(v) if not isinstance(v, str) else v) for k, v in d.items()}
                                 for n, d in validation.items()},
                  "validation_anchors": validation_anchors,
                  "identifiability": {"method": "effect of each varied field on the score (range of its 10 "
                                                "quantile-bin means, fields in order of eta^2, each one's effect "
                                                "removed before the next) above its 99 % permutation quantile "
                                                "and >= 0.2 x the moderate band (t_high - t_low)",
                                      "fields": {r["field"]: {k: (bool(v) if k == "identified" else float(v))
                                                              for k, v in r.items() if k != "field"}
                                                 for r in sens.to_dict("records")},
                                      "reference_values_kept": kept},
                  "notes": notes}
    os.chmod(_presets.save(presets, out / "presets.json", classifier=clf.to_dict(), provenance=provenance), 0o644)

    table = rows.merge(samples[["sample", "score", "behavior"]], on="sample", how="left")
    atomic_parquet(table, out / "sweep.parquet")
    samples_path = out / "samples.parquet"
    atomic_parquet(samples, samples_path)

    if figures:
        fig_dir = out / "figures"
        sweep_view = samples[samples["role"] == "sweep"]
        _figures.sle_scatter(sweep_view, anchors,
                             {n: (v["sle_l"], v["sle_o"]) for n, v in validation.items()},
                             fig_dir / "sle_scatter.png", title=f"{protocol.scenario}: SLE of {len(sweep_view)} samples",
                             how=f"{protocol.statistic} over the episode, {protocol.aggregate} over probes and seeds")
        _figures.params_vs_score(sweep_view, config.space.names, fig_dir / "params_vs_score.png", clf.thresholds)
        _figures.sle_timeseries(series, fig_dir / "sle_timeseries.png")
    write_summary(out / "summary.md", config, samples, clf, presets, validation, provenance)
    return {"classifier": clf.to_dict(), "presets": {n: p.to_dict() for n, p in presets.items()},
            "validation": validation, "class_counts": provenance["class_counts"]}
