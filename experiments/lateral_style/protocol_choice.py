"""Which calibration protocol lets MOBIL's fields show: lane changes per probe-minute and the
spread of politeness' (and the threshold's) effect on the lateral figures, per candidate road.

For each candidate protocol (``calibration.protocol.Protocol`` fields) the probes drive, on the
same E episodes (common random numbers):

- the paper's three presets (lane changes per probe-minute);
- the moderate preset with politeness 0 and 1, with lane_change_threshold 0 and 0.5, with
  safe_braking 12 and 2 (one MOBIL field moved, the rest moderate);
- the lateral axis' anchors (the moderate preset with the aggressive / conservative MOBIL fields).

Per episode, each lateral figure is the mean over the probes (``centrality.lateral_estimates``,
several settings of the lane cost and the tight-cut-in time gap computed from the same
trajectories). A field's effect is the paired difference between its two ends over the episodes:
its mean, its standard deviation (the spread) and their ratio ``d``.

    python experiments/lateral_style/protocol_choice.py              # results/protocol_choice.{json,md}
    python experiments/lateral_style/protocol_choice.py --episodes 8 # quicker, noisier
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from shared import CHOSEN, HERE, OLD, write_results  # beside this script; it puts the checkout on sys.path

from socialdrive.calibration.protocol import Protocol, simulate_many  # noqa: E402
from socialdrive.centrality import lateral_estimates  # noqa: E402
from socialdrive.traffic import presets as tp  # noqa: E402
from socialdrive.traffic.params import LATERAL_FIELDS  # noqa: E402

#: candidate protocols: name -> Protocol fields (scenario added per run); OLD: the protocol before issue 24
CANDIDATES = {
    "3 lanes, 18 HVs, 5 probes, 16-26 m/s (before)": OLD,
    "4 lanes": {**OLD, "lanes": 4},
    "24 HVs": {**OLD, "n_hvs": 24},
    "4 lanes, 24 HVs": {**OLD, "lanes": 4, "n_hvs": 24},
    "background 14-30 m/s": {**OLD, "background_speed": (14.0, 30.0)},
    "4 lanes, background 14-30": {**OLD, "lanes": 4, "background_speed": (14.0, 30.0)},
    "8 probes": {**OLD, "n_probes": 8},
    "4 lanes, 24 HVs, 8 probes": {**OLD, "lanes": 4, "n_hvs": 24, "n_probes": 8},
    "4 lanes, 24 HVs, 8 probes, 14-30 (chosen)": CHOSEN,
    "5 lanes, 30 HVs, 10 probes": {**OLD, "lanes": 5, "n_hvs": 30, "n_probes": 10},
}
#: lateral-figure settings computed from the same trajectories: (lane_cost m, cut-in time gap s)
SETTINGS = [(15.0, 1.0), (8.0, 1.0), (8.0, 2.0), (15.0, 2.0)]
FIGURES = {
    "lane_changes_per_min": "lane changes / min",
    "tight_cut_ins_per_min": "tight cut-ins / min",
    "imposed_braking_per_min": "imposed braking (m/s² per min)",
    "sle_lane_mean": "SLE lane-aware closeness",
}
PAIRS = {
    "politeness": ("politeness", 0.0, 1.0),
    "lane_change_threshold": ("lane_change_threshold", 0.0, 0.5),
    "safe_braking": ("safe_braking", 12.0, 2.0),
}


def parameter_sets() -> dict[str, object]:
    paper = tp.paper()
    mod = paper["moderate"]
    sets = {f"paper {n}": p for n, p in paper.items()}
    for name, (f, hi, lo) in PAIRS.items():
        sets[f"{name}={hi:g}"] = mod.replace(**{f: hi})
        sets[f"{name}={lo:g}"] = mod.replace(**{f: lo})
    for n in ("aggressive", "conservative"):
        sets[f"lateral {n}"] = mod.replace(**{f: getattr(paper[n], f) for f in LATERAL_FIELDS})
    return sets


def episode_figures(trajectory, protocol: Protocol) -> dict[str, float]:
    probes = protocol.probe_vehicles
    out = {}
    for cost, tau in SETTINGS:
        est = lateral_estimates(
            trajectory.positions,
            trajectory.speeds,
            trajectory.lane,
            trajectory.dt,
            protocol.radius,
            cost,
            max_time_gap=tau,
        )
        for col in FIGURES:
            out[f"{col}@{cost:g}m,{tau:g}s"] = float(np.nanmean(est[col].to_numpy()[probes]))
    cost, tau = SETTINGS[0]  # lane changes depend on neither the lane cost nor the cut-in gap
    return {"lc_per_probe_min": out[f"lane_changes_per_min@{cost:g}m,{tau:g}s"], **out}


def measure(scenario: str, fields: dict, episodes: int) -> dict:
    protocol = Protocol(scenario=scenario, **fields)
    sets = parameter_sets()
    t0 = time.perf_counter()
    trajs = simulate_many(list(sets.values()), protocol, episodes)
    per = {name: [episode_figures(tr, protocol) for tr in ts] for name, ts in zip(sets, trajs)}
    keys = list(per[next(iter(per))][0])
    arr = {name: {k: np.array([e[k] for e in rows]) for k in keys} for name, rows in per.items()}
    result = {
        "protocol": {k: (list(v) if isinstance(v, tuple) else v) for k, v in fields.items()},
        "episodes": episodes,
        "seconds": time.perf_counter() - t0,
        "lane_changes_per_probe_minute": {
            n: float(arr[f"paper {n}"]["lc_per_probe_min"].mean()) for n in ("aggressive", "moderate", "conservative")
        },
        "effects": {},
    }
    for name, (f, hi, lo) in PAIRS.items():
        a, b = arr[f"{name}={hi:g}"], arr[f"{name}={lo:g}"]
        eff = {}
        for k in keys:
            diff = a[k] - b[k]
            sd = float(diff.std(ddof=1))
            eff[k] = {"mean": float(diff.mean()), "sd": sd, "d": float(diff.mean() / sd) if sd > 0 else 0.0}
        result["effects"][name] = eff
    a, b = arr["lateral aggressive"], arr["lateral conservative"]
    result["effects"]["lateral anchors"] = {
        k: {
            "mean": float((a[k] - b[k]).mean()),
            "sd": float((a[k] - b[k]).std(ddof=1)),
            "d": float((a[k] - b[k]).mean() / max((a[k] - b[k]).std(ddof=1), 1e-12)),
        }
        for k in keys
    }
    result["lane_changes_politeness"] = {
        f"{v:g}": float(arr[f"politeness={v:g}"]["lc_per_probe_min"].mean()) for v in (0.0, 1.0)
    }
    return result


def markdown(results: dict) -> str:
    lines = [
        "# Protocol choice: lane changes and MOBIL's effect per candidate road",
        "",
        "Per scenario and candidate: lane changes per probe-minute of the paper presets (aggressive / "
        "moderate / conservative), and for politeness 0 vs 1, lane_change_threshold 0 vs 0.5 and the "
        "lateral anchors (moderate preset with aggressive vs conservative MOBIL fields), the paired "
        "effect over episodes on each lateral figure as `mean ± sd (d = mean / sd)`.",
        "",
    ]
    for scenario, cands in results.items():
        for cost, tau in SETTINGS:
            tag = f"@{cost:g}m,{tau:g}s"
            lines += [
                f"## {scenario}, lane cost {cost:g} m, tight cut-in < {tau:g} s",
                "",
                "| candidate | lc / probe-min (a / m / c) | field | " + " | ".join(FIGURES.values()) + " |",
                "|---|---|---|" + "---|" * len(FIGURES),
            ]
            for name, r in cands.items():
                lc = r["lane_changes_per_probe_minute"]
                lc_txt = f"{lc['aggressive']:.2f} / {lc['moderate']:.2f} / {lc['conservative']:.2f}"
                for k, (field, eff) in enumerate(
                    (f, r["effects"][f]) for f in ("politeness", "lane_change_threshold", "lateral anchors")
                ):
                    cells = [
                        f"{eff[c + tag]['mean']:.3g} ± {eff[c + tag]['sd']:.2g} ({eff[c + tag]['d']:.2f})"
                        for c in FIGURES
                    ]
                    lines.append(
                        f"| {name if k == 0 else ''} | {lc_txt if k == 0 else ''} | {field} | "
                        + " | ".join(cells)
                        + " |"
                    )
            lines.append("")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=24, help="episodes per parameter set (default 24)")
    ap.add_argument("--scenarios", default="merge,exit")
    ap.add_argument("--only", default=None, help="comma-separated candidate names (default: all)")
    ap.add_argument("--out", default=str(HERE / "results"))
    args = ap.parse_args(argv)
    if args.episodes < 2:
        raise SystemExit("protocol_choice.py: error: --episodes must be >= 2")
    names = list(CANDIDATES) if not args.only else [n.strip() for n in args.only.split(",")]
    results = {}
    for scenario in args.scenarios.split(","):
        results[scenario] = {}
        for name in names:
            r = measure(scenario, CANDIDATES[name], args.episodes)
            results[scenario][name] = r
            lc = r["lane_changes_per_probe_minute"]
            p = r["effects"]["politeness"]
            print(
                f"{scenario:5s} {name:40s} lc/probe-min {lc['aggressive']:.2f}/{lc['moderate']:.2f}/{lc['conservative']:.2f}"
                f"  politeness d: braking {p['imposed_braking_per_min@15m,1s']['d']:.2f}, cut-ins "
                f"{p['tight_cut_ins_per_min@15m,1s']['d']:.2f}, lc {p['lane_changes_per_min@15m,1s']['d']:.2f} "
                f"({r['seconds']:.0f} s)",
                flush=True,
            )
    write_results(args.out, "protocol_choice", results, markdown(results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
