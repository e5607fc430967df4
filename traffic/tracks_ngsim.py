"""NGSIM trajectory CSVs, the U.S. DOT portal's export as published (``traffic.tracks``, module
docstring there): vehicles keyed by (location, recording period, ``Vehicle_ID``), the period from
the frame clock, ``Direction`` honoured, ``Total_Frames`` checked, ``--list`` of what a file holds.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Sequence

import numpy as np

# io: the readers' shared reading, writing and checks (not the standard library's io)
from . import tracks_io as io
from .tracks_io import TracksFileError


def recording_periods(
    location: np.ndarray, global_time: np.ndarray, frame: np.ndarray, tolerance: int = io.PERIOD_TOLERANCE
) -> np.ndarray:
    """The recording period (1, 2, ... in time order, per location) of every NGSIM row.

    Within one period the frame clock is ``Global_Time = t0 + 100 Frame_ID`` [ms] (10 Hz), so
    ``offset = Global_Time - 100 Frame_ID`` is one constant per period and differs between
    periods; offsets of one location closer than ``tolerance`` ms form one period.

    >>> recording_periods(np.array([0, 0, 0, 1]), np.array([1000, 1100, 900_100, 500]),
    ...                   np.array([10, 11, 1, 5])).tolist()
    [1, 1, 2, 1]
    """
    offset = np.asarray(global_time, dtype=np.int64) - 100 * np.asarray(frame, dtype=np.int64)
    location = np.asarray(location)
    period = np.zeros(len(offset), dtype=np.int64)
    for loc in np.unique(location):
        rows = np.flatnonzero(location == loc)
        values, inverse = np.unique(offset[rows], return_inverse=True)
        # A new period wherever two neighbouring distinct offsets are more than ``tolerance`` apart.
        number = np.concatenate(([1], 1 + np.cumsum(np.diff(values) > tolerance)))
        period[rows] = number[inverse]
    return period


def _local_time(ms: float, location: str) -> str:
    t = datetime.fromtimestamp(ms / 1000.0, tz=timezone.utc)
    zone = io.NGSIM_TIME_ZONES.get(location)
    if zone:
        try:
            from zoneinfo import ZoneInfo

            return t.astimezone(ZoneInfo(zone)).strftime("%Y-%m-%d %H:%M:%S %Z")
        except Exception:  # no time-zone database: UTC
            pass
    return t.strftime("%Y-%m-%d %H:%M:%S UTC")


# -- NGSIM -----------------------------------------------------------------------------------------
@dataclass
class _Ngsim:
    """An NGSIM file read, keyed and sorted (see :func:`_read_ngsim`)."""

    table: Any  # pyarrow Table, sorted by (location, period, vehicle, frame)
    locations: list[str]  # location names (lower case; "" without a Location column)
    loc: np.ndarray  # per row: index into ``locations``
    period: np.ndarray  # per row: period number
    columns: dict[str, str]  # canonical -> file spelling
    rows: int  # data rows of the file


def _read_ngsim(path: Path, wanted: dict[str, str]) -> _Ngsim:
    import pyarrow as pa
    import pyarrow.compute as pc

    header = io.read_header(path)
    columns = io.match_columns(
        path, header, [k for k in wanted if k in io.NGSIM_REQUIRED], [k for k in wanted if k not in io.NGSIM_REQUIRED]
    )
    kinds = {k: wanted[k] for k in columns}
    table = io.read_columns(path, columns, kinds, nullable=[k for k in columns if k in io.NGSIM_OPTIONAL])
    n = table.num_rows
    if not n:
        raise TracksFileError(f"{io.where(path, 2)}: the file has no data rows")
    if "location" in columns:
        raw = pc.utf8_lower(pc.utf8_trim_whitespace(pc.fill_null(table.column("location"), "")))
        encoded = pc.dictionary_encode(raw).combine_chunks()
        names = [str(s) for s in encoded.dictionary.to_pylist()]
        order = np.argsort(names)
        rank = np.empty(len(names), dtype=np.int64)
        rank[order] = np.arange(len(names))
        loc = rank[encoded.indices.to_numpy(zero_copy_only=False)]
        locations = [names[i] for i in order]
    else:
        loc, locations = np.zeros(n, dtype=np.int64), [""]
    frame = io.column(table, "frame_id")
    if "global_time" in columns and table.column("global_time").null_count < n:
        gt = io.column(table, "global_time", fill=0)
        period = recording_periods(loc, gt, frame)
    else:
        period = np.ones(n, dtype=np.int64)
    table = table.append_column("_loc", pa.array(loc)).append_column("_period", pa.array(period))
    order = pc.sort_indices(
        table,
        sort_keys=[
            ("_loc", "ascending"),
            ("_period", "ascending"),
            ("vehicle_id", "ascending"),
            ("frame_id", "ascending"),
        ],
    )
    table = table.take(order)
    return _Ngsim(
        table=table,
        locations=locations,
        loc=io.column(table, "_loc"),
        period=io.column(table, "_period"),
        columns=columns,
        rows=n,
    )


def _select(path: Path, data: _Ngsim, location: Sequence[str] | None, period: Sequence[int] | None) -> np.ndarray:
    """Row mask of the ``--location`` / ``--period`` choices (unknown values: a TracksFileError
    listing what the file holds)."""
    mask = np.ones(len(data.loc), dtype=bool)
    if location:
        wanted = []
        for name in location:
            key = io.canonical_name(name)
            if key not in data.locations:
                held = ", ".join(x or "(no Location column)" for x in data.locations)
                raise TracksFileError(
                    f"{io.where(path, None, data.columns.get('location', 'Location'))}: location "
                    f"{name!r} is not in the file (it holds: {held})"
                )
            wanted.append(data.locations.index(key))
        mask &= np.isin(data.loc, wanted)
    if period:
        held = sorted(set(data.period[mask].tolist()))
        for p in period:
            if int(p) not in held:
                raise TracksFileError(
                    f"{io.where(path)}: period {p} is not in the "
                    f"{'selected locations' if location else 'file'} (periods: "
                    f"{', '.join(map(str, held))}; see import-tracks --list)"
                )
        mask &= np.isin(data.period, [int(p) for p in period])
    if not mask.any():
        raise TracksFileError(f"{io.where(path)}: no rows left after the location / period choice")
    return mask


def _vehicle_label(data: _Ngsim, vid: np.ndarray, first: np.ndarray):
    def label(k: int) -> str:
        i = int(first[k])
        where = ", ".join(x for x in (data.locations[data.loc[i]], f"period {int(data.period[i])}") if x)
        return f"vehicle {int(vid[i])} ({where})"

    return label


def import_ngsim(
    path,
    out,
    *,
    location: Sequence[str] | None = None,
    period: Sequence[int] | None = None,
    partial: str = "error",
    progress: bool = True,
) -> dict[str, Any]:
    """An NGSIM CSV to a Trajectory Parquet file (module docstring); ``location`` / ``period``
    keep only those (names without regard to case; period numbers as :func:`list_tracks` gives)."""
    import pyarrow as pa

    start = time.perf_counter()
    path, out = Path(path), Path(out)
    io.check_partial(partial)
    data = _read_ngsim(path, {**io.NGSIM_REQUIRED, **io.NGSIM_OPTIONAL})
    mask = _select(path, data, location, period)
    table = data.table.filter(pa.array(mask)) if not mask.all() else data.table
    loc, per = data.loc[mask], data.period[mask]
    vid, frame, rows = io.column(table, "vehicle_id"), io.column(table, "frame_id"), io.column(table, "row")
    local_x, local_y = io.column(table, "local_x") * io.FEET, io.column(table, "local_y") * io.FEET
    starts, stops = io.run_bounds(loc, per, vid)
    label = _vehicle_label(data, vid, starts)
    hint = (
        ""
        if "global_time" in data.columns
        else " (no Global_Time column: a Vehicle_ID reused in another recording period cannot be told apart)"
    )
    keep_rows = io.check_duplicates(path, starts, frame, (local_x, local_y), rows, label, hint)
    duplicates = int((~keep_rows).sum())
    if duplicates:
        table, loc, per, vid, frame, rows, local_x, local_y = io.keep_rows(
            keep_rows, table, loc, per, vid, frame, rows, local_x, local_y
        )
        starts, stops = io.run_bounds(loc, per, vid)
        label = _vehicle_label(data, vid, starts)
    counts = stops - starts
    total = None
    if "total_frames" in data.columns and table.column("total_frames").null_count == 0:
        total = io.per_vehicle(
            path, io.column(table, "total_frames"), starts, counts, rows, label, data.columns["total_frames"]
        )
    keep, n_short = io.check_counts(
        path, counts, total, data.rows + 1, label, data.columns.get("total_frames", "Total_Frames"), partial
    )
    direction = (
        io.column(table, "direction", fill=0) if "direction" in data.columns else np.zeros(len(vid), dtype=np.int64)
    )
    io.check_codes(
        path,
        direction,
        io.NGSIM_DIRECTIONS,
        rows,
        data.columns.get("direction", "Direction"),
        "a direction (accepted: 1 east, 2 north, 3 west, 4 south, or blank)",
    )
    dir_v = io.per_vehicle(path, direction, starts, counts, rows, label, data.columns.get("direction", "Direction"))
    if not keep.all():
        row_keep = np.repeat(keep, counts)
        table, loc, per, vid, frame, rows, local_x, local_y, direction = io.keep_rows(
            row_keep, table, loc, per, vid, frame, rows, local_x, local_y, direction
        )
        starts, stops = io.run_bounds(loc, per, vid)
        counts, dir_v = counts[keep], dir_v[keep]
    if not len(vid):
        raise TracksFileError(f"{io.where(path)}: no vehicle left (every vehicle misses rows; partial=keep keeps them)")
    n = len(starts)
    sizes = {}
    for c in ("v_length", "v_width"):
        # per-vehicle mean: the export repeats one size per row, occasionally with rounding noise
        sizes[c] = np.add.reduceat(io.column(table, c), starts) / counts * io.FEET
    lane = io.column(table, "lane_id")
    # Direction of travel along Local_Y per (location, period, Direction) group: the sign of the
    # vehicles' median net displacement; a group driving towards -Local_Y is turned by 180 degrees.
    first_y, last_y = local_y[starts], local_y[stops - 1]
    sign_v = np.ones(n)
    group_key = np.stack([loc[starts], per[starts], dir_v], axis=1)
    for g in np.unique(group_key, axis=0):
        members = np.all(group_key == g, axis=1)
        sign_v[members] = -1.0 if np.median(last_y[members] - first_y[members]) < 0 else 1.0
    sign = np.repeat(sign_v, counts)
    length_row = np.repeat(sizes["v_length"], counts)
    x = sign * local_y - length_row / 2.0  # Local_Y is the front bumper: the centre lies half a length behind
    y = sign * local_x
    # Frames unique over the file: each (location, period) block gets its own range.
    block_starts, block_stops = io.run_bounds(loc, per)
    out_frame = np.empty(len(frame), dtype=np.int64)
    blocks, base = [], 0
    for a, b in zip(block_starts, block_stops):
        lo, hi = int(frame[a:b].min()), int(frame[a:b].max())
        out_frame[a:b] = frame[a:b] - lo + base
        gt = (
            io.column(table.slice(int(a), int(b - a)), "global_time", fill=0) if "global_time" in data.columns else None
        )
        blocks.append(
            {
                "location": data.locations[loc[a]],
                "period": int(per[a]),
                "first_frame": base,
                "last_frame": base + hi - lo,
                "frame_id_first": lo,
                "frame_id_last": hi,
                "start": _local_time(float(gt.min()), data.locations[loc[a]])
                if gt is not None and gt.max() > 0
                else None,
            }
        )
        base += hi - lo + 1 + io.BLOCK_GAP
    dt = 1.0 / io.NGSIM_FRAME_RATE
    n_frames = int(out_frame.max()) + 1
    first_row = starts
    vehicle_class = (
        io.column(table, "v_class", fill=0)[first_row].astype(str).tolist() if "v_class" in data.columns else [""] * n
    )
    dir_names = [("+x" if d == 0 else io.NGSIM_DIRECTIONS[int(d)]) for d in dir_v]
    header = io.hv_header(
        n_frames,
        n,
        dt,
        {
            "format": "ngsim",
            "files": [path.name],
            "frame_rate": io.NGSIM_FRAME_RATE,
            "columns": data.columns,
            "rows": data.rows,
            "duplicates_dropped": duplicates,
            "partial": partial,
        },
        blocks=blocks,
        vehicle_id=vid[starts].astype(int).tolist(),
        location=[data.locations[i] for i in loc[starts]],
        period=per[starts].astype(int).tolist(),
        length=np.round(sizes["v_length"], 4).tolist(),
        width=np.round(sizes["v_width"], 4).tolist(),
        direction=dir_names,
        vehicle_class=vehicle_class,
    )
    io.write(
        out,
        header,
        lambda w, bar: io.convert(w, starts, stops, out_frame, x, y, lane, dt, True, bar=bar),
        len(vid),
        progress,
        f"import {path.name}",
    )
    summary = _summarise(np.array([data.locations[i] for i in loc[starts]]), per[starts], counts)
    return {
        "out": str(out),
        "format": "ngsim",
        "vehicles": n,
        "frames": n_frames,
        "rows": int(len(vid)),
        "dt": dt,
        "seconds": time.perf_counter() - start,
        "duplicates_dropped": duplicates,
        "partial_vehicles": n_short,
        "total_frames_checked": total is not None,
        "locations": summary,
        "blocks": blocks,
    }


def _summarise(locations: np.ndarray, periods: np.ndarray, counts: np.ndarray) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name in sorted(set(locations.tolist())):
        m = locations == name
        out[name] = {
            "vehicles": int(m.sum()),
            "rows": int(counts[m].sum()),
            "periods": sorted(set(periods[m].astype(int).tolist())),
        }
    return out


def list_ngsim(path) -> dict[str, Any]:
    """What an NGSIM file holds: per location and period the vehicles, rows and time span (first
    and last ``Global_Time`` as local clock time, and the duration), without converting it."""
    path = Path(path)
    wanted = {
        k: v
        for k, v in {**io.NGSIM_REQUIRED, **io.NGSIM_OPTIONAL}.items()
        if k in ("vehicle_id", "frame_id", "global_time", "location", "total_frames")
    }
    header = io.read_header(path)
    io.match_columns(path, header, io.NGSIM_REQUIRED)  # the same columns an import needs
    data = _read_ngsim(path, wanted)
    vid = io.column(data.table, "vehicle_id")
    has_time = "global_time" in data.columns
    gt = io.column(data.table, "global_time", fill=0) if has_time else None
    frame = io.column(data.table, "frame_id")
    out: dict[str, Any] = {"file": path.name, "format": "ngsim", "rows": data.rows, "locations": {}}
    for a, b in zip(*io.run_bounds(data.loc, data.period)):
        name = data.locations[data.loc[a]]
        p = int(data.period[a])
        entry = out["locations"].setdefault(name, {"periods": {}})
        info = {
            "vehicles": int(len(io.run_starts(vid[a:b]))),
            "rows": int(b - a),
            "frames": int(frame[a:b].max() - frame[a:b].min() + 1),
        }
        if has_time and gt[a:b].max() > 0:
            t0, t1 = float(gt[a:b].min()), float(gt[a:b].max())
            info.update(start=_local_time(t0, name), end=_local_time(t1, name), seconds=(t1 - t0) / 1000.0)
        entry["periods"][p] = info
    for entry in out["locations"].values():
        entry["vehicles"] = sum(p["vehicles"] for p in entry["periods"].values())
        entry["rows"] = sum(p["rows"] for p in entry["periods"].values())
    return out
