"""highD recordings (``XX_tracks.csv``, ``XX_tracksMeta.csv``, ``XX_recordingMeta.csv``) for
``traffic.tracks`` (module docstring there): a folder, one file or the three files; driving
directions normalised to +x, lane markings and ``numFrames`` checked.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

# io: the readers' shared reading, writing and checks (not the standard library's io)
from . import tracks_io as io
from .tracks_io import TracksFileError


def highd_files(paths) -> tuple[Path, Path, Path]:
    """(tracks, tracksMeta, recordingMeta) of one highD recording given as its folder (holding one
    recording), any one of its three files, or the three files."""
    items = [Path(p) for p in ([paths] if isinstance(paths, (str, os.PathLike)) else list(paths))]
    if not items:
        raise ValueError("no highD file given")
    if len(items) == 1 and items[0].is_dir():
        found = sorted(items[0].glob("*_tracks.csv"))
        if len(found) != 1:
            names = ", ".join(p.name[: -len("_tracks.csv")] for p in found) or "none"
            raise ValueError(
                f"{str(items[0])!r} holds {len(found)} highD recordings (XX_tracks.csv: {names}); "
                "give the XX_tracks.csv of one (or its three files)"
            )
        items = found
    prefixes = set()
    for p in items:
        for suffix in ("_tracksMeta.csv", "_recordingMeta.csv", "_tracks.csv"):
            if p.name.endswith(suffix):
                prefixes.add((p.parent, p.name[: -len(suffix)]))
                break
        else:
            raise ValueError(
                f"{p.name!r} is not a highD file (accepted: XX_tracks.csv, XX_tracksMeta.csv, "
                "XX_recordingMeta.csv, or their folder)"
            )
    if len(prefixes) != 1:
        raise ValueError(
            f"the files given belong to {len(prefixes)} recordings "
            f"({', '.join(sorted(p for _, p in prefixes))}); give one recording"
        )
    folder, prefix = prefixes.pop()
    return folder / f"{prefix}_tracks.csv", folder / f"{prefix}_tracksMeta.csv", folder / f"{prefix}_recordingMeta.csv"


def _read_small(path: Path, required: Sequence[str]):
    """A small CSV (highD meta files) as a DataFrame with canonical column names."""
    import pandas as pd

    header = io.read_header(path)
    io.match_columns(path, header, required)
    table = pd.read_csv(path, dtype=str, keep_default_na=False, encoding="utf-8-sig")
    table.columns = [io.canonical_name(c) for c in table.columns]
    if not len(table):
        raise TracksFileError(f"{io.where(path, 2)}: the file has no data rows")
    return table


def _numbers(path: Path, table, column: str, kind: str = "float") -> np.ndarray:
    import pandas as pd

    text = table[column].astype(str).str.strip()
    values = pd.to_numeric(text, errors="coerce").to_numpy(dtype=float)
    bad = ~np.isfinite(values) | ((values != np.round(values)) if kind == "int" else False)
    i = io.first_index(bad)
    if i is not None:
        what = "a whole number" if kind == "int" else "a number"
        raise TracksFileError(f"{io.where(path, i + 2, column)}: {text.iloc[i]!r} is not {what}")
    return values


def lane_markings(text: str) -> np.ndarray:
    """highD ``upperLaneMarkings`` / ``lowerLaneMarkings``: y of each marking [m], ';'-separated.

    >>> lane_markings("8.51;12.59;16.43").tolist()
    [8.51, 12.59, 16.43]
    """
    parts = [p for p in str(text).replace(",", ";").split(";") if p.strip()]
    return np.array([float(p) for p in parts], dtype=float)


def _highd_meta(tracks_meta: Path, recording_meta: Path):
    rec = _read_small(recording_meta, io.HIGHD_RECORDING_REQUIRED)
    frame_rate = _numbers(recording_meta, rec, "framerate")[0]
    if not frame_rate > 0:
        raise TracksFileError(f"{io.where(recording_meta, 2, 'frameRate')}: frame rate {frame_rate:g} must be > 0 Hz")
    markings = {}
    for direction, column in ((1, "upperlanemarkings"), (2, "lowerlanemarkings")):
        if column in rec.columns and str(rec[column].iloc[0]).strip():
            try:
                markings[direction] = lane_markings(rec[column].iloc[0])
            except ValueError:
                raise TracksFileError(
                    f"{io.where(recording_meta, 2, column)}: {rec[column].iloc[0]!r} is not a "
                    "';'-separated list of y positions [m]"
                ) from None
    meta = _read_small(tracks_meta, io.HIGHD_META_REQUIRED)
    ids = _numbers(tracks_meta, meta, "id", "int").astype(np.int64)
    direction = _numbers(tracks_meta, meta, "drivingdirection", "int").astype(np.int64)
    io.check_codes(
        tracks_meta,
        direction,
        (1, 2),
        np.arange(2, len(direction) + 2),
        "drivingDirection",
        "1 (-x, upper carriageway) or 2 (+x, lower carriageway)",
    )
    sorted_ids = np.sort(ids)
    k = io.first_index(np.diff(sorted_ids) == 0)
    if k is not None:
        raise TracksFileError(f"{io.where(tracks_meta, None, 'id')}: vehicle {int(sorted_ids[k])} has two rows")
    num_frames = (
        _numbers(tracks_meta, meta, "numframes", "int").astype(np.int64) if "numframes" in meta.columns else None
    )
    vclass = meta["class"].astype(str).str.strip().to_numpy() if "class" in meta.columns else np.full(len(ids), "")
    location = str(rec["locationid"].iloc[0]).strip() if "locationid" in rec.columns else ""
    return frame_rate, markings, ids, direction, num_frames, vclass, location


def import_highd(paths, out, *, partial: str = "error", progress: bool = True) -> dict[str, Any]:
    """A highD recording to a Trajectory Parquet file (module docstring)."""
    import pyarrow.compute as pc

    start = time.perf_counter()
    io.check_partial(partial)
    tracks, tracks_meta, recording_meta = highd_files(paths)
    frame_rate, markings, meta_ids, meta_dir, num_frames, meta_class, location = _highd_meta(
        tracks_meta, recording_meta
    )
    header = io.read_header(tracks)
    columns = io.match_columns(tracks, header, io.HIGHD_REQUIRED)
    table = io.read_columns(tracks, columns, io.HIGHD_REQUIRED)
    if not table.num_rows:
        raise TracksFileError(f"{io.where(tracks, 2)}: the file has no data rows")
    table = table.take(pc.sort_indices(table, sort_keys=[("id", "ascending"), ("frame", "ascending")]))
    vid, frame, rows = io.column(table, "id"), io.column(table, "frame"), io.column(table, "row")
    starts, stops = io.run_bounds(vid)

    def label(k: int) -> str:
        return f"vehicle {int(vid[starts[k]])}"

    keep_rows = io.check_duplicates(tracks, starts, frame, (io.column(table, "x"), io.column(table, "y")), rows, label)
    duplicates = int((~keep_rows).sum())
    if duplicates:
        table, vid, frame, rows = io.keep_rows(keep_rows, table, vid, frame, rows)
        starts, stops = io.run_bounds(vid)
    counts = stops - starts
    ids = vid[starts]
    pos = {int(v): i for i, v in enumerate(meta_ids)}
    missing = [int(v) for v in ids if int(v) not in pos]
    if missing:
        first = int(rows[starts[np.flatnonzero(ids == missing[0])[0]]])
        raise TracksFileError(
            f"{io.where(tracks, first, 'id')}: vehicle {missing[0]} has no row in {tracks_meta.name} "
            f"({len(missing)} vehicle(s) missing there)"
        )
    m = np.array([pos[int(v)] for v in ids])
    expected = num_frames[m] if num_frames is not None else None
    keep, n_short = io.check_counts(tracks, counts, expected, int(rows.max()), label, "numFrames", partial)
    direction = meta_dir[m]
    w, h = io.column(table, "width"), io.column(table, "height")
    cy = io.column(table, "y") + h / 2.0
    # A vehicle must lie on its direction's carriageway: between the outer markings, 1 m slack.
    for d, name in ((1, "upperLaneMarkings"), (2, "lowerLaneMarkings")):
        if d not in markings or not len(markings[d]):
            continue
        lo, hi = float(markings[d].min()) - 1.0, float(markings[d].max()) + 1.0
        med = np.array([np.median(cy[a:b]) for a, b in zip(starts, stops)])
        k = io.first_index((direction == d) & ((med < lo) | (med > hi)))
        if k is not None:
            raise TracksFileError(
                f"{io.where(tracks, int(rows[starts[k]]), 'y')}: vehicle {int(ids[k])} "
                f"(drivingDirection {d}) drives at y {med[k]:.2f} m, outside its carriageway "
                f"{lo + 1:.2f}-{hi - 1:.2f} m ({name} of {recording_meta.name})"
            )
    if not keep.all():
        row_keep = np.repeat(keep, counts)
        table, w, h, cy = io.keep_rows(row_keep, table, w, h, cy)
        vid, frame = io.column(table, "id"), io.column(table, "frame")
        ids, direction, m, counts = ids[keep], direction[keep], m[keep], counts[keep]
        starts, stops = io.run_bounds(vid)
    if not len(vid):
        raise TracksFileError(f"{tracks.name}: no vehicle left (every vehicle misses rows; partial=keep keeps them)")
    sign = np.repeat(np.where(direction == 1, -1.0, 1.0), counts)
    # Centre of the box, turned by 180 degrees for the vehicles driving towards -x.
    x = sign * (io.column(table, "x") + w / 2.0)
    y = sign * cy
    vx, vy = sign * io.column(table, "xvelocity"), sign * io.column(table, "yvelocity")
    first = int(frame.min())
    out_frame = frame - first
    dt = 1.0 / frame_rate
    n = len(ids)
    length = np.add.reduceat(w, starts) / counts
    width = np.add.reduceat(h, starts) / counts
    header_doc = io.hv_header(
        int(out_frame.max()) + 1,
        n,
        dt,
        {
            "format": "highd",
            "files": [tracks.name, tracks_meta.name, recording_meta.name],
            "first_frame": first,
            "frame_rate": frame_rate,
            "location_id": location,
            "duplicates_dropped": duplicates,
            "partial": partial,
            "lane_markings": {("upper" if d == 1 else "lower"): v.tolist() for d, v in markings.items()},
        },
        vehicle_id=ids.astype(int).tolist(),
        length=np.round(length, 4).tolist(),
        width=np.round(width, 4).tolist(),
        direction=["-x" if d == 1 else "+x" for d in direction],
        vehicle_class=[str(meta_class[i]) for i in m],
    )
    lane = io.column(table, "laneid")
    io.write(
        Path(out),
        header_doc,
        lambda wr, bar: io.convert(wr, starts, stops, out_frame, x, y, lane, dt, False, vx, vy, bar),
        len(vid),
        progress,
        f"import {tracks.name}",
    )
    return {
        "out": str(out),
        "format": "highd",
        "vehicles": n,
        "frames": int(out_frame.max()) + 1,
        "rows": int(len(vid)),
        "dt": float(dt),
        "seconds": time.perf_counter() - start,
        "duplicates_dropped": duplicates,
        "total_frames_checked": num_frames is not None,
        "partial_vehicles": n_short,
    }


def list_highd(paths) -> dict[str, Any]:
    """What a highD folder holds: per recording the vehicles per driving direction, frames and
    duration (from the meta files only)."""
    items = [Path(p) for p in ([paths] if isinstance(paths, (str, os.PathLike)) else list(paths))]
    if len(items) == 1 and items[0].is_dir():
        recordings = [highd_files(p) for p in sorted(items[0].glob("*_tracks.csv"))]
        if not recordings:
            raise ValueError(f"{str(items[0])!r} holds no highD recording (XX_tracks.csv)")
    else:
        recordings = [highd_files(items)]
    out: dict[str, Any] = {"format": "highd", "recordings": {}}
    for tracks, tracks_meta, recording_meta in recordings:
        frame_rate, markings, ids, direction, num_frames, _, location = _highd_meta(tracks_meta, recording_meta)
        frames = int(num_frames.sum()) if num_frames is not None else None
        out["recordings"][tracks.name[: -len("_tracks.csv")]] = {
            "vehicles": int(len(ids)),
            "towards -x (1)": int((direction == 1).sum()),
            "towards +x (2)": int((direction == 2).sum()),
            "frame_rate": float(frame_rate),
            "rows": frames,
            "location_id": location,
            "lanes": {("upper" if d == 1 else "lower"): max(len(v) - 1, 0) for d, v in markings.items()},
        }
    return out
