"""``socialdrive import-tracks``: a highD- or NGSIM-style recording to a Trajectory Parquet file.

    socialdrive import-tracks --format highd data/highd/01_tracks.csv --out tracks.parquet
    socialdrive import-tracks --format ngsim us101.csv --out tracks.parquet

``traffic.tracks.import_tracks``: streaming, with a progress bar; a malformed file is one line
naming the file, row and column, and ``--out`` is left untouched.
"""
from __future__ import annotations

import json


def add_arguments(parser):
    from traffic.tracks import FORMATS

    parser.add_argument("path", help="highD: XX_tracks.csv (or its directory); NGSIM: the trajectories CSV")
    parser.add_argument("--format", required=True, choices=FORMATS, help="recording format")
    parser.add_argument("--out", required=True, help="Parquet file to write (a traffic.Trajectory)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--json", action="store_true", help="print the result as one JSON object")


def run(args) -> int:
    from traffic.tracks import import_tracks

    result = import_tracks(args.path, args.format, args.out, progress=not args.no_progress)
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"{result['out']}: {result['vehicles']} vehicles, {result['frames']} frames at "
          f"{1.0 / result['dt']:g} Hz, {result['rows']} rows ({result['seconds']:.1f} s)")
    return 0
