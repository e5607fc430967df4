"""Arguments and printing that several commands share (``report``, ``ablate``, ``demo``)."""
from __future__ import annotations

import sys

# The commands' default road and start (simulate, evaluate, render, validate-backends, the gym ids
# and the profiles alike): one constant for every entry point, the API's included.
from socialdrive.traffic.defaults import DEFAULT_LAYOUT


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


def add_scenario_arguments(parser, layout_default: str | None = DEFAULT_LAYOUT, counts: bool = True) -> None:
    """The scenario options every command that simulates takes, by the option's name: ``--layout``,
    ``--traffic``, ``--n-hvs`` (a count or ``LO-HI``), ``--speed-floor``, ``--driver-spread``,
    ``--gap-scale``, ``--exit-rule``. ``layout_default`` None: the run's (evaluate, render)."""
    from socialdrive.traffic.option_checks import EXIT_RULES
    from socialdrive.traffic.scenarios import LAYOUTS
    from socialdrive.traffic.starts import TRAFFIC_RULES

    where = "the run's" if layout_default is None else layout_default
    parser.add_argument("--layout", default=layout_default,
                        help=f"road and start: {', '.join(LAYOUTS)} (default {where}; paper: the authors' configuration)")
    parser.add_argument("--traffic", default=None,
                        help=f"start rule: {', '.join(TRAFFIC_RULES)} (default: the layout's; paper: platoon, "
                             "the authors'; mixed: AVs among the HVs)")
    if counts:
        parser.add_argument("--n-hvs", default=None, metavar="N|LO-HI",
                            help="HVs incl. an HV mission vehicle: a count, or LO-HI drawn per episode (mixed); "
                                 "default: dense 18, paper 12, mixed 8-14")
    parser.add_argument("--speed-floor", type=float, default=None,
                        help="no vehicle that has not crashed drives slower [m/s] (default: the layout's; "
                             "paper 10, the authors': a boxed-in merger hits the lane end; 0: it waits)")
    parser.add_argument("--driver-spread", type=float, default=None,
                        help="relative sd of each HV's IDM/MOBIL fields around its preset (default 0: identical "
                             "drivers; a presets file's per-field spread takes precedence)")
    parser.add_argument("--gap-scale", default=None, metavar="LO,HI",
                        help="mixed: each start gap is U(LO, HI) x the follower's equilibrium gap (default 0.8,1.6)")
    parser.add_argument("--exit-rule", default=None,
                        help=f"exit: {', '.join(EXIT_RULES)} (default: platoon swerve_at_ramp, the authors'; "
                             "else lane_change)")


def scenario_arguments(args) -> dict:
    """The scenario options the user gave (``add_scenario_arguments``), by option name."""
    names = ("layout", "traffic", "n_hvs", "speed_floor", "driver_spread", "gap_scale", "exit_rule")
    return {k: getattr(args, k) for k in names if getattr(args, k, None) is not None}
