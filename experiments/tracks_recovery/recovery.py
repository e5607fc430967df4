"""Parameter recovery from recorded tracks: drivers with known parameters, recorded in the highD
format, imported and fitted (README.md in this folder).

    python experiments/tracks_recovery/recovery.py                 # recovery, results/ next to this file
    python experiments/tracks_recovery/recovery.py --bench 1000    # time and memory for 1,000 vehicles

Runnable from any checkout: the repository root is found from this file's location.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from script_setup import HERE  # first: one thread, this checkout on sys.path (script_setup.py)

# isort: split
import numpy as np
from stages import put_measured, run_in_process  # this folder: sys.path[0] when run as a script

FIELDS = ("time_headway", "min_gap", "max_accel", "desired_speed", "comfort_decel")
PRESETS = ("aggressive", "moderate", "conservative")


def _stage(queue, name: str, kwargs: dict) -> None:
    """One stage in a fresh process, so its peak memory is its own."""
    start = time.perf_counter()
    if name == "import":
        from socialdrive.traffic.tracks import import_tracks

        out = import_tracks(kwargs["path"], "highd", kwargs["out"], progress=False)
        out.pop("out")  # results name no machine paths
    else:
        from socialdrive.calibration.idm_fit import FitConfig
        from socialdrive.calibration.tracks import TracksConfig, calibrate_from_tracks

        out = calibrate_from_tracks(
            kwargs["path"],
            kwargs["out"],
            config=TracksConfig(
                seeds=kwargs["seeds"],
                prior=kwargs["prior"],
                resamples=kwargs["resamples"],
                fit=FitConfig(fit_dt=kwargs["fit_dt"]),
            ),
            progress=kwargs["progress"],
        )
        out = {
            k: out[k]
            for k in (
                "drivers",
                "episodes",
                "class_counts",
                "fit_seconds",
                "classify_seconds",
                "median_rmspe",
                "identified_share",
                "identified_count",
                "median_stability",
                "uncertain_classes",
                "prior",
            )
        }
    put_measured(queue, name, start, out)


def run_stage(name: str, **kwargs) -> dict:
    return run_in_process(name, _stage, name, kwargs)


def simulate(out: Path, platoons: int, size: int, duration: float, seed: int) -> Path:
    from socialdrive.calibration.synthetic import simulate_platoons, write_highd
    from socialdrive.traffic import presets

    paper = presets.paper()
    rec = simulate_platoons(
        {n: paper[n] for n in PRESETS},
        n_platoons=platoons,
        platoon_size=size,
        duration=duration,
        frame_rate=25.0,
        noise=0.1,
        seed=seed,
    )
    rec["truth"].to_csv(out / "truth.csv", index=False)
    return write_highd(rec, out / "recording")


def with_truth(drivers, truth_csv: Path):
    """The fitted drivers joined with their true parameters (``<field>_true``), the scripted
    leaders (not fitted) left out."""
    import pandas as pd

    truth = pd.read_csv(truth_csv).rename(columns={"id": "vehicle_id"})
    d = drivers.merge(truth, on="vehicle_id", suffixes=("", "_true"))
    return d[d["preset"] != "leader"]


def holds_truth(d, f: str):
    """Per driver of ``with_truth``'s table: does the 95 % interval of field ``f`` hold its true value?"""
    return (d[f"{f}_lo"] <= d[f"{f}_true"]) & (d[f"{f}_true"] <= d[f"{f}_hi"])


def evaluate(cal_dir: Path, truth_csv: Path) -> dict:
    import pandas as pd

    d = with_truth(pd.read_parquet(cal_dir / "drivers.parquet"), truth_csv)
    rows = []
    for name in PRESETS:
        part = d[d["preset"] == name]
        rec = {
            "preset": name,
            "drivers": int(len(part)),
            "classified_true": float((part["behavior"] == name).mean()) if len(part) else float("nan"),
            "median_stability": float(part["stability"].median()) if len(part) else float("nan"),
        }
        for f in FIELDS:
            ok = part[f"{f}_identified"].astype(bool)
            rel = (part.loc[ok, f] - part.loc[ok, f"{f}_true"]).abs() / part.loc[ok, f"{f}_true"]
            rec[f"{f}_median_rel_error"] = float(rel.median()) if len(rel) else float("nan")
            rec[f"{f}_identified"] = float(ok.mean()) if len(part) else float("nan")
            every = (part[f"{f}_noprior"] - part[f"{f}_true"]).abs() / part[f"{f}_true"]
            rec[f"{f}_median_rel_error_all"] = float(every.median()) if len(part) else float("nan")
            inside = holds_truth(part, f)
            rec[f"{f}_coverage_identified"] = float(inside[ok].mean()) if ok.any() else float("nan")
            rec[f"{f}_coverage_all"] = float(inside.mean()) if len(part) else float("nan")
        rec["median_rmspe"] = float(part["rmspe"].median())
        rows.append(rec)
    table = pd.DataFrame(rows)
    cover = {}
    for f in FIELDS:
        ok = d[f"{f}_identified"].astype(bool)
        inside = holds_truth(d, f)
        cover[f] = {
            "identified": int(ok.sum()),
            "covered_identified": int(inside[ok].sum()),
            "drivers": int(len(d)),
            "covered_all": int(inside.sum()),
        }
    ok_all = np.concatenate([d[f"{f}_identified"].astype(bool).to_numpy() for f in FIELDS])
    in_all = np.concatenate([holds_truth(d, f).to_numpy() for f in FIELDS])
    confusion = pd.crosstab(d["preset"], d["behavior"]).reindex(index=list(PRESETS), fill_value=0)
    return {
        "table": table,
        "confusion": confusion,
        "joined": d,
        "coverage": cover,
        "coverage_identified": float(in_all[ok_all].mean()) if ok_all.any() else float("nan"),
        "coverage_all": float(in_all.mean()),
        "classified_true": float((d["behavior"] == d["preset"]).mean()),
    }


def _save(fig, path: Path) -> None:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def figures(result: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from socialdrive.calibration.figures import COLORS

    d = result["joined"]
    fig, axes = plt.subplots(1, len(FIELDS), figsize=(3.2 * len(FIELDS), 3.2))
    for ax, f in zip(axes, FIELDS):
        hi_true = float(d[f"{f}_true"].max())
        for name in PRESETS:
            part = d[(d["preset"] == name) & d[f"{f}_identified"].astype(bool)]
            jitter = np.random.default_rng(0).uniform(-0.04, 0.04, len(part)) * hi_true
            ax.errorbar(
                part[f"{f}_true"] + jitter,
                part[f],
                yerr=[part[f] - part[f"{f}_lo"], part[f"{f}_hi"] - part[f]],
                fmt="o",
                ms=3,
                alpha=0.6,
                color=COLORS[name],
                label=name,
                elinewidth=0.8,
            )
        lo = 0.0
        hi = max(d[f"{f}_true"].max(), d[f].max()) * 1.1
        ax.plot([lo, hi], [lo, hi], color="0.5", lw=0.8)
        ax.set_xlabel(f"true {f}", fontsize=8)
        ax.set_ylabel(f"fitted {f}", fontsize=8)
    axes[0].legend(fontsize=7)
    fig.suptitle(
        "Fitted vs true IDM parameters with 95 % intervals (identified drivers; 25 Hz, position noise 0.1 m)",
        fontsize=10,
    )
    _save(fig, out / "fitted_vs_true.png")

    conf = result["confusion"]
    fig, ax = plt.subplots(figsize=(4.2, 3.4))
    cols = [c for c in PRESETS if c in conf.columns] + [c for c in conf.columns if c not in PRESETS]
    m = conf.reindex(columns=cols, fill_value=0).to_numpy()
    ax.imshow(m, cmap="Blues")
    for i in range(m.shape[0]):
        for j in range(m.shape[1]):
            ax.text(j, i, str(m[i, j]), ha="center", va="center", fontsize=9)
    ax.set_xticks(range(len(cols)), cols, fontsize=8, rotation=20)
    ax.set_yticks(range(len(PRESETS)), PRESETS, fontsize=8)
    ax.set_xlabel("class from the fitted parameters")
    ax.set_ylabel("true preset")
    ax.set_title(f"{result['classified_true']:.0%} classified into their true preset", fontsize=9)
    _save(fig, out / "confusion.png")


def main(argv=None) -> int:
    from socialdrive.calibration.idm_prior import PRIORS

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(HERE / "results"), help="results folder (default: results/ here)")
    parser.add_argument("--platoons", type=int, default=12, help="platoons of --size drivers behind a scripted leader")
    parser.add_argument("--size", type=int, default=10, help="followers (fitted drivers) per platoon")
    parser.add_argument("--duration", type=float, default=60.0, help="seconds each platoon is recorded")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--seeds", type=int, default=3, help="protocol episodes per driver for the classification")
    parser.add_argument("--prior", default="literature", choices=PRIORS, help="prior of the fits (default literature)")
    parser.add_argument("--resamples", type=int, default=10, help="class stability resamples (default 10)")
    parser.add_argument(
        "--fit-dt",
        type=float,
        default=0.04,
        help="simulation step of the fits [s] (default 0.04: the recording's frame interval, the "
        "step the platoons were simulated with; coarser steps add a discretisation bias)",
    )
    parser.add_argument("--evaluate-only", action="store_true", help="re-evaluate the results in --out, no new fit")
    parser.add_argument(
        "--bench",
        type=int,
        default=0,
        metavar="VEHICLES",
        help="instead: time and memory to import and fit this many vehicles (20 s each)",
    )
    args = parser.parse_args(argv)
    out = Path(args.out)
    if args.bench:
        out = out / f"bench_{args.bench}"
        size = 9  # a leader and 9 followers: 10 vehicles a platoon
        platoons = int(np.ceil(args.bench / (size + 1)))
        duration = 20.0
    else:
        platoons, size, duration = args.platoons, args.size, args.duration
    out.mkdir(parents=True, exist_ok=True)
    if args.evaluate_only:
        return report(out)
    tracks_csv = simulate(out, platoons, size, duration, args.seed)
    imported = run_stage("import", path=str(tracks_csv), out=str(out / "tracks.parquet"))
    fitted = run_stage(
        "fit",
        path=str(out / "tracks.parquet"),
        out=str(out / "calibration"),
        seeds=args.seeds,
        progress=True,
        prior=args.prior,
        resamples=args.resamples,
        fit_dt=args.fit_dt,
    )
    timing = {"vehicles": imported["vehicles"], "rows": imported["rows"], "import": imported, "fit": fitted}
    (out / "timing.json").write_text(json.dumps(timing, indent=2, default=float) + "\n")
    print(
        f"import: {imported['vehicles']} vehicles, {imported['rows']} rows in {imported['seconds']:.1f} s "
        f"({imported['cpu_seconds']:.1f} CPU s), peak {imported['peak_rss_mb']:.0f} MB"
    )
    print(
        f"fit + classify: {fitted['drivers']} drivers, {fitted['episodes']} episodes in {fitted['seconds']:.1f} s "
        f"({fitted['cpu_seconds']:.1f} CPU s; fits {fitted['fit_seconds']:.1f} s, classification "
        f"{fitted['classify_seconds']:.1f} s), peak {fitted['peak_rss_mb']:.0f} MB"
    )
    if args.bench:
        return 0
    return report(out)


def report(out: Path) -> int:
    result = evaluate(out / "calibration", out / "truth.csv")
    result["table"].to_csv(out / "recovery.csv", index=False, float_format="%.4f")
    result["confusion"].to_csv(out / "confusion.csv")
    (out / "coverage.json").write_text(
        json.dumps(
            {
                "per_field": result["coverage"],
                "identified": result["coverage_identified"],
                "all": result["coverage_all"],
            },
            indent=2,
        )
        + "\n"
    )
    figures(result, out)
    cols = ["preset", "drivers", "classified_true", "median_stability"] + [f"{f}_median_rel_error" for f in FIELDS[:3]]
    print(result["table"][cols].to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    print(f"classified into their true preset: {result['classified_true']:.1%}")
    for f, c in result["coverage"].items():
        print(
            f"{f}: identified for {c['identified']} of {c['drivers']}; 95 % interval holds the truth for "
            f"{c['covered_identified']} of those ({c['covered_identified'] / max(c['identified'], 1):.0%}), "
            f"{c['covered_all']} of all {c['drivers']}"
        )
    print(f"coverage, identified fields: {result['coverage_identified']:.1%}; all fields: {result['coverage_all']:.1%}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
