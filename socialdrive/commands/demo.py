"""``socialdrive demo``: the smoke pipeline end to end on built-in defaults (what ``make demo`` runs).

Calibrates driver presets on a small sweep, trains the smoke-sized AVs of every study, evaluates
them, and writes the report; prints the path of ``index.html`` last. Equivalent to

    socialdrive report all --profile smoke --out runs/demo

(``reports.build.build_report``) and, like it, resumes when run again (a finished demo only
rewrites the report). Smoke numbers
come from seconds of training and a few episodes: they show the pipeline works, not the paper's
results (use ``--profile standard`` for those).
"""

from __future__ import annotations

import sys
import time

from socialdrive.traffic.checks import check_int

from ._common import print_outcome


def add_arguments(parser):
    parser.add_argument("--out", default="runs/demo", help="results and report folder (default runs/demo)")
    parser.add_argument("--workers", type=int, default=2, help="cells run at once (default 2)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args) -> int:
    from socialdrive.reports.build import build_report
    from socialdrive.reports.profiles import STUDIES

    check_int("--workers", args.workers, low=1)
    t0 = time.time()
    print(
        f"socialdrive demo: smoke profile, every study ({', '.join(STUDIES)}), {args.workers} workers, into {args.out}",
        file=sys.stderr,
    )
    res = build_report(list(STUDIES), "smoke", args.out, workers=args.workers, progress=not args.no_progress)
    print_outcome("demo", res)
    print(
        f"socialdrive demo: done in {time.time() - t0:.0f} s (trained {res['trained']}, evaluated {res['evaluated']}, "
        f"reused {res['skipped']}); the report:",
        file=sys.stderr,
    )
    print(res["index"])
    return 1 if res["failures"] else 0
