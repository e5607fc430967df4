"""``socialdrive bench TARGET``: benchmarks that print ratios against a reference measured in the
same run. Not tests: tests check correctness, benchmarks check speed."""

from __future__ import annotations

import importlib

from ._common import add_device_argument

#: target -> module with ``add_arguments(parser)`` (optional) and ``run(args)``
TARGETS = {
    "centrality": "socialdrive.bench.centrality",
    "highway": "socialdrive.bench.highway",
    "sim": "socialdrive.bench.sim",
    "marl": "socialdrive.bench.marl",
}


def add_arguments(parser):
    parser.add_argument("target", choices=[*TARGETS, "all"], help="what to measure")
    parser.add_argument("--quick", action="store_true", help="fewer repetitions (a quick look, noisier)")
    parser.add_argument("--json", action="store_true", help="print one JSON object per benchmark")
    add_device_argument(parser, "marl: where the networks run (auto: CUDA when present)")


def run(args) -> int:
    targets = list(TARGETS) if args.target == "all" else [args.target]
    status = 0
    for target in targets:
        status |= int(importlib.import_module(TARGETS[target]).run(args) or 0)
    return status
