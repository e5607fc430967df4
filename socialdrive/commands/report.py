"""``socialdrive report STUDY|all --profile P --out DIR``: run a study's grid and write the report.

Runs (or resumes) every cell the chosen studies' grids ask for under ``DIR`` (see
``reports.runner``), then writes ``DIR/index.html`` (self-contained) and ``DIR/report.md``, the
tidy results ``DIR/results/STUDY.parquet|csv``, every table as ``DIR/tables/*.csv``, every figure
as ``DIR/figures/*.png``, the hypotheses' verdicts as ``DIR/hypotheses.json`` and the wall time
of each invocation in ``DIR/timings.json`` (``reports.build``). A failed cell does not stop the
others; it is listed in ``DIR/failures.json`` and the exit status is 1. Rerunning the same
command resumes.

    socialdrive report all --profile smoke --out runs/report-smoke
    socialdrive report adaptation,safety --profile standard --out runs/report-standard --workers 2
    socialdrive report comparison --profile standard --set traffic=mixed --set n_hvs=8-14 --out runs/cmp-mixed

``--set KEY=VALUE`` (a ``socialdrive train --set`` key) trains every cell with it on top of the
grids' own settings (each network is then tested in its own configuration), e.g. the studies on
another start rule or speed floor.
"""

from __future__ import annotations

import sys

from socialdrive.reports.profiles import PROFILES, STUDIES, check_profile, expand_studies
from socialdrive.traffic.checks import check_int

from ._common import add_cell_arguments, add_set_argument, cell_options, print_outcome


def add_arguments(parser):
    parser.add_argument("study", help=f"a study ({', '.join(STUDIES)}), a comma-separated list, or all")
    parser.add_argument("--profile", default="smoke", help=f"scale: {', '.join(PROFILES)} (default smoke)")
    parser.add_argument("--out", required=True, help="results and report folder (resumed when rerun)")
    add_cell_arguments(
        parser,
        reuse_help="take trained runs from DIR/KEY when their config matches (e.g. data/reference/standard/runs)",
        report_only_help="write the report from the finished cells without running anything",
    )
    add_set_argument(
        parser,
        "a training setting for every cell, on top of the grids' (e.g. traffic=mixed, "
        "speed_floor=0); any `socialdrive train --set` key",
    )
    parser.add_argument(
        "--export-reference",
        default=None,
        metavar="DIR",
        help="after the report, copy its tables, figures, results, page and the trained networks "
        "(config.json, model.pt, metrics.csv per run) to DIR (e.g. data/reference/standard)",
    )


def run(args) -> int:
    from socialdrive.reports.build import build_report
    from socialdrive.reports.export import export_reference

    studies = expand_studies(args.study)
    check_profile(args.profile)
    if args.workers is not None:
        check_int("--workers", args.workers, low=1)
    from socialdrive.marl.config import parse_overrides

    overrides = parse_overrides(args.overrides)  # an unknown key or a bad value: one line naming it
    result = build_report(studies, args.profile, args.out, train_overrides=overrides, **cell_options(args))
    print_outcome("report", result)
    if args.export_reference:
        dest = export_reference(args.out, args.export_reference)
        print(f"socialdrive report: reference results copied to {dest}", file=sys.stderr)
    print(result["index"])
    return 1 if result["failures"] else 0
