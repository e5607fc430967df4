"""``socialdrive calibrate``: sweep driver parameters, classify behaviour by SLE, write presets.

    socialdrive calibrate --scenario merge --samples 1000 --seeds 3 --sampler lhs --workers 2 --out runs/cal-merge

writes ``DIR/sweep.parquet``, ``DIR/presets.json``, ``DIR/figures/`` and ``DIR/summary.md``
(``calibration.sweep``). Running the same command again resumes; a DIR from a different
configuration is refused.

    socialdrive calibrate --from-tracks tracks.parquet --out DIR [--classifier presets.json]
                          [--prior literature|population|none] [--resamples 10]
                          [--leader-speed-filter recorded|savgol2|savgol4] [--leader-speed-window S]

fits every recorded driver (IDM per car-following episode with 95 % intervals under the prior,
MOBIL from lane changes), classifies them by their identified fields with a calibrated presets
file's classifier (default: the shipped one of ``--scenario``, merge), measures each class's
stability over ``--resamples`` resamples and writes presets as class medians with their spread
(``calibration.tracks``). ``--radius``, ``--duration`` (SLE window), ``--policy-frequency`` and
``--seeds`` keep their protocol meaning.
"""

from __future__ import annotations

import json

#: The sweep protocol's numeric settings: flag, ``Protocol`` field, type and help ({:g}: the
#: default, ``Protocol()``'s). ``add_arguments`` declares them, ``build_config`` hands them over.
PROTOCOL_NUMBERS = (
    ("--probes", "n_probes", int, "probe HVs carrying the sample (default {:g})"),
    ("--n-hvs", "n_hvs", int, "HVs on the road (default {:g})"),
    ("--duration", "duration", float, "seconds per episode (default {:g})"),
    ("--policy-frequency", "policy_frequency", float, "recorded frames per second (default {:g})"),
    ("--radius", "radius", float, "traffic-graph radius in m (default {:g})"),
    ("--lanes", "lanes", int, "main lanes of the calibration road (default {:g})"),
    (
        "--lane-cost",
        "lane_cost",
        float,
        "metres one lane counts in the lane-aware closeness (the reported sle_lane figure; default {:g})",
    ),
    (
        "--cut-in-time-gap",
        "cut_in_time_gap",
        float,
        "a cut-in is tight below this time gap of the new follower, s (default {:g})",
    ),
)


def add_arguments(parser):
    from socialdrive.calibration.idm_fit import LEADER_SPEED_FILTERS, FitConfig
    from socialdrive.calibration.protocol import AGGREGATES, BACKENDS, STATISTICS, Protocol
    from socialdrive.calibration.space import SAMPLERS
    from socialdrive.calibration.sweep import EXECUTORS

    from ._common import add_ray_arguments

    d = Protocol()
    parser.add_argument(
        "--scenario", default=None, choices=("merge", "exit"), help="road scenario (required unless --from-tracks)"
    )
    parser.add_argument(
        "--from-tracks",
        default=None,
        metavar="TRACKS.parquet",
        help="calibrate from recorded tracks (socialdrive import-tracks) instead of a sweep",
    )
    parser.add_argument(
        "--classifier",
        default=None,
        metavar="PRESETS.json",
        help="with --from-tracks: presets file whose classifier classifies the drivers "
        "(default: the shipped presets of --scenario, merge)",
    )
    parser.add_argument(
        "--prior",
        default="literature",
        choices=("literature", "population", "none"),
        help="with --from-tracks: prior of the IDM fits: literature (weak, published IDM ranges; "
        "default), population (fitted across the file's drivers) or none",
    )
    parser.add_argument(
        "--resamples",
        type=int,
        default=10,
        help="with --from-tracks: resamples of each driver's identified fields for its class "
        "stability (default 10; 0: none)",
    )
    parser.add_argument(
        "--leader-speed-filter",
        default="recorded",
        choices=LEADER_SPEED_FILTERS,
        help="with --from-tracks: the leader's speed in the IDM fits: recorded (as the file gives it; default), "
        "or re-derived from the leader's positions by a Savitzky-Golay derivative of order 2 or 4 over "
        "--leader-speed-window (order 4: less smoothing bias at the leader's speed changes)",
    )
    parser.add_argument(
        "--leader-speed-window",
        type=float,
        default=FitConfig.leader_speed_window,
        metavar="S",
        help=f"with --from-tracks: seconds of that derivative (default {FitConfig.leader_speed_window:g}; "
        "with recorded: the window the file's speeds were derived with, for the leader's noise; 0: not derived)",
    )
    parser.add_argument("--samples", type=int, default=1000, help="parameter sets to sample (default 1000)")
    parser.add_argument("--seeds", type=int, default=3, help="episodes (seeds) per sample (default 3)")
    parser.add_argument("--sampler", default="lhs", choices=SAMPLERS, help="sampler (default lhs)")
    parser.add_argument("--seed", type=int, default=0, help="the sampler's seed (default 0)")
    parser.add_argument("--workers", type=int, default=1, help="parallel worker processes (default 1)")
    parser.add_argument("--out", required=True, help="output directory (resumed when it holds this sweep)")
    parser.add_argument("--executor", default="local", choices=EXECUTORS, help="local process pool or Ray")
    add_ray_arguments(parser, "chunk of samples")
    parser.add_argument("--backend", default=d.backend, choices=BACKENDS, help=f"simulator (default {d.backend})")
    parser.add_argument(
        "--space",
        default=None,
        metavar="FILE.toml",
        help="parameter space: [ranges] field = [low, high], [fixed] field = value",
    )
    for flag, metavar, what in (
        ("--range", "FIELD=LOW:HIGH", "vary a field over [LOW, HIGH]"),
        ("--fix", "FIELD=VALUE", "hold a field at VALUE"),
    ):
        parser.add_argument(
            flag, action="append", default=[], metavar=metavar, help=f"{what} (repeatable; overrides --space)"
        )
    for flag, field, kind, what in PROTOCOL_NUMBERS:
        default = getattr(d, field)
        parser.add_argument(flag, type=kind, default=default, help=what.format(default))
    parser.add_argument(
        "--statistic", default=d.statistic, choices=STATISTICS, help=f"SLE per probe (default {d.statistic})"
    )
    parser.add_argument(
        "--aggregate",
        default=d.aggregate,
        choices=AGGREGATES,
        help=f"centre over probes and seeds (default {d.aggregate}: 20%% trimmed mean)",
    )
    parser.add_argument("--chunk", type=int, default=None, help="samples per task (default: 32 fast, 1 highway)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--json", action="store_true", help="print the result as one JSON object")


#: the keys of ``calibrate --from-tracks --json``, in this order
TRACKS_JSON_KEYS = (
    "dir",
    "drivers",
    "episodes",
    "class_counts",
    "presets",
    "spread",
    "prior",
    "identified_share",
    "identified_count",
    "median_rmspe",
    "median_stability",
    "uncertain_classes",
    "seconds",
)
#: the keys of ``calibrate --json`` (a sweep), in this order
SWEEP_JSON_KEYS = (
    "dir",
    "simulated",
    "skipped",
    "seconds",
    "samples_per_minute",
    "workers",
    "executor",
    "class_counts",
    "axis_class_counts",
    "validation",
)


def _print_json(result: dict, keys) -> None:
    """The ``--json`` object: the ``keys`` of ``result``, in that order."""
    print(json.dumps({k: result[k] for k in keys}, default=float))


def build_config(args):
    from socialdrive.calibration.protocol import Protocol
    from socialdrive.calibration.space import ParameterSpace
    from socialdrive.calibration.sweep import SweepConfig

    from ._common import flag_dest, flags

    space = ParameterSpace.from_toml(args.space) if args.space else ParameterSpace.default()
    space = space.with_flags(ranges=args.range, fixed=args.fix)
    numbers = {field: getattr(args, flag_dest(flag)) for flag, field, _, _ in PROTOCOL_NUMBERS}
    protocol = Protocol(**flags(args, "scenario", "statistic", "aggregate", "backend"), **numbers)
    return SweepConfig(space=space, protocol=protocol, **flags(args, "samples", "seeds", "sampler", "seed"))


def run_from_tracks(args) -> int:
    from socialdrive.calibration.idm_fit import FitConfig
    from socialdrive.calibration.protocol import Protocol
    from socialdrive.calibration.tracks import TracksConfig, calibrate_from_tracks

    from ._common import flags

    Protocol(**flags(args, "radius", "duration", "policy_frequency"))  # validates
    if args.seeds is None or args.seeds <= 0:
        raise ValueError(f"--seeds {args.seeds} must be a positive integer (>= 1)")
    if args.resamples is None or args.resamples < 0:
        raise ValueError(f"--resamples {args.resamples} must be an integer >= 0")
    if not args.leader_speed_window >= 0:
        raise ValueError(f"--leader-speed-window {args.leader_speed_window:g} must be >= 0 seconds")
    if args.leader_speed_filter != "recorded" and args.leader_speed_window == 0:
        raise ValueError(
            f"--leader-speed-filter {args.leader_speed_filter} re-derives the leader's speed and needs "
            "--leader-speed-window > 0 seconds"
        )
    config = TracksConfig(
        radius=args.radius,
        window=args.duration,
        sle_frequency=args.policy_frequency,
        **flags(args, "seeds", "prior", "resamples"),
        # validated by FitConfig: a bad filter or window is one line naming the accepted values
        fit=FitConfig(leader_speed_filter=args.leader_speed_filter, leader_speed_window=args.leader_speed_window),
    )
    result = calibrate_from_tracks(
        args.from_tracks,
        args.out,
        presets_path=args.classifier,
        scenario=args.scenario or "merge",
        config=config,
        progress=not args.no_progress,
    )
    if args.json:
        _print_json(result, TRACKS_JSON_KEYS)
        return 0
    counts = result["class_counts"]
    print(
        f"{result['dir']}: {result['drivers']} drivers from {result['episodes']} car-following episodes, "
        f"median RMSPE {result['median_rmspe']:.4f} ({result['seconds']:.1f} s)"
    )
    print("classes: " + ", ".join(f"{n} {counts[n]}" for n in counts))
    print(
        "identified: "
        + ", ".join(f"{f} {result['identified_count'][f]} ({v:.0%})" for f, v in result["identified_share"].items())
        + f" (prior {result['prior']})"
    )
    print(f"class stability: median {result['median_stability']:.0%}, {result['uncertain_classes']} drivers uncertain")
    print(f"wrote {result['dir']}/presets.json (with spread), drivers.parquet, episodes.parquet, figures/, summary.md")
    return 0


def run(args) -> int:
    from socialdrive.calibration.sweep import run_sweep

    if args.from_tracks:
        return run_from_tracks(args)
    if args.scenario is None:
        raise ValueError("--scenario is required (merge or exit) unless --from-tracks is given")
    if args.samples is None or args.samples <= 0:
        raise ValueError(f"--samples {args.samples} must be a positive integer (>= 1)")
    from ._common import flags, ray_options

    options = ray_options(args)  # a bad Ray flag is found before anything is written
    config = build_config(args)
    result = run_sweep(
        config,
        args.out,
        **flags(args, "workers", "executor", "chunk"),
        progress=not args.no_progress,
        ray_options=options,
    )
    if args.json:
        _print_json(result, SWEEP_JSON_KEYS)
        return 0
    if result["simulated"]:
        print(
            f"{result['dir']}: {result['simulated']} samples simulated, {result['skipped']} resumed, "
            f"{result['seconds']:.1f} s ({result['samples_per_minute']:.0f} samples/min with {args.workers} "
            f"{args.executor} worker(s))"
        )
    else:
        print(f"{result['dir']}: all {result['skipped']} samples were already simulated; refitted")
    counts = result["class_counts"]
    print("classes (single label): " + ", ".join(f"{n} {counts[n]}" for n in counts))
    for axis, c in result["axis_class_counts"].items():
        print(f"{axis} classes: " + ", ".join(f"{n} {c[n]}" for n in c))
    for name, v in result["validation"].items():
        print(
            f"calibrated {name}: (lateral, longitudinal) = ({v['lateral']}, {v['longitudinal']}) -> {v['behavior']}; "
            f"scores {v['score_lateral']:+.2f}, {v['score_longitudinal']:+.2f} -> {v['score']:+.2f} moderate bands; "
            f"{v['lane_changes_per_vehicle_minute']:.2f} lane changes per probe-minute"
        )
    print(f"wrote {result['dir']}/presets.json, sweep.parquet, figures/, summary.md")
    return 0
