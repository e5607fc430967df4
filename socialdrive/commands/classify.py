"""``socialdrive classify``: classify one parameter set with a calibrated classifier.

    socialdrive classify --params '{"time_headway": 0.5, "max_accel": 6}' --scenario merge --json

simulates the probe protocol stored with the presets for that parameter set (unspecified fields
take the moderate preset's values) and prints ``{"behavior", "sle_l", "sle_o"}``.
"""
from __future__ import annotations

import json


def add_arguments(parser):
    parser.add_argument("--params", required=True, help="JSON object of DriverParams fields, e.g. '{\"time_headway\": 0.5}'; "
                        "fields not given take the paper's moderate values (the DriverParams defaults)")
    parser.add_argument("--scenario", required=True, choices=("merge", "exit"), help="road scenario")
    parser.add_argument("--presets", default=None, metavar="FILE",
                        help="calibrated presets file (default: the shipped calibration/presets/SCENARIO.json)")
    parser.add_argument("--seeds", type=int, default=None, help="episodes to simulate (default: the sweep's)")
    parser.add_argument("--backend", default=None, choices=("fast", "highway"), help="simulator (default: the sweep's)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args) -> int:
    from calibration.classify import classify_params, parse_params

    params = parse_params(args.params)
    result = classify_params(params, args.scenario, presets_path=args.presets, seeds=args.seeds,
                             backend=args.backend)
    if args.json:
        print(json.dumps({"behavior": result["behavior"], "sle_l": result["sle_l"], "sle_o": result["sle_o"]}))
    else:
        print(f"{result['behavior']} (SLE_l {result['sle_l']:.4g}, SLE_o {result['sle_o']:.4g}, "
              f"score {result['score']:.3f}; thresholds {result['thresholds'][0]:.3f} / {result['thresholds'][1]:.3f}; "
              f"{result['seeds']} seeds on {result['backend']}, presets {result['presets']})")
    return 0
