"""Arguments and printing that several commands share (``report``, ``ablate``, ``demo``)."""
from __future__ import annotations

import sys


def add_cell_arguments(parser, reuse_help: str, report_only_help: str) -> None:
    """The runner's flags of the commands that run experiment cells (``reports.runner``)."""
    parser.add_argument("--workers", type=int, default=None, help="cells run at once (default: the profile's)")
    parser.add_argument("--executor", default="local", help="local (process per cell) or ray")
    parser.add_argument("--ray-address", default=None, help="a running Ray cluster (default: start a local one)")
    parser.add_argument("--reuse-runs", default=None, metavar="DIR", help=reuse_help)
    parser.add_argument("--report-only", action="store_true", help=report_only_help)
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def print_outcome(command: str, result: dict) -> None:
    """The failed cells and the hypotheses' verdicts of a report, on stderr."""
    for f in result["failures"]:
        print(f"socialdrive {command}: failed: {f}", file=sys.stderr)
    for h in result["hypotheses"]:
        print(f"{h['name']}: {h['summary']}", file=sys.stderr)
