"""The calibration from tracks on real recordings: 142 NGSIM I-80 leader-follower pairs
(``tests/data/ngsim_i80_pairs.parquet``, origin in ``tests/data/README.md``), under each prior.

    python experiments/tracks_recovery/ngsim_i80.py                      # all three priors
    python experiments/tracks_recovery/ngsim_i80.py --priors literature --resamples 10
    python experiments/tracks_recovery/ngsim_i80.py --evaluate-only      # re-read results/ngsim_i80/

Per prior, as a user would: the pairs written in the NGSIM portal's layout
(``calibration.ngsim_export.pairs_to_layout``), ``import-tracks --list`` and ``import-tracks`` of it,
then ``calibrate --from-tracks --prior P``; the outputs go to ``results/ngsim_i80/<prior>/``
(presets.json, summary.md, drivers / episodes / stability tables). Also the class of every driver
with ``--seeds 1`` and ``--seeds 3`` (literature prior): how many change. ``results/ngsim_i80.json``
gathers the figures the README quotes; the generated CSV and Parquet files are deleted.

The excerpt holds 222 of the period's vehicles: the 142 followers and their leaders. The pipeline
takes as a driver's leader the nearest vehicle ahead *in the file*, which is the recorded leader
for the 142 followers but, for a vehicle seen only as a leader, some vehicle further ahead with the
real leader missing from the excerpt. Every figure is therefore given twice: over all drivers the
pipeline found, and over the **recorded pairs** (drivers all of whose episodes follow the
``preceding`` vehicle the pairs name), the real car-following data.

    python experiments/tracks_recovery/ngsim_i80.py --evaluate-only --seeds-check   # only the seeds 1 vs 3 check
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from script_setup import HERE, ROOT  # first: one thread, this checkout on sys.path (script_setup.py)

# isort: split
import numpy as np

FIELDS = ("desired_speed", "time_headway", "min_gap", "max_accel", "comfort_decel")
OUT = HERE / "results" / "ngsim_i80"


def _median_iqr(v) -> list[float]:
    v = np.asarray(v, dtype=float)
    v = v[np.isfinite(v)]
    return [float(x) for x in np.percentile(v, [50, 25, 75])] if len(v) else [float("nan")] * 3


def recorded_pair_drivers(pairs, tracks: Path, prior_dir: Path) -> list[int]:
    """Drivers (``vehicle`` of drivers.parquet) all of whose episodes follow the leader the pairs
    record for them (``preceding``), from the imported file's vehicle ids."""
    import pandas as pd

    from socialdrive.traffic.tracks import read_tracks

    _, header = read_tracks(tracks, columns=("frame",))
    ids = np.asarray(header["meta"]["vehicle_id"])
    recorded = set(zip(pairs["vehicle_id"].astype(int), pairs["preceding"].astype(int)))
    episodes = pd.read_parquet(prior_dir / "episodes.parquet")
    ok = [(int(ids[v]), int(ids[lead])) in recorded for v, lead in zip(episodes["vehicle"], episodes["leader"])]
    per_driver = pd.Series(ok).groupby(episodes["vehicle"].to_numpy()).all()
    return sorted(int(v) for v, good in per_driver.items() if good)


def evaluate(prior: str, keep: list[int] | None = None) -> dict:
    """The README's figures over the drivers of one prior's run (``keep``: only these drivers)."""
    import pandas as pd

    from socialdrive.calibration.idm_fit import LITERATURE_RANGES

    drivers = pd.read_parquet(OUT / prior / "drivers.parquet")
    if keep is not None:
        drivers = drivers[drivers["vehicle"].isin(keep)]
    rec = {
        "drivers": int(len(drivers)),
        "median_rmspe": float(drivers["rmspe"].median()),
        "median_rmspe_noprior": float(drivers["rmspe_noprior"].median()),
        "median_n_eff": float(drivers["n_eff"].median()),
        "stability_median": float(drivers["stability"].median()),
        "stability_share_1": float((drivers["stability"] >= 1.0).mean()),
        "uncertain": int(drivers["class_uncertain"].sum()),
        "classes": {k: int(v) for k, v in drivers["behavior"].value_counts().items()},
        "direct_T": _median_iqr(drivers["gap_speed_T"]),
        "direct_s0": _median_iqr(drivers["gap_speed_s0"]),
        "gap_per_speed": _median_iqr(drivers["gap_per_speed"]),
        "fields": {},
    }
    for f in FIELDS:
        ok = drivers[f"{f}_identified"].astype(bool)
        rec["fields"][f] = {
            "identified": int(ok.sum()),
            "median_iqr_identified": _median_iqr(drivers.loc[ok, f]),
            "median_iqr_all": _median_iqr(drivers[f]),
            "noprior_at_bound": int(drivers[f"{f}_noprior_at_bound"].sum()),
            "at_bound": int(drivers[f"{f}_at_bound"].sum()),
            "statuses": {k: int(v) for k, v in drivers[f"{f}_status"].value_counts().items()},
            "published": list(LITERATURE_RANGES[f]),
        }
    return rec


def seeds_changes(tracks: Path, prior_dir: Path) -> dict:
    """Classes of the literature run's drivers with --seeds 1 and --seeds 3, no resampling."""
    import pandas as pd

    from socialdrive.calibration.classify import shipped_presets
    from socialdrive.calibration.tracks import CLASSES, TracksConfig, classify_drivers, driver_params
    from socialdrive.traffic import presets

    drivers = pd.read_parquet(prior_dir / "drivers.parquet")
    neutral = presets.paper()["moderate"]
    params = [driver_params(r, neutral) for r in drivers.to_dict("records")]
    out = {}
    for seeds in (1, 3):
        rel, stored, *_ = classify_drivers(params, shipped_presets("merge"), TracksConfig(seeds=seeds), progress=False)
        out[seeds] = [r if r in CLASSES else s for r, s in zip(rel, stored)]
    changed = int(sum(a != b for a, b in zip(out[1], out[3])))
    vehicles = drivers["vehicle"].astype(int).tolist()
    return {
        "drivers": len(params),
        "changed_between_seeds_1_and_3": changed,
        "classes": {str(v): [a, b] for v, a, b in zip(vehicles, out[1], out[3])},
    }


def _changed(check: dict, keep: list[int]) -> dict:
    """The seeds 1 vs 3 check over the drivers ``keep``."""
    classes = check.get("classes", {})
    rows = [classes[str(v)] for v in keep if str(v) in classes]
    return {"drivers": len(rows), "changed_between_seeds_1_and_3": int(sum(a != b for a, b in rows))}


def main(argv=None) -> int:
    import pandas as pd

    from socialdrive.calibration.ngsim_export import pairs_to_layout
    from socialdrive.calibration.tracks import TracksConfig, calibrate_from_tracks
    from socialdrive.traffic.tracks import import_tracks, list_tracks

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--priors",
        nargs="+",
        default=["none", "literature", "population"],
        choices=("none", "literature", "population"),
    )
    parser.add_argument("--resamples", type=int, default=10)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--evaluate-only", action="store_true", help="re-read results/ngsim_i80/, no new fit")
    parser.add_argument(
        "--seeds-check",
        action="store_true",
        help="with --evaluate-only: (re)run the --seeds 1 vs 3 classification of the literature run",
    )
    args = parser.parse_args(argv)
    if args.resamples < 0 or args.seeds < 1:
        parser.error(f"--resamples {args.resamples} must be >= 0 and --seeds {args.seeds} >= 1")
    OUT.mkdir(parents=True, exist_ok=True)
    summary_path = HERE / "results" / "ngsim_i80.json"
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    csv_path, tracks = OUT / "i80_layout.csv", OUT / "i80.parquet"
    try:
        pairs = pd.read_parquet(ROOT / "tests" / "data" / "ngsim_i80_pairs.parquet")
        pairs_to_layout(pairs, csv_path, seed=0)  # seconds: made again for --evaluate-only too
        listing = list_tracks(csv_path)
        imported = import_tracks(csv_path, None, tracks, progress=False)
        summary["import"] = {
            "listing": listing["locations"],
            "vehicles": imported["vehicles"],
            "rows": imported["rows"],
        }
        if args.evaluate_only and args.seeds_check and (OUT / "literature" / "drivers.parquet").exists():
            summary["seeds_1_vs_3"] = seeds_changes(tracks, OUT / "literature")
        if not args.evaluate_only:
            for prior in args.priors:
                t = time.perf_counter()
                cpu = time.process_time()
                result = calibrate_from_tracks(
                    tracks,
                    OUT / prior,
                    config=TracksConfig(prior=prior, resamples=args.resamples, seeds=args.seeds),
                    progress=False,
                )
                summary.setdefault("runs", {})[prior] = {
                    "seconds": time.perf_counter() - t,
                    "cpu_seconds": time.process_time() - cpu,
                    "episodes": result["episodes"],
                    "drivers": result["drivers"],
                }
                print(
                    f"{prior}: {result['drivers']} drivers, {result['episodes']} episodes, "
                    f"{time.perf_counter() - t:.0f} s",
                    flush=True,
                )
            if "literature" in args.priors:
                summary["seeds_1_vs_3"] = seeds_changes(tracks, OUT / "literature")
        for prior in ("none", "literature", "population"):
            if (OUT / prior / "drivers.parquet").exists():
                keep = recorded_pair_drivers(pairs, tracks, OUT / prior)
                summary.setdefault("evaluation", {})[prior] = evaluate(prior)
                summary.setdefault("evaluation_recorded_pairs", {})[prior] = evaluate(prior, keep)
                if prior == "literature" and "seeds_1_vs_3" in summary:
                    summary["seeds_1_vs_3_recorded_pairs"] = _changed(summary["seeds_1_vs_3"], keep)
        summary_path.write_text(json.dumps(summary, indent=2, default=float) + "\n")
    finally:
        for p in (csv_path, tracks):
            p.unlink(missing_ok=True)
    report(summary)
    return 0


def report(summary: dict) -> None:
    sets = [
        ("all drivers found", summary.get("evaluation", {})),
        ("recorded pairs", summary.get("evaluation_recorded_pairs", {})),
    ]
    for label, evaluation in sets:
        _report(label, evaluation)
    for key, label in (("seeds_1_vs_3", "all drivers found"), ("seeds_1_vs_3_recorded_pairs", "recorded pairs")):
        if key in summary:
            s = summary[key]
            print(
                f"--seeds 1 vs --seeds 3 (literature prior, {label}): {s['changed_between_seeds_1_and_3']} of "
                f"{s['drivers']} drivers change class"
            )


def _report(label: str, evaluation: dict) -> None:
    for prior, rec in evaluation.items():
        print(
            f"\n== {label}, prior {prior}: {rec['drivers']} drivers, median spacing RMSPE {rec['median_rmspe']:.3f} "
            f"(without prior {rec['median_rmspe_noprior']:.3f}), median n_eff {rec['median_n_eff']:.0f}"
        )
        print(
            f"{'field':<14} {'identified':>10}  {'median [IQR] identified':<26} {'at bound: no prior':>18} "
            f"{'with prior':>10}  published"
        )
        for f, r in rec["fields"].items():
            m, q1, q3 = r["median_iqr_identified"]
            print(
                f"{f:<14} {r['identified']:>10}  {m:>7.2f} [{q1:.2f}, {q3:.2f}]{'':<9} {r['noprior_at_bound']:>18} "
                f"{r['at_bound']:>10}  {r['published'][0]:g}-{r['published'][1]:g}"
            )
        m, q1, q3 = rec["direct_T"]
        s, s1, s3 = rec["direct_s0"]
        g, g1, g3 = rec["gap_per_speed"]
        print(
            f"direct gap = s0 + v T, all drivers: T {m:.2f} [{q1:.2f}, {q3:.2f}] s, s0 {s:.2f} [{s1:.2f}, {s3:.2f}] m; "
            f"measured gap / speed {g:.2f} [{g1:.2f}, {g3:.2f}] s"
        )
        print(
            f"classes {rec['classes']}; stability median {rec['stability_median']:.0%}, "
            f"{rec['stability_share_1']:.0%} of drivers at 100 %, {rec['uncertain']} uncertain (< 80 %)"
        )


if __name__ == "__main__":
    sys.exit(main())
