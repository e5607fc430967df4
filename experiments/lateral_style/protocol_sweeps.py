"""Which protocol and which lateral figures make MOBIL's fields identifiable: a 400-sample sweep per
candidate protocol, and for each candidate the lateral score refitted from several subsets of the
lateral figures, with the effect of every field in moderate bands of that score.

The sweeps are ``calibration.sweep.run_sweep`` runs (resumed when the directory holds them) of
the default parameter space; the lateral axis is refitted from their samples
(``calibration.fit.fit_classifier``) with each figure subset, and
``calibration.identifiability.sensitivity`` measures each field's effect on it.

    python experiments/lateral_style/protocol_sweeps.py --runs runs/lateral_style/protocol_sweeps
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd
from shared import CHOSEN, HERE, OLD, write_results  # beside this script; it puts the checkout on sys.path

from socialdrive.calibration.fit import fit_classifier, score_samples  # noqa: E402
from socialdrive.calibration.identifiability import sensitivity  # noqa: E402
from socialdrive.calibration.protocol import Protocol  # noqa: E402
from socialdrive.calibration.space import ParameterSpace  # noqa: E402
from socialdrive.calibration.sweep import SweepConfig, run_sweep  # noqa: E402

CANDIDATES = {
    "before: 3 lanes, 18 HVs, 5 probes, 16-26 m/s": OLD,
    "4 lanes, 24 HVs, 8 probes, 16-26 m/s": {**OLD, "lanes": 4, "n_hvs": 24, "n_probes": 8},
    "4 lanes, 24 HVs, 8 probes, 14-30 m/s (chosen)": CHOSEN,
    "5 lanes, 30 HVs, 10 probes, 16-26 m/s": {**OLD, "lanes": 5, "n_hvs": 30, "n_probes": 10},
}
SUBSETS = {
    "rate + cut-ins + braking (chosen)": ("lane_change_rate", "cut_in_rate", "imposed_braking"),
    "+ lane-aware closeness SLE": ("lane_change_rate", "cut_in_rate", "imposed_braking", "sle_lane"),
    "rate + braking": ("lane_change_rate", "imposed_braking"),
    "braking": ("imposed_braking",),
    "per change: cut-ins, braking": ("cut_ins_per_change", "braking_per_change"),
    "per change + rate": ("cut_ins_per_change", "braking_per_change", "lane_change_rate"),
}
MOBIL = ("politeness", "lane_change_threshold", "safe_braking")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default="runs/lateral_style/protocol_sweeps", help="sweep directories go here")
    ap.add_argument("--scenario", default="merge")
    ap.add_argument("--samples", type=int, default=400)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", default=str(HERE / "results"))
    args = ap.parse_args(argv)
    space = ParameterSpace.default()
    result = {}
    for k, (name, fields) in enumerate(CANDIDATES.items()):
        protocol = Protocol(scenario=args.scenario, **fields)
        cfg = SweepConfig(space=space, protocol=protocol, samples=args.samples, seeds=args.seeds, sampler="lhs", seed=0)
        out = Path(args.runs) / f"{args.scenario}-{k}"
        run = run_sweep(cfg, out, workers=args.workers, progress=False)
        samples = pd.read_parquet(out / "samples.parquet")
        block = {
            "protocol": {f: (list(v) if isinstance(v, tuple) else v) for f, v in fields.items()},
            "sweep_seconds": run["seconds"],
            "subsets": {},
        }
        for label, subset in SUBSETS.items():
            clf = fit_classifier(samples, protocol, args.seeds, lateral_features=subset)
            scored = score_samples(samples, clf)
            t = sensitivity(
                scored[scored["role"] == "sweep"], space.names, band=1.0, score="score_lateral", features=()
            ).set_index("field")
            block["subsets"][label] = {
                "weights": dict(zip(subset, clf.lateral.weights)),
                "effect_per_band": {f: float(t.loc[f, "effect_per_band"]) for f in space.names},
                "identified": {f: bool(t.loc[f, "identified"]) for f in space.names},
                "paper_lateral_u": {n: float(a["score_lateral"]) for n, a in clf.anchors.items()},
            }
            e = block["subsets"][label]
            print(
                f"{name[:45]:45s} {label:36s} "
                + " ".join(f"{f[:12]} {e['effect_per_band'][f]:.2f}{'*' if e['identified'][f] else ' '}" for f in MOBIL)
                + f"  time_headway {e['effect_per_band']['time_headway']:.2f}",
                flush=True,
            )
        result[name] = block
    lines = [
        f"# Lateral score per protocol and figure subset ({args.scenario}, {args.samples} samples x "
        f"{args.seeds} seeds)",
        "",
        "Effect on the lateral score in moderate bands (* identified).",
        "",
        "| protocol | lateral figures | weights | " + " | ".join(f"`{f}`" for f in space.names) + " |",
        "|---|---|---|" + "---|" * len(space.names),
    ]
    for name, block in result.items():
        for label, e in block["subsets"].items():
            w = ", ".join(f"{v:.2f}" for v in e["weights"].values())
            lines.append(
                f"| {name} | {label} | {w} | "
                + " | ".join(f"{e['effect_per_band'][f]:.2f}{' *' if e['identified'][f] else ''}" for f in space.names)
                + " |"
            )
    write_results(args.out, f"protocol_sweeps_{args.scenario}", result, "\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
