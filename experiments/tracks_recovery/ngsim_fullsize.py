"""Wall time and peak memory of ``import-tracks`` on a file the size of the official NGSIM export.

    python experiments/tracks_recovery/ngsim_fullsize.py            # full size (~11.8 M rows, ~1.5 GB)
    python experiments/tracks_recovery/ngsim_fullsize.py --scale 0.1

Generates a CSV in the portal's layout (``calibration.ngsim_export``: 25 columns, four locations,
ten periods with reused ids, rows in time order, arterial directions, duplicate rows), then, each
in a fresh process so that peak memory is its own: ``list_tracks`` (= ``import-tracks --list``) and
``import_tracks`` of the whole file (= ``import-tracks FILE --out OUT``). Writes
``results/ngsim_fullsize.json`` and deletes the generated CSV and Parquet files (disk is limited).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent.parent))

from stages import put_measured, run_in_process  # noqa: E402  (this folder: sys.path[0] when run as a script)


def _stage(queue, name: str, path: str, out: str) -> None:
    from socialdrive.traffic.tracks import import_tracks, list_tracks

    start = time.perf_counter()
    if name == "list":
        listing = list_tracks(path)
        result = {
            "locations": {
                k: {"periods": len(v["periods"]), "vehicles": v["vehicles"], "rows": v["rows"]}
                for k, v in listing["locations"].items()
            },
            "rows": listing["rows"],
        }
    else:
        r = import_tracks(path, "ngsim", out, progress=False)
        result = {k: r[k] for k in ("vehicles", "frames", "rows", "duplicates_dropped", "locations")}
        result["out_bytes"] = os.path.getsize(out)
    put_measured(queue, name, start, result, wall="wall_seconds")


def run_stage(name: str, path: Path, out: Path) -> dict:
    return run_in_process(name, _stage, name, str(path), str(out))


def main(argv=None) -> int:
    from socialdrive.calibration.ngsim_export import FULL, write_ngsim_export

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scale", type=float, default=1.0, help="share of the full size's vehicles (default 1)")
    parser.add_argument(
        "--work",
        default=str(HERE / "results" / "fullsize_work"),
        help="folder for the generated files (deleted afterwards)",
    )
    parser.add_argument("--keep", action="store_true", help="keep the generated files")
    args = parser.parse_args(argv)
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    csv_path, out = work / "ngsim_export.csv", work / "ngsim_export.parquet"
    sites = tuple(replace(s, vehicles=max(1, int(round(s.vehicles * args.scale)))) for s in FULL)
    try:
        t = time.perf_counter()
        info = write_ngsim_export(csv_path, sites, seed=0)
        info.update(generate_seconds=time.perf_counter() - t, csv_bytes=os.path.getsize(csv_path))
        print(f"generated {info['rows']:,} rows, {info['csv_bytes'] / 1e9:.2f} GB in {info['generate_seconds']:.0f} s")
        listing = run_stage("list", csv_path, out)
        print(
            f"list:   {listing['wall_seconds']:.1f} s wall, {listing['cpu_seconds']:.1f} s CPU, "
            f"peak {listing['peak_rss_mb']:.0f} MB"
        )
        imported = run_stage("import", csv_path, out)
        print(
            f"import: {imported['wall_seconds']:.1f} s wall, {imported['cpu_seconds']:.1f} s CPU, "
            f"peak {imported['peak_rss_mb']:.0f} MB; {imported['vehicles']:,} vehicles, {imported['rows']:,} rows, "
            f"{imported['duplicates_dropped']} duplicates dropped, output {imported['out_bytes'] / 1e6:.0f} MB"
        )
        result = {"scale": args.scale, "cpus": os.cpu_count(), "generated": info, "list": listing, "import": imported}
        name = "ngsim_fullsize.json" if args.scale == 1.0 else f"ngsim_fullsize_scale{args.scale:g}.json"
        (HERE / "results" / name).write_text(json.dumps(result, indent=2, default=str) + "\n")
    finally:
        if not args.keep:
            for p in (csv_path, out):
                p.unlink(missing_ok=True)
            try:
                work.rmdir()
            except OSError:
                pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
