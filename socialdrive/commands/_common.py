"""Arguments and printing that several commands share (``report``, ``ablate``, ``demo``)."""

from __future__ import annotations

import sys
from typing import Any

# The commands' default road and start (simulate, evaluate, render, validate-backends, the gym ids
# and the profiles alike): one constant for every entry point, the API's included.
from socialdrive.traffic.defaults import DEFAULT_LAYOUT


def add_cell_arguments(parser, reuse_help: str, report_only_help: str) -> None:
    """The runner's flags of the commands that run experiment cells (``reports.runner``)."""
    parser.add_argument("--workers", type=int, default=None, help="cells run at once (default: the profile's)")
    parser.add_argument("--executor", default="local", help="local (process per cell) or ray")
    add_ray_arguments(parser, "cell")
    parser.add_argument("--reuse-runs", default=None, metavar="DIR", help=reuse_help)
    parser.add_argument("--report-only", action="store_true", help=report_only_help)
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def add_set_argument(parser, help: str) -> None:
    """``--set KEY=VALUE``, repeatable, into ``args.overrides``."""
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help=help)


def add_device_argument(parser, help: str) -> None:
    """``--device auto|cpu|cuda`` (default auto: CUDA when present)."""
    parser.add_argument("--device", choices=("auto", "cpu", "cuda"), default="auto", help=help)


#: The Ray executor's flags (``calibration.ray_session``; docs/ray.md): flag -> (type, metavar, help
#: after "with --executor ray: "; TASK stands for the command's unit of work). Each defaults to None,
#: "not given": ``ray_options`` fills in the defaults the help names, and refuses a given one
#: without ``--executor ray``.
RAY_FLAGS: dict[str, tuple] = {
    "--ray-address": (
        None,
        "HOST:PORT|auto",
        "a running Ray cluster (default: $RAY_ADDRESS, else start a local Ray)",
    ),
    "--ray-timeout": (float, "S", "seconds to wait for the cluster to answer (default 30)"),
    "--cpus-per-task": (float, "N", "CPUs each TASK asks of the cluster (default 1)"),
    "--gpus-per-task": (float, "N", "GPUs each TASK asks of the cluster (default 0; e.g. 1 to train on CUDA)"),
    "--ray-runtime-env": (
        None,
        "JSON|FILE",
        "Ray's runtime_env for the workers, e.g. "
        '\'{"pip": ["socialdrive[ray]"]}\' (default: none; workers use their installed socialdrive)',
    ),
}


def flag_dest(flag: str) -> str:
    """The attribute argparse stores ``flag`` under (``--ray-address`` -> ``ray_address``): for the
    tables of flags that are declared and read back by name."""
    return flag.lstrip("-").replace("-", "_")


def flags(args, *names: str) -> dict[str, Any]:
    """The values of the flags ``names`` (argparse dests), by name: the keyword arguments of a call
    whose parameters are named as the flags, so a call lists the flags it forwards unchanged. A flag
    stored under another name than the parameter's stays an explicit keyword at the call."""
    return {name: getattr(args, name) for name in names}


def add_ray_arguments(parser, task: str) -> None:
    """The ray executor's flags (``RAY_FLAGS``) and ``--retries``; ``task`` names the unit of work."""
    for flag, (kind, metavar, what) in RAY_FLAGS.items():
        # replace, not str.format: the runtime_env example holds braces
        text = "with --executor ray: " + what.replace("TASK", task)
        parser.add_argument(flag, type=kind, default=None, metavar=metavar, help=text)
    parser.add_argument(
        "--retries",
        type=int,
        default=0,
        metavar="N",
        help=f"retry a failed {task} N times before it counts as failed (default 0)",
    )


def ray_options(args):
    """``calibration.ray_session.RayOptions`` from the flags; a Ray flag without ``--executor ray``
    is a mistake (the command would silently run locally)."""
    from socialdrive.calibration.ray_session import DEFAULT_TIMEOUT, RayOptions, parse_runtime_env

    given = [flag for flag in RAY_FLAGS if getattr(args, flag_dest(flag)) is not None]
    if given and args.executor != "ray":
        raise ValueError(f"{given[0]} needs --executor ray (got --executor {args.executor})")
    return RayOptions(
        address=args.ray_address,
        timeout=DEFAULT_TIMEOUT if args.ray_timeout is None else args.ray_timeout,
        cpus_per_task=1.0 if args.cpus_per_task is None else args.cpus_per_task,
        gpus_per_task=0.0 if args.gpus_per_task is None else args.gpus_per_task,
        retries=args.retries,
        runtime_env=parse_runtime_env(args.ray_runtime_env),
    )


def cell_options(args) -> dict:
    """The runner's settings from the flags ``add_cell_arguments`` adds, as the keyword arguments
    ``reports.build.build_report`` and ``reports.ablate.run_ablation`` both take (a bad Ray flag is
    a ``ValueError`` here, before anything runs)."""
    return {
        "workers": args.workers,
        "executor": args.executor,
        "ray_options": ray_options(args),
        "run_cells": not args.report_only,
        "progress": not args.no_progress,
        "reuse_runs": args.reuse_runs,
    }


def print_failures(command: str, failures: list[str]) -> None:
    """The cells that failed (``task: message``), one line each on stderr."""
    for f in failures:
        print(f"socialdrive {command}: failed: {f}", file=sys.stderr)


def print_outcome(command: str, result: dict) -> None:
    """The failed cells and the hypotheses' verdicts of a report, on stderr."""
    print_failures(command, result["failures"])
    for h in result["hypotheses"]:
        print(f"{h['name']}: {h['summary']}", file=sys.stderr)


def add_n_hvs_argument(parser, help: str) -> None:
    """``--n-hvs N|LO-HI``: the HV count, or a range drawn per episode (default None: the layout's,
    or the trained run's); ``help`` says which for the command."""
    parser.add_argument("--n-hvs", default=None, metavar="N|LO-HI", help=help)


def add_scenario_arguments(parser, layout_default: str | None = DEFAULT_LAYOUT, counts: bool = True) -> None:
    """The scenario options every command that simulates takes, by the option's name: ``--layout``,
    ``--traffic``, ``--n-hvs`` (a count or ``LO-HI``), ``--speed-floor``, ``--driver-spread``,
    ``--gap-scale``, ``--exit-rule``. ``layout_default`` None: the run's (evaluate, render); ``counts``
    False: no ``--n-hvs`` (validate-backends has none; evaluate adds its own help of it with
    ``add_n_hvs_argument``)."""
    from socialdrive.traffic.option_checks import EXIT_RULES
    from socialdrive.traffic.scenarios import LAYOUTS
    from socialdrive.traffic.starts import TRAFFIC_RULES

    where = "the run's" if layout_default is None else layout_default
    parser.add_argument(
        "--layout",
        default=layout_default,
        help=f"road and start: {', '.join(LAYOUTS)} (default {where}; paper: the authors' configuration)",
    )
    parser.add_argument(
        "--traffic",
        default=None,
        help=f"start rule: {', '.join(TRAFFIC_RULES)} (default: the layout's; paper: platoon, "
        "the authors'; mixed: AVs among the HVs)",
    )
    if counts:
        add_n_hvs_argument(
            parser,
            "HVs incl. an HV mission vehicle: a count, or LO-HI drawn per episode (mixed); "
            "default: dense 18, paper 12, mixed 8-14",
        )
    parser.add_argument(
        "--speed-floor",
        type=float,
        default=None,
        help="no vehicle that has not crashed drives slower [m/s] (default: the layout's; "
        "paper 10, the authors': a boxed-in merger hits the lane end; 0: it waits)",
    )
    parser.add_argument(
        "--driver-spread",
        type=float,
        default=None,
        help="relative sd of each HV's IDM/MOBIL fields around its preset (default 0: identical "
        "drivers; a presets file's per-field spread takes precedence)",
    )
    parser.add_argument(
        "--gap-scale",
        default=None,
        metavar="LO,HI",
        help="mixed: each start gap is U(LO, HI) x the follower's equilibrium gap (default 0.8,1.6)",
    )
    parser.add_argument(
        "--exit-rule",
        default=None,
        help=f"exit: {', '.join(EXIT_RULES)} (default: platoon swerve_at_ramp, the authors'; else lane_change)",
    )


def scenario_arguments(args) -> dict:
    """The scenario options the user gave (``add_scenario_arguments``), by option name."""
    names = ("layout", "traffic", "n_hvs", "speed_floor", "driver_spread", "gap_scale", "exit_rule")
    return {k: getattr(args, k) for k in names if getattr(args, k, None) is not None}
