"""``socialdrive classify``: classify one parameter set with a calibrated classifier.

    socialdrive classify --params '{"time_headway": 0.5, "max_accel": 6}' --scenario merge --json

simulates the probe protocol stored with the presets for that parameter set (unspecified fields
take the moderate preset's values) and prints its classes on the two axes and their combination:
``{"lateral", "longitudinal", "behavior", "score_lateral", "score_longitudinal", "score",
"lane_changes_per_probe_minute", "sle_l", "sle_o", "lateral_figures"}`` (``behavior``: the single
label, the combination of the axes; scores in moderate bands, classes at -1/2 and +1/2).
"""

from __future__ import annotations

import json


def add_arguments(parser):
    parser.add_argument(
        "--params",
        required=True,
        help="JSON object of DriverParams fields, e.g. '{\"time_headway\": 0.5}'; "
        "fields not given take the paper's moderate values (the DriverParams defaults)",
    )
    parser.add_argument("--scenario", required=True, choices=("merge", "exit"), help="road scenario")
    parser.add_argument(
        "--presets",
        default=None,
        metavar="FILE",
        help="calibrated presets file (default: the shipped calibration/presets/SCENARIO.json)",
    )
    parser.add_argument("--seeds", type=int, default=None, help="episodes to simulate (default: the sweep's)")
    parser.add_argument("--backend", default=None, choices=("fast", "highway"), help="simulator (default: the sweep's)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args) -> int:
    from socialdrive.calibration.classify import classify_params, parse_params

    params = parse_params(args.params)
    result = classify_params(params, args.scenario, presets_path=args.presets, seeds=args.seeds, backend=args.backend)
    from socialdrive.calibration.protocol import LATERAL_FEATURES

    if args.json:
        print(
            json.dumps(
                {
                    k: result[k]
                    for k in (
                        "lateral",
                        "longitudinal",
                        "behavior",
                        "score_lateral",
                        "score_longitudinal",
                        "score",
                        "sle_l",
                        "sle_o",
                    )
                }
                | {
                    "lane_changes_per_probe_minute": result["lane_changes_per_vehicle_minute"],
                    "lateral_figures": {f: result.get(f) for f in LATERAL_FEATURES},
                }
            )
        )
    elif result["lateral"] is None:  # a presets file with a one-score classifier
        print(
            f"{result['behavior']} (SLE_l {result['sle_l']:.4g}, SLE_o {result['sle_o']:.4g}, "
            f"score {result['score']:.3f}; thresholds {result['thresholds'][0]:.3f} / {result['thresholds'][1]:.3f}; "
            f"{result['seeds']} seeds on {result['backend']}, presets {result['presets']})"
        )
    else:
        print(
            f"(lateral, longitudinal) = ({result['lateral']}, {result['longitudinal']}) -> {result['behavior']} "
            f"(scores in moderate bands: lateral {result['score_lateral']:+.2f}, longitudinal "
            f"{result['score_longitudinal']:+.2f}, combined {result['score']:+.2f}; classes at -0.5 / +0.5; "
            f"lane changes {result['lane_changes_per_vehicle_minute']:.2f} per probe-minute; SLE_l {result['sle_l']:.4g}, "
            f"SLE_o {result['sle_o']:.4g}; {result['seeds']} seeds on {result['backend']}, presets {result['presets']})"
        )
    return 0
