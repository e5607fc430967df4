"""``socialdrive ablate GRID.toml --out DIR``: run a user-written grid of settings and report it.

The grid file (format: ``reports.ablation_grid``; examples in ``examples/ablations/``) declares the base
settings, the training axes (each value trains a network) and the evaluation axes (the networks
are tested on each value), the seeds, the metrics and the plots. Every mistake in it is found
before anything runs. The cells run on the studies' resumable runner: rerunning the same command
after an interruption (even ``kill -9``) redoes nothing that finished. Writes ``DIR/index.html``
(self-contained), ``DIR/report.md``, ``DIR/results.parquet|csv`` (one row per evaluation),
``DIR/cells.parquet|csv`` (one row per cell, training seeds pooled), ``DIR/figures/*.png``,
``DIR/tables/*.csv``, ``DIR/ablate.log`` (what each invocation found finished and ran) and
``DIR/timings.json``.

    socialdrive ablate examples/ablations/phi_safe_th.toml --out runs/ablate-phi --profile smoke
"""

from __future__ import annotations

from socialdrive.reports.profiles import PROFILES

from ._common import add_cell_arguments, cell_options, print_failures


def add_arguments(parser):
    parser.add_argument("grid", metavar="GRID.toml", help="the ablation's grid file")
    parser.add_argument("--out", required=True, help="results and report folder (resumed when rerun)")
    parser.add_argument(
        "--profile", default=None, help=f"scale: {', '.join(PROFILES)} (default: the grid's base.profile)"
    )
    add_cell_arguments(
        parser,
        reuse_help="take trained runs from DIR/KEY when their config matches (default: the profile's shipped runs)",
        report_only_help="write the page from the finished cells, run nothing",
    )


def run(args) -> int:
    from socialdrive.reports.ablate import run_ablation

    res = run_ablation(args.grid, args.out, profile=args.profile, **cell_options(args))
    print_failures("ablate", res["failures"])
    print(res["index"])
    return 1 if res["failures"] else 0
