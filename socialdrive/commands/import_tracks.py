"""``socialdrive import-tracks``: an NGSIM export or a highD recording to a Trajectory Parquet file.

    socialdrive import-tracks --list trajectories.csv                      # locations, periods, vehicles
    socialdrive import-tracks trajectories.csv --location i-80 --period 1 --out i80.parquet
    socialdrive import-tracks --format highd data/highd/01_tracks.csv --out tracks.parquet

``traffic.tracks.import_tracks``: the NGSIM export as published (any row order, reused ids per
period, several locations, both directions of the arterials, ``Total_Frames`` checked), or a
highD recording (its folder, one of its files, or the three files); a malformed file is one line
naming the file, row and column or vehicle, and ``--out`` is left untouched.
"""

from __future__ import annotations

import json


def add_arguments(parser):
    from socialdrive.traffic.tracks import FORMATS, PARTIAL

    parser.add_argument(
        "path",
        nargs="+",
        help="NGSIM: the trajectories CSV; highD: the recording's folder, its XX_tracks.csv, or its three files",
    )
    parser.add_argument(
        "--format", default=None, choices=FORMATS, help="recording format (default: told from the file)"
    )
    parser.add_argument(
        "--out", default=None, help="Parquet file to write (a traffic.Trajectory); required unless --list"
    )
    parser.add_argument(
        "--list",
        action="store_true",
        help="print what the file holds (locations, periods, vehicles, time span) and write nothing",
    )
    # the NGSIM selections: repeatable, each a list for import_tracks to keep (None: all)
    for flag, kind, metavar, what in (
        ("--location", None, "NAME", "this Location (repeatable; e.g. us-101, i-80, lankershim, peachtree)"),
        ("--period", int, "N", "recording period N (repeatable; numbers as --list prints them)"),
    ):
        parser.add_argument(flag, action="append", type=kind, default=None, metavar=metavar, help=f"NGSIM: keep {what}")
    parser.add_argument(
        "--partial",
        default="error",
        choices=PARTIAL,
        help="vehicles with fewer rows than Total_Frames / numFrames: error (default: a file cut "
        "short is refused), drop them, or keep them",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--json", action="store_true", help="print the result as one JSON object")


def _print_listing(listing) -> None:
    if listing["format"] == "highd":
        print(f"{'recording':<10} {'vehicles':>8} {'-x (1)':>7} {'+x (2)':>7} {'rows':>9} {'Hz':>4}  lanes")
        for name, r in listing["recordings"].items():
            rows = "" if r["rows"] is None else r["rows"]
            lanes = ", ".join(f"{k} {v}" for k, v in r["lanes"].items())
            print(
                f"{name:<10} {r['vehicles']:>8} {r['towards -x (1)']:>7} {r['towards +x (2)']:>7} {rows:>9} "
                f"{r['frame_rate']:>4g}  {lanes}"
            )
        return
    print(f"{listing['file']}: {listing['rows']} rows")
    print(f"{'location':<12} {'period':>6} {'vehicles':>8} {'rows':>9}  time span")
    for name, loc in listing["locations"].items():
        for p, info in loc["periods"].items():
            span = (
                f"{info['start']} .. {info['end'][11:]} ({info['seconds'] / 60:.1f} min)"
                if "start" in info
                else f"{info['frames']} frames (no Global_Time)"
            )
            print(f"{name or '(none)':<12} {p:>6} {info['vehicles']:>8} {info['rows']:>9}  {span}")


def run(args) -> int:
    from socialdrive.traffic.tracks import import_tracks, list_tracks

    from ._common import flags

    path = args.path[0] if len(args.path) == 1 else args.path
    if args.list:
        listing = list_tracks(path, args.format)
        if args.json:
            print(json.dumps(listing, default=str))
        else:
            _print_listing(listing)
        return 0
    if not args.out:
        raise ValueError("--out is required (the Parquet file to write), unless --list")
    result = import_tracks(
        path,
        args.format,
        args.out,
        progress=not args.no_progress,
        **flags(args, "location", "period", "partial"),
    )
    if args.json:
        print(json.dumps(result, default=str))
        return 0
    print(
        f"{result['out']}: {result['vehicles']} vehicles, {result['frames']} frames at "
        f"{1.0 / result['dt']:g} Hz, {result['rows']} rows ({result['seconds']:.1f} s)"
    )
    for name, loc in (result.get("locations") or {}).items():
        print(
            f"  {name or '(no Location column)'}: periods {', '.join(map(str, loc['periods']))}, "
            f"{loc['vehicles']} vehicles, {loc['rows']} rows"
        )
    notes = []
    if result.get("duplicates_dropped"):
        notes.append(f"{result['duplicates_dropped']} exact duplicate rows dropped")
    if result.get("partial_vehicles"):
        notes.append(f"{result['partial_vehicles']} vehicles with fewer rows than their frame count ({args.partial})")
    if not result.get("total_frames_checked"):
        notes.append("rows per vehicle not checked (no Total_Frames / numFrames column)")
    if notes:
        print("  " + "; ".join(notes))
    return 0
