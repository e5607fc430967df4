"""From a finished sweep's rows to the classifier, the calibrated presets and the outputs.

Representative preset of a class: the per-field **median** of the varied fields over the sweep
samples of that class (fixed fields keep their fixed value). Medians, not the one sample nearest
the class centre: a single sample carries the noise of the fields that do not affect the class,
a median shows them at the middle of their range, i.e. as not decisive. Each calibrated preset
is then simulated again under the same protocol and classified (``validation``), so the file
says whether the representative really drives in its class. A class without any sample takes the
sweep sample whose score is nearest that class's anchor score (recorded in ``notes``).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np

from traffic import presets as _presets
from traffic.params import DriverParams, FIELD_RANGES

from . import classifier as _classifier
from .protocol import METRIC_COLUMNS, Protocol, aggregate, score_trajectory, simulate

AGGREGATE_COLUMNS = ("sle_l", "sle_o", "mean_speed", "lane_changes_per_vehicle_minute", "min_ttc", "crash_rate")


def package_version() -> str:
    try:
        from importlib.metadata import version
        return version("socialdrive")
    except Exception:
        return "unknown"


def aggregate_samples(rows):
    """One row per sample: parameters, role, name and ``calibration.protocol.aggregate``'s figures."""
    import pandas as pd

    out = []
    for sid, group in rows.groupby("sample", sort=False):
        first = group.iloc[0]
        rec = {"sample": int(sid), "role": first["role"], "name": first["name"],
               **{f: float(first[f]) for f in FIELD_RANGES}, "seeds": int(len(group))}
        rec.update(aggregate(group.to_dict("records")))
        out.append(rec)
    return pd.DataFrame(out)


def representative_presets(samples, clf: _classifier.Classifier, space) -> tuple[dict[str, DriverParams], list[str]]:
    sweep = samples[samples["role"] == "sweep"]
    presets, notes = {}, []
    for name in _classifier.CLASSES:
        members = sweep[sweep["behavior"] == name]
        if len(members) == 0:
            target = clf.anchors.get(name, {}).get("score", 0.0)
            members = sweep.iloc[[int(np.argmin(np.abs(sweep["score"].to_numpy() - target)))]]
            notes.append(f"no sample classified {name}; its preset is the sample nearest its anchor's score")
        values = {f: round(float(np.median(members[f])), 6) for f in space.names}
        presets[name] = space.params(values)
    return presets, notes


def sle_series(trajectory, protocol: Protocol, vehicle: int):
    """(time, SLE_l(t), SLE_o(t)) of one vehicle of a trajectory."""
    from centrality import closeness_centrality, degree_centrality, sle

    cc = closeness_centrality(trajectory.positions, protocol.radius)[:, vehicle]
    cd = degree_centrality(trajectory.positions, trajectory.speeds, protocol.radius)[:, vehicle]
    ok = ~np.isnan(cc)
    t = trajectory.time[ok]
    return t, sle(cc[ok], trajectory.dt), sle(cd[ok], trajectory.dt)


def finish(config, out_dir: str | Path, figures: bool = True) -> dict[str, Any]:
    """Fit the classifier on the sweep in ``out_dir`` and write sweep.parquet, presets.json,
    figures/ and summary.md. Returns the fit's figures (classes, anchors, validation)."""
    from .summary import write_summary
    from .sweep import _write_parquet_atomic, read_rows
    from . import figures as _figures

    out = Path(out_dir)
    rows = read_rows(out)
    expected = config.samples if config.sampler != "grid" else len(config.space.sample(config.samples, "grid"))
    samples = aggregate_samples(rows)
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
    presets, notes = representative_presets(samples, clf, config.space)

    # Validation: simulate each calibrated preset under the same protocol and classify it.
    validation, series = {}, {}
    for name, params in presets.items():
        trajs = simulate(params, protocol, config.seeds)
        prow = [{"seed": k, **score_trajectory(tr, protocol)} for k, tr in enumerate(trajs)]
        agg = aggregate(prow)
        validation[name] = {**agg, "score": clf.score(agg["sle_l"], agg["sle_o"]),
                            "behavior": clf.classify(agg["sle_l"], agg["sle_o"])}
        series[name] = sle_series(trajs[0], protocol, int(protocol.probe_vehicles[0]))

    provenance = {"scenario": protocol.scenario, "samples": config.samples, "seeds": config.seeds,
                  "backend": protocol.backend, "package_version": package_version(),
                  "sampler": config.sampler, "sampler_seed": int(config.seed),
                  "space": config.space.to_dict(), "protocol": protocol.to_dict(),
                  "representative": "per-field median of the class's samples",
                  "class_counts": {n: int((samples.loc[samples["role"] == "sweep", "behavior"] == n).sum())
                                   for n in _classifier.CLASSES},
                  "validation": {n: {k: (float(v) if not isinstance(v, str) else v) for k, v in d.items()}
                                 for n, d in validation.items()},
                  "notes": notes}
    _presets.save(presets, out / "presets.json", classifier=clf.to_dict(), provenance=provenance)

    table = rows.merge(samples[["sample", "score", "behavior"]], on="sample", how="left")
    _write_parquet_atomic(table, out / "sweep.parquet")
    samples_path = out / "samples.parquet"
    _write_parquet_atomic(samples, samples_path)

    if figures:
        fig_dir = out / "figures"
        sweep_view = samples[samples["role"] == "sweep"]
        _figures.sle_scatter(sweep_view, anchors,
                             {n: (v["sle_l"], v["sle_o"]) for n, v in validation.items()},
                             fig_dir / "sle_scatter.png", title=f"{protocol.scenario}: SLE of {len(sweep_view)} samples")
        _figures.params_vs_score(sweep_view, config.space.names, fig_dir / "params_vs_score.png", clf.thresholds)
        _figures.sle_timeseries(series, fig_dir / "sle_timeseries.png")
    write_summary(out / "summary.md", config, samples, clf, presets, validation, provenance)
    return {"classifier": clf.to_dict(), "presets": {n: p.to_dict() for n, p in presets.items()},
            "validation": validation, "class_counts": provenance["class_counts"]}
