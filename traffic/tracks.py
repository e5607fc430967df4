"""Recorded vehicle tracks (NGSIM exports as published, highD recordings) to a ``traffic.Trajectory``
Parquet file.

Two formats, the two most used in highway research:

- ``ngsim``: an NGSIM trajectories CSV, in particular the official export of the U.S. DOT data
  portal (one file, ~11.8 million rows, 25 columns, every location). Column names are matched
  without regard to case, surrounding blanks, quotes or a byte-order mark (the portal spells
  ``v_length``, older files ``v_Length``, the portal's API ``vehicle_id``). Rows may come in any
  order: the file is read with pyarrow's multi-threaded CSV reader and sorted by pyarrow.
  Vehicles are keyed by (``Location``, recording period, ``Vehicle_ID``): the portal reuses ids in
  every 15-minute period and restarts ``Frame_ID`` in each, while within one period
  ``Global_Time - 100 Frame_ID`` [ms] is constant, so the period of a row is the class of that
  offset (offsets within ``PERIOD_TOLERANCE`` ms are one period; periods are numbered 1, 2, ...
  in time order per location). ``Direction`` (1 east, 2 north, 3 west, 4 south; blank on the
  freeways) separates the travel directions of the arterials: a leader is only ever a vehicle of
  the same location, period, direction and lane. ``Total_Frames`` gives how many rows each
  vehicle has: a vehicle with fewer rows is reported (``partial="error"``, one line naming the
  file, the last row and the vehicle), or dropped / kept on request. Feet and 10 Hz; ``Local_Y``
  (the front bumper, along the road) becomes x, ``Local_X`` becomes y. A direction whose vehicles
  drive towards -``Local_Y`` is turned by 180 degrees so that every vehicle drives towards +x.
  The raw speeds are noisy (Thiemann, Treiber and Kesting 2008): positions are smoothed per
  vehicle by a Gaussian kernel of ``NGSIM_SMOOTHING`` s and the velocities are their central
  differences; ``v_Vel`` is not used. Exact duplicate rows (the portal's export holds some) are
  dropped and counted; two different rows for one vehicle and frame are an error.
- ``highd``: a highD-style recording: ``XX_tracks.csv`` (``frame, id, x, y, width, height,
  xVelocity, yVelocity, laneId``; ``x, y`` the upper-left corner of the bounding box, ``width``
  its extent along x, the vehicle's length), ``XX_tracksMeta.csv`` (``id, drivingDirection``,
  ``numFrames`` when present) and ``XX_recordingMeta.csv`` (``frameRate``, and
  ``upperLaneMarkings`` / ``lowerLaneMarkings`` when present), given as the recording's folder,
  any of its three files, or the three files. ``drivingDirection`` 1 drives towards -x on the
  upper carriageway, 2 towards +x on the lower one; a vehicle whose centre lies outside its
  carriageway's lane markings is an error. Direction 1 is turned by 180 degrees about the origin
  (x -> -x, y -> -y and the velocities alike), which keeps left left and right right; the file's
  velocities are used (highD's are already smoothed). ``numFrames`` is checked like NGSIM's
  ``Total_Frames``.

Positions are written as the vehicle's centre (the simulator's convention), so the bumper-to-bumper
gap to a leader is ``x_leader - x - (length_leader + length) / 2``. Frames are made unique over
the whole file: each (location, period) block of an NGSIM file gets its own frame range
(``meta["blocks"]`` says which), so vehicles of different periods never share a frame. Vehicle
lengths, widths, the files' ids, classes, directions, locations and periods go into
``Trajectory.meta`` (lists indexed by vehicle).

A malformed input raises :class:`TracksFileError` (a ``ValueError``) naming the file, the row
(1 = the header line) and the column or vehicle, with the accepted values where there are any;
the output is written to a temporary file that replaces ``out`` only when the whole input has been
converted, so nothing is half-written.

>>> import_tracks("trajectories.csv", "ngsim", "tracks.parquet", location="i-80")  # doctest: +SKIP
{'vehicles': 5678, 'frames': 31000, 'rows': 4400000, 'dt': 0.1, ...}
>>> list_tracks("trajectories.csv")["locations"]["i-80"]["periods"][1]["vehicles"]  # doctest: +SKIP
2052
"""
from __future__ import annotations

import csv
import json
import os
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from .atomic import AtomicTarget

FORMATS = ("highd", "ngsim")
PARTIAL = ("error", "drop", "keep")
FEET = 0.3048  # [m] per foot
NGSIM_FRAME_RATE = 10.0  # [Hz]
NGSIM_SMOOTHING = 0.5  # [s] standard deviation of the Gaussian position smoothing
PERIOD_TOLERANCE = 1000  # [ms] Global_Time - 100 Frame_ID offsets closer than this are one period
BLOCK_GAP = 100  # frames left empty between two (location, period) blocks of the output
ROW_GROUP = 500_000  # rows written at a time
CHUNK_ROWS = ROW_GROUP  # kept for callers of the streaming importer

#: NGSIM ``Direction`` codes; 0: the column is blank (the freeways), one direction as recorded
NGSIM_DIRECTIONS = {0: "as recorded", 1: "eastbound", 2: "northbound", 3: "westbound", 4: "southbound"}
#: time zones of the NGSIM sites, for listing a period's local clock time
NGSIM_TIME_ZONES = {"us-101": "America/Los_Angeles", "i-80": "America/Los_Angeles",
                    "lankershim": "America/Los_Angeles", "peachtree": "America/New_York"}

# canonical (lower-case) column -> arrow type name; required first
NGSIM_REQUIRED = {"vehicle_id": "int64", "frame_id": "int64", "local_x": "float64", "local_y": "float64",
                  "v_length": "float64", "v_width": "float64", "lane_id": "int64"}
NGSIM_OPTIONAL = {"total_frames": "int64", "global_time": "int64", "direction": "int64", "location": "string",
                  "v_class": "int64"}
HIGHD_REQUIRED = {"frame": "int64", "id": "int64", "x": "float64", "y": "float64", "width": "float64",
                  "height": "float64", "xvelocity": "float64", "yvelocity": "float64", "laneid": "int64"}
HIGHD_META_REQUIRED = ("id", "drivingdirection")
#: canonical name -> the spelling of the published files (for messages)
SPELLING = {"vehicle_id": "Vehicle_ID", "frame_id": "Frame_ID", "total_frames": "Total_Frames",
            "global_time": "Global_Time", "local_x": "Local_X", "local_y": "Local_Y", "v_length": "v_length",
            "v_width": "v_Width", "v_class": "v_Class", "lane_id": "Lane_ID", "direction": "Direction",
            "location": "Location", "xvelocity": "xVelocity", "yvelocity": "yVelocity", "laneid": "laneId",
            "drivingdirection": "drivingDirection", "framerate": "frameRate", "numframes": "numFrames",
            "upperlanemarkings": "upperLaneMarkings", "lowerlanemarkings": "lowerLaneMarkings"}
HIGHD_RECORDING_REQUIRED = ("framerate",)

#: columns of the long table, as ``Trajectory.to_frame`` writes them
OUTPUT_COLUMNS = ("frame", "time", "vehicle", "x", "y", "vx", "vy", "heading", "lane", "crashed",
                  "kind", "is_mission")


class TracksFileError(ValueError):
    """A malformed tracks file: the message names the file, the row and the column or vehicle."""


def _where(path: Path, row: int | None = None, column: str | None = None) -> str:
    parts = [str(Path(path).name)]
    if row is not None:
        parts.append(f"row {row}")
    if column is not None:
        parts.append(f"column {column!r}")
    return ", ".join(parts)


# -- reading CSV columns with pyarrow --------------------------------------------------------------
def canonical_name(name: str) -> str:
    """A column name as compared: blanks, quotes and a byte-order mark stripped, lower case, inner
    blanks as underscores (``Vehicle ID`` is ``vehicle_id``).

    >>> canonical_name('\\ufeff"v_Length" '), canonical_name("Vehicle ID")
    ('v_length', 'vehicle_id')
    """
    return "_".join(str(name).replace("\ufeff", "").strip().strip('"').strip().lower().split())


def read_header(path: Path) -> list[str]:
    """The header line of a CSV file as its names (a missing or empty file is a TracksFileError)."""
    path = Path(path)
    if not path.is_file():
        raise TracksFileError(f"{path.name}: no such file (looked for {str(path)!r})")
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            first = f.readline()
    except UnicodeDecodeError:
        raise TracksFileError(f"{_where(path, 1)}: not a text CSV file") from None
    if not first.strip():
        raise TracksFileError(f"{_where(path, 1)}: the file is empty (no header line)")
    return next(csv.reader([first]))


def match_columns(path: Path, header: Sequence[str], required: Iterable[str], optional: Iterable[str] = ()
                  ) -> dict[str, str]:
    """canonical name -> the name as the file spells it, for the ``required`` and the ``optional``
    columns present (names compared by :func:`canonical_name`). A missing required column, or a
    name the file has twice, is a TracksFileError naming what the header holds."""
    seen: dict[str, str] = {}
    for name in header:
        key = canonical_name(name)
        if key in seen:
            raise TracksFileError(f"{_where(path, 1, name)}: the header names this column twice "
                                  f"({seen[key]!r} and {name!r}, compared without regard to case)")
        seen[key] = name
    out = {}
    for key in required:
        if key not in seen:
            shown = ", ".join(header[:12]) + (" ..." if len(header) > 12 else "")
            raise TracksFileError(f"{_where(path, 1, SPELLING.get(key, key))}: missing column (compared without regard to "
                                  f"case; the header has {shown})")
        out[key] = seen[key]
    for key in optional:
        if key in seen:
            out[key] = seen[key]
    return out


def _arrow_type(kind: str):
    import pyarrow as pa

    return {"int64": pa.int64(), "float64": pa.float64(), "string": pa.string()}[kind]


def _locate_parse_error(path: Path) -> tuple[int | None, str]:
    """Row number and text of the first line pyarrow cannot split into the header's fields (read
    again single-threaded: only then does pyarrow know row numbers)."""
    import pyarrow.csv as pcsv

    found: list[tuple[int | None, str, int, int]] = []

    def handler(row):
        found.append((row.number, row.text, row.expected_columns, row.actual_columns))
        return "error"

    try:
        pcsv.read_csv(path, read_options=pcsv.ReadOptions(use_threads=False),
                      parse_options=pcsv.ParseOptions(invalid_row_handler=handler),
                      convert_options=pcsv.ConvertOptions(include_columns=[read_header(path)[0]],
                                                          column_types={read_header(path)[0]: _arrow_type("string")}))
    except Exception:  # the handler stops the read at the first bad row
        pass
    if not found:
        return None, ""
    number, text, expected, actual = found[0]
    return number, f"has {actual} fields where the header has {expected} ({text[:60]!r})"


def _locate_bad_value(path: Path, name: str, kind: str) -> tuple[int, str] | None:
    """(row, value) of the first entry of column ``name`` that is not a ``kind`` number (or is empty)."""
    import pandas as pd
    import pyarrow.csv as pcsv

    reader = pcsv.open_csv(path, convert_options=pcsv.ConvertOptions(
        include_columns=[name], column_types={name: _arrow_type("string")}, strings_can_be_null=False))
    row = 2
    for batch in reader:
        text = pd.Series(batch.column(0).to_numpy(zero_copy_only=False)).astype(str).str.strip()
        values = pd.to_numeric(text, errors="coerce").to_numpy(dtype=float)
        bad = ~np.isfinite(values)
        if kind == "int64":
            bad |= np.isfinite(values) & (values != np.round(values))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            return row + i, text.iloc[i]
        row += batch.num_rows
    return None


def read_columns(path: Path, columns: dict[str, str], kinds: dict[str, str], nullable: Iterable[str] = ()):
    """Columns of a CSV file as a pyarrow Table (multi-threaded read).

    ``columns``: canonical -> file name; ``kinds``: canonical -> "int64" | "float64" | "string".
    The Table's columns carry the canonical names, plus ``row``: the file's line number of each row
    (1 = the header). An unreadable line, a value that is not a number of its kind, or an empty
    value in a column not in ``nullable``, is a TracksFileError naming file, row and column."""
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.csv as pcsv

    nullable = set(nullable)
    types = {columns[k]: _arrow_type(kinds[k]) for k in columns}
    try:
        table = pcsv.read_csv(path, read_options=pcsv.ReadOptions(block_size=1 << 24),
                              convert_options=pcsv.ConvertOptions(
                                  include_columns=list(types), column_types=types, null_values=["", " "],
                                  strings_can_be_null=True, quoted_strings_can_be_null=True))
    except pa.ArrowInvalid as exc:
        message = str(exc)
        if "conversion error" in message or "In CSV column" in message:
            for key, name in columns.items():
                if kinds[key] == "string":
                    continue
                hit = _locate_bad_value(path, name, kinds[key])
                if hit and hit[1] != "" and hit[1].lower() != "nan":
                    what = "a whole number" if kinds[key] == "int64" else "a number"
                    raise TracksFileError(f"{_where(path, hit[0], name)}: {hit[1]!r} is not {what}") from None
        row, why = _locate_parse_error(path)
        if row is not None:
            raise TracksFileError(f"{_where(path, row)}: {why} (a file cut short or a broken line?)") from None
        raise TracksFileError(f"{_where(path)}: cannot read the CSV ({message.splitlines()[0]})") from None
    out = {}
    for key, name in columns.items():
        col = table.column(name)
        if key not in nullable and col.null_count:
            i = int(np.flatnonzero(pc.is_null(col).to_numpy(zero_copy_only=False))[0])
            raise TracksFileError(f"{_where(path, i + 2, name)}: empty value (a number is required)")
        out[key] = col
    n = table.num_rows
    out["row"] = pa.array(np.arange(2, n + 2, dtype=np.int64))
    return pa.table(out)


def _column(table, name: str, fill=None) -> np.ndarray:
    """A Table column as numpy (nulls replaced by ``fill`` where given)."""
    col = table.column(name)
    if fill is not None and col.null_count:
        import pyarrow.compute as pc

        col = pc.fill_null(col, fill)
    return col.to_numpy(zero_copy_only=False)


# -- vehicles of a sorted table --------------------------------------------------------------------
def run_starts(*keys: np.ndarray) -> np.ndarray:
    """Indices where any of the (equally long, sorted together) ``keys`` changes: run starts.

    >>> run_starts(np.array([1, 1, 2, 2, 2]), np.array([0, 0, 0, 1, 1])).tolist()
    [0, 2, 3]
    """
    n = len(keys[0])
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    change = np.zeros(n, dtype=bool)
    change[0] = True
    for k in keys:
        change[1:] |= k[1:] != k[:-1]
    return np.flatnonzero(change)


def recording_periods(location: np.ndarray, global_time: np.ndarray, frame: np.ndarray,
                      tolerance: int = PERIOD_TOLERANCE) -> np.ndarray:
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
    zone = NGSIM_TIME_ZONES.get(location)
    if zone:
        try:
            from zoneinfo import ZoneInfo

            return t.astimezone(ZoneInfo(zone)).strftime("%Y-%m-%d %H:%M:%S %Z")
        except Exception:  # no time-zone database: UTC
            pass
    return t.strftime("%Y-%m-%d %H:%M:%S UTC")


# -- writing ---------------------------------------------------------------------------------------
class _Writer:
    """The long table of ``Trajectory.to_frame`` written row group by row group to a temporary
    file next to ``out``; ``close`` moves it into place (the header goes in the schema)."""

    def __init__(self, out: Path, header: dict[str, Any]):
        import pyarrow as pa
        import pyarrow.parquet as pq

        self.target = AtomicTarget(out)
        self.schema = pa.schema([("frame", pa.int64()), ("time", pa.float64()), ("vehicle", pa.int64()),
                                 *[(c, pa.float64()) for c in ("x", "y", "vx", "vy", "heading")],
                                 ("lane", pa.int64()), ("crashed", pa.bool_()), ("kind", pa.string()),
                                 ("is_mission", pa.bool_())],
                                metadata={b"socialdrive.trajectory": json.dumps(header, default=str).encode()})
        self.writer = pq.ParquetWriter(self.target.tmp, self.schema)

    def add(self, columns: dict[str, np.ndarray]) -> None:
        import pyarrow as pa

        n = len(columns["frame"])
        if not n:
            return
        arrays = [pa.array(np.full(n, "HV", dtype=object), type=pa.string()) if c == "kind"
                  else pa.array(columns[c], type=self.schema.field(c).type) for c in OUTPUT_COLUMNS]
        self.writer.write_table(pa.Table.from_arrays(arrays, schema=self.schema))

    def close(self) -> Path:
        self.writer.close()
        return self.target.commit()

    def abort(self) -> None:
        try:
            self.writer.close()
        finally:
            self.target.discard()


def _progress_bar(total: int, enabled: bool, desc: str):
    from tqdm.auto import tqdm

    return tqdm(total=total, unit="row", unit_scale=True, desc=desc, disable=not enabled, leave=False)


def smooth_positions(values: np.ndarray, dt: float, sigma: float = NGSIM_SMOOTHING) -> np.ndarray:
    """Gaussian kernel smoothing of one vehicle's positions, standard deviation ``sigma`` seconds.

    The series is continued past its ends by point reflection (``2 x_0 - x_k``), so a vehicle at
    constant speed keeps its positions and speed up to the ends (plain padding would pull them
    towards the end value and bias the speeds there).

    >>> smooth_positions(np.arange(5.0) * 2.0, dt=0.1).round(6).tolist()
    [0.0, 2.0, 4.0, 6.0, 8.0]
    """
    from scipy.ndimage import gaussian_filter1d

    values = np.asarray(values, dtype=float)
    if len(values) < 2 or sigma <= 0:
        return values
    width = sigma / dt
    pad = int(4 * width + 0.5)  # gaussian_filter1d's default truncation: 4 standard deviations
    padded = np.pad(values, pad, mode="reflect", reflect_type="odd")
    return gaussian_filter1d(padded, width, mode="nearest")[pad:pad + len(values)]


def _derivative(values: np.ndarray, frames: np.ndarray, dt: float) -> np.ndarray:
    if len(values) < 2:
        return np.zeros(len(values))
    return np.gradient(values, frames * dt)


def _convert(writer: _Writer, starts: np.ndarray, stops: np.ndarray, frame: np.ndarray, x: np.ndarray,
             y: np.ndarray, lane: np.ndarray, dt: float, smooth: bool, vx=None, vy=None, bar=None) -> None:
    """Write vehicles ``k`` = rows ``starts[k]:stops[k]`` (already in output coordinates: centre x,
    y [m], frames unique over the file). ``smooth``: Gaussian-smoothed positions and their central
    differences as velocities (NGSIM); else the given ``vx, vy`` (highD)."""
    n = int(stops[-1]) if len(stops) else 0
    buffer: list[dict[str, np.ndarray]] = []
    held = 0
    for k, (a, b) in enumerate(zip(starts, stops)):
        f = frame[a:b]
        if smooth:
            px, py = smooth_positions(x[a:b], dt), smooth_positions(y[a:b], dt)
            ux, uy = _derivative(px, f, dt), _derivative(py, f, dt)
        else:
            px, py, ux, uy = x[a:b], y[a:b], vx[a:b], vy[a:b]
        m = b - a
        buffer.append({"frame": f, "time": f * dt, "vehicle": np.full(m, k, dtype=np.int64), "x": px, "y": py,
                       "vx": ux, "vy": uy, "heading": np.arctan2(uy, ux), "lane": lane[a:b],
                       "crashed": np.zeros(m, dtype=bool), "is_mission": np.zeros(m, dtype=bool)})
        held += m
        if held >= ROW_GROUP or b == n:
            writer.add({c: np.concatenate([part[c] for part in buffer]) for c in buffer[0]})
            if bar is not None:
                bar.update(held)
            buffer, held = [], 0


def _write(out: Path, header: dict[str, Any], convert, rows: int, progress: bool, desc: str) -> None:
    writer = _Writer(Path(out), header)
    bar = _progress_bar(rows, progress, desc)
    try:
        convert(writer, bar)
        writer.close()
    except BaseException:
        writer.abort()
        raise
    finally:
        bar.close()


# -- checks shared by both formats -----------------------------------------------------------------
def _check_duplicates(path: Path, starts: np.ndarray, frame: np.ndarray, values: Sequence[np.ndarray],
                      rows: np.ndarray, label, hint: str = "") -> np.ndarray:
    """Keep-mask of sorted rows: exact repeats of a (vehicle, frame) row are dropped; two rows of one
    vehicle and frame that differ are a TracksFileError naming both rows."""
    n = len(frame)
    vehicle_start = np.zeros(n, dtype=bool)
    vehicle_start[starts] = True
    repeat = np.zeros(n, dtype=bool)
    repeat[1:] = (frame[1:] == frame[:-1]) & ~vehicle_start[1:]
    if not repeat.any():
        return np.ones(n, dtype=bool)
    idx = np.flatnonzero(repeat)
    same = np.ones(len(idx), dtype=bool)
    for v in values:
        same &= np.isclose(v[idx], v[idx - 1], rtol=0, atol=1e-9)
    if not same.all():
        i = int(idx[~same][0])
        k = int(np.searchsorted(starts, i, side="right") - 1)
        raise TracksFileError(f"{_where(path, int(rows[i]))}: {label(k)} has two different rows for frame "
                              f"{int(frame[i])} (rows {int(min(rows[i], rows[i - 1]))} and "
                              f"{int(max(rows[i], rows[i - 1]))}){hint}")
    return ~repeat


def _check_counts(path: Path, counts: np.ndarray, expected: np.ndarray | None, last_row: int, label,
                  column: str, partial: str) -> tuple[np.ndarray, int]:
    """Vehicles to keep given rows found (``counts``) against the file's own count (``expected``,
    ``Total_Frames`` / ``numFrames``). Fewer rows: ``partial`` "error" (a TracksFileError: a file
    cut short, or an excerpt), "drop" (leave those vehicles out) or "keep". More rows than the
    count: always an error (two vehicles under one key). Returns (keep mask, vehicles short)."""
    keep = np.ones(len(counts), dtype=bool)
    if expected is None:
        return keep, 0
    more = np.flatnonzero(counts > expected)
    if len(more):
        k = int(more[0])
        raise TracksFileError(f"{_where(path, None, column)}: {label(k)} has {int(counts[k])} rows but {column} says "
                              f"{int(expected[k])} (two vehicles under one id?)")
    short = np.flatnonzero(counts < expected)
    if len(short) and partial == "error":
        k = int(short[0])
        raise TracksFileError(f"{_where(path, last_row)}: truncated: {label(k)} has {int(counts[k])} of its "
                              f"{int(expected[k])} rows ({column}); {len(short)} vehicle(s) miss rows "
                              "(a file cut short or an excerpt; partial: error | drop | keep)")
    if partial == "drop":
        keep[short] = False
    return keep, int(len(short))


def _per_vehicle(path: Path, values: np.ndarray, starts: np.ndarray, counts: np.ndarray, rows: np.ndarray, label,
                 column: str) -> np.ndarray:
    """The one value per vehicle of a column the file repeats on every row (``Total_Frames``,
    ``Direction``); a vehicle whose rows disagree is a TracksFileError naming the row."""
    first = values[starts]
    changes = np.flatnonzero(values != np.repeat(first, counts))
    if len(changes):
        i = int(changes[0])
        k = int(np.searchsorted(starts, i, side="right") - 1)
        raise TracksFileError(f"{_where(path, int(rows[i]), column)}: {label(k)} changes its {column} from "
                              f"{int(first[k])} to {int(values[i])}")
    return first


# -- NGSIM -----------------------------------------------------------------------------------------
@dataclass
class _Ngsim:
    """An NGSIM file read, keyed and sorted (see :func:`_read_ngsim`)."""

    table: Any                 # pyarrow Table, sorted by (location, period, vehicle, frame)
    locations: list[str]       # location names (lower case; "" without a Location column)
    loc: np.ndarray            # per row: index into ``locations``
    period: np.ndarray         # per row: period number
    columns: dict[str, str]    # canonical -> file spelling
    rows: int                  # data rows of the file


def _read_ngsim(path: Path, wanted: dict[str, str]) -> _Ngsim:
    import pyarrow as pa
    import pyarrow.compute as pc

    header = read_header(path)
    columns = match_columns(path, header, [k for k in wanted if k in NGSIM_REQUIRED],
                            [k for k in wanted if k not in NGSIM_REQUIRED])
    kinds = {k: wanted[k] for k in columns}
    table = read_columns(path, columns, kinds, nullable=[k for k in columns if k in NGSIM_OPTIONAL])
    n = table.num_rows
    if not n:
        raise TracksFileError(f"{_where(path, 2)}: the file has no data rows")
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
    frame = _column(table, "frame_id")
    if "global_time" in columns and table.column("global_time").null_count < n:
        gt = _column(table, "global_time", fill=0)
        period = recording_periods(loc, gt, frame)
    else:
        period = np.ones(n, dtype=np.int64)
    table = table.append_column("_loc", pa.array(loc)).append_column("_period", pa.array(period))
    order = pc.sort_indices(table, sort_keys=[("_loc", "ascending"), ("_period", "ascending"),
                                             ("vehicle_id", "ascending"), ("frame_id", "ascending")])
    table = table.take(order)
    return _Ngsim(table=table, locations=locations, loc=_column(table, "_loc"), period=_column(table, "_period"),
                  columns=columns, rows=n)


def _select(path: Path, data: _Ngsim, location: Sequence[str] | None, period: Sequence[int] | None) -> np.ndarray:
    """Row mask of the ``--location`` / ``--period`` choices (unknown values: a TracksFileError
    listing what the file holds)."""
    mask = np.ones(len(data.loc), dtype=bool)
    if location:
        wanted = []
        for name in location:
            key = canonical_name(name)
            if key not in data.locations:
                held = ", ".join(x or "(no Location column)" for x in data.locations)
                raise TracksFileError(f"{_where(path, None, data.columns.get('location', 'Location'))}: location "
                                      f"{name!r} is not in the file (it holds: {held})")
            wanted.append(data.locations.index(key))
        mask &= np.isin(data.loc, wanted)
    if period:
        held = sorted(set(data.period[mask].tolist()))
        for p in period:
            if int(p) not in held:
                raise TracksFileError(f"{_where(path)}: period {p} is not in the "
                                      f"{'selected locations' if location else 'file'} (periods: "
                                      f"{', '.join(map(str, held))}; see import-tracks --list)")
        mask &= np.isin(data.period, [int(p) for p in period])
    if not mask.any():
        raise TracksFileError(f"{_where(path)}: no rows left after the location / period choice")
    return mask


def _vehicle_label(data: _Ngsim, vid: np.ndarray, first: np.ndarray):
    def label(k: int) -> str:
        i = int(first[k])
        where = ", ".join(x for x in (data.locations[data.loc[i]], f"period {int(data.period[i])}") if x)
        return f"vehicle {int(vid[i])} ({where})"
    return label


def import_ngsim(path, out, *, location: Sequence[str] | None = None, period: Sequence[int] | None = None,
                 partial: str = "error", progress: bool = True) -> dict[str, Any]:
    """An NGSIM CSV to a Trajectory Parquet file (module docstring); ``location`` / ``period``
    keep only those (names without regard to case; period numbers as :func:`list_tracks` gives)."""
    import pyarrow as pa

    start = time.perf_counter()
    path, out = Path(path), Path(out)
    if partial not in PARTIAL:
        raise ValueError(f"partial={partial!r}; accepted: {', '.join(PARTIAL)}")
    data = _read_ngsim(path, {**NGSIM_REQUIRED, **NGSIM_OPTIONAL})
    mask = _select(path, data, location, period)
    table = data.table.filter(pa.array(mask)) if not mask.all() else data.table
    loc, per = data.loc[mask], data.period[mask]
    vid, frame, rows = _column(table, "vehicle_id"), _column(table, "frame_id"), _column(table, "row")
    local_x, local_y = _column(table, "local_x") * FEET, _column(table, "local_y") * FEET
    starts = run_starts(loc, per, vid)
    label = _vehicle_label(data, vid, starts)
    hint = ("" if "global_time" in data.columns else
            " (no Global_Time column: a Vehicle_ID reused in another recording period cannot be told apart)")
    keep_rows = _check_duplicates(path, starts, frame, (local_x, local_y), rows, label, hint)
    duplicates = int((~keep_rows).sum())
    if duplicates:
        table, loc, per, vid, frame, rows, local_x, local_y = (
            a.filter(pa.array(keep_rows)) if a is table else a[keep_rows]
            for a in (table, loc, per, vid, frame, rows, local_x, local_y))
        starts = run_starts(loc, per, vid)
        label = _vehicle_label(data, vid, starts)
    stops = np.r_[starts[1:], len(vid)]
    counts = stops - starts
    total = None
    if "total_frames" in data.columns and table.column("total_frames").null_count == 0:
        total = _per_vehicle(path, _column(table, "total_frames"), starts, counts, rows, label,
                             data.columns["total_frames"])
    keep, n_short = _check_counts(path, counts, total, data.rows + 1, label,
                                  data.columns.get("total_frames", "Total_Frames"), partial)
    direction = (_column(table, "direction", fill=0) if "direction" in data.columns
                 else np.zeros(len(vid), dtype=np.int64))
    bad = np.flatnonzero(~np.isin(direction, list(NGSIM_DIRECTIONS)))
    if len(bad):
        i = int(bad[0])
        raise TracksFileError(f"{_where(path, int(rows[i]), data.columns['direction'])}: {int(direction[i])} is not a "
                              "direction (accepted: 1 east, 2 north, 3 west, 4 south, or blank)")
    dir_v = _per_vehicle(path, direction, starts, counts, rows, label, data.columns.get("direction", "Direction"))
    if not keep.all():
        row_keep = np.repeat(keep, counts)
        table, loc, per, vid, frame, rows, local_x, local_y, direction = (
            a.filter(pa.array(row_keep)) if a is table else a[row_keep]
            for a in (table, loc, per, vid, frame, rows, local_x, local_y, direction))
        starts, counts, dir_v = run_starts(loc, per, vid), counts[keep], dir_v[keep]
        stops = np.r_[starts[1:], len(vid)]
    if not len(vid):
        raise TracksFileError(f"{_where(path)}: no vehicle left (every vehicle misses rows; partial=keep keeps them)")
    n = len(starts)
    sizes = {}
    for c in ("v_length", "v_width"):
        # per-vehicle mean: the export repeats one size per row, occasionally with rounding noise
        sizes[c] = np.add.reduceat(_column(table, c), starts) / counts * FEET
    lane = _column(table, "lane_id")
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
    block_starts = run_starts(loc, per)
    block_stops = np.r_[block_starts[1:], len(vid)]
    out_frame = np.empty(len(frame), dtype=np.int64)
    blocks, base = [], 0
    for a, b in zip(block_starts, block_stops):
        lo, hi = int(frame[a:b].min()), int(frame[a:b].max())
        out_frame[a:b] = frame[a:b] - lo + base
        gt = (_column(table.slice(int(a), int(b - a)), "global_time", fill=0) if "global_time" in data.columns
              else None)
        blocks.append({"location": data.locations[loc[a]], "period": int(per[a]), "first_frame": base,
                       "last_frame": base + hi - lo, "frame_id_first": lo, "frame_id_last": hi,
                       "start": _local_time(float(gt.min()), data.locations[loc[a]]) if gt is not None and gt.max() > 0
                       else None})
        base += hi - lo + 1 + BLOCK_GAP
    dt = 1.0 / NGSIM_FRAME_RATE
    n_frames = int(out_frame.max()) + 1
    first_row = starts
    vehicle_class = (_column(table, "v_class", fill=0)[first_row].astype(str).tolist() if "v_class" in data.columns
                     else [""] * n)
    dir_names = [("+x" if d == 0 else NGSIM_DIRECTIONS[int(d)]) for d in dir_v]
    header = {"n_frames": n_frames, "n_vehicles": n, "dt": dt, "kind": ["HV"] * n, "is_mission": [False] * n,
              "mission_status": "none",
              "meta": {"source": {"format": "ngsim", "files": [path.name], "frame_rate": NGSIM_FRAME_RATE,
                                  "columns": data.columns, "rows": data.rows, "duplicates_dropped": duplicates,
                                  "partial": partial},
                       "blocks": blocks, "vehicle_id": vid[starts].astype(int).tolist(),
                       "location": [data.locations[i] for i in loc[starts]],
                       "period": per[starts].astype(int).tolist(),
                       "length": np.round(sizes["v_length"], 4).tolist(),
                       "width": np.round(sizes["v_width"], 4).tolist(), "direction": dir_names,
                       "vehicle_class": vehicle_class,
                       "position": "vehicle centre [m]; every direction normalised to drive towards +x"}}
    _write(out, header, lambda w, bar: _convert(w, starts, stops, out_frame, x, y, lane, dt, True, bar=bar),
           len(vid), progress, f"import {path.name}")
    summary = _summarise(np.array([data.locations[i] for i in loc[starts]]), per[starts], counts)
    return {"out": str(out), "format": "ngsim", "vehicles": n, "frames": n_frames, "rows": int(len(vid)),
            "dt": dt, "seconds": time.perf_counter() - start, "duplicates_dropped": duplicates,
            "partial_vehicles": n_short, "total_frames_checked": total is not None, "locations": summary, "blocks": blocks}


def _summarise(locations: np.ndarray, periods: np.ndarray, counts: np.ndarray) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name in sorted(set(locations.tolist())):
        m = locations == name
        out[name] = {"vehicles": int(m.sum()), "rows": int(counts[m].sum()),
                     "periods": sorted(set(periods[m].astype(int).tolist()))}
    return out


def list_ngsim(path) -> dict[str, Any]:
    """What an NGSIM file holds: per location and period the vehicles, rows and time span (first
    and last ``Global_Time`` as local clock time, and the duration), without converting it."""
    path = Path(path)
    wanted = {k: v for k, v in {**NGSIM_REQUIRED, **NGSIM_OPTIONAL}.items()
              if k in ("vehicle_id", "frame_id", "global_time", "location", "total_frames")}
    header = read_header(path)
    match_columns(path, header, NGSIM_REQUIRED)  # the same columns an import needs
    data = _read_ngsim(path, wanted)
    vid = _column(data.table, "vehicle_id")
    has_time = "global_time" in data.columns
    gt = _column(data.table, "global_time", fill=0) if has_time else None
    frame = _column(data.table, "frame_id")
    out: dict[str, Any] = {"file": path.name, "format": "ngsim", "rows": data.rows, "locations": {}}
    for a, b in zip(run_starts(data.loc, data.period), np.r_[run_starts(data.loc, data.period)[1:], len(vid)]):
        name = data.locations[data.loc[a]]
        p = int(data.period[a])
        entry = out["locations"].setdefault(name, {"periods": {}})
        info = {"vehicles": int(len(run_starts(vid[a:b]))), "rows": int(b - a),
                "frames": int(frame[a:b].max() - frame[a:b].min() + 1)}
        if has_time and gt[a:b].max() > 0:
            t0, t1 = float(gt[a:b].min()), float(gt[a:b].max())
            info.update(start=_local_time(t0, name), end=_local_time(t1, name), seconds=(t1 - t0) / 1000.0)
        entry["periods"][p] = info
    for entry in out["locations"].values():
        entry["vehicles"] = sum(p["vehicles"] for p in entry["periods"].values())
        entry["rows"] = sum(p["rows"] for p in entry["periods"].values())
    return out


# -- highD -----------------------------------------------------------------------------------------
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
            raise ValueError(f"{str(items[0])!r} holds {len(found)} highD recordings (XX_tracks.csv: {names}); "
                             "give the XX_tracks.csv of one (or its three files)")
        items = found
    prefixes = set()
    for p in items:
        for suffix in ("_tracksMeta.csv", "_recordingMeta.csv", "_tracks.csv"):
            if p.name.endswith(suffix):
                prefixes.add((p.parent, p.name[: -len(suffix)]))
                break
        else:
            raise ValueError(f"{p.name!r} is not a highD file (accepted: XX_tracks.csv, XX_tracksMeta.csv, "
                             "XX_recordingMeta.csv, or their folder)")
    if len(prefixes) != 1:
        raise ValueError(f"the files given belong to {len(prefixes)} recordings "
                         f"({', '.join(sorted(p for _, p in prefixes))}); give one recording")
    folder, prefix = prefixes.pop()
    return folder / f"{prefix}_tracks.csv", folder / f"{prefix}_tracksMeta.csv", folder / f"{prefix}_recordingMeta.csv"


def _read_small(path: Path, required: Sequence[str]):
    """A small CSV (highD meta files) as a DataFrame with canonical column names."""
    import pandas as pd

    header = read_header(path)
    match_columns(path, header, required)
    table = pd.read_csv(path, dtype=str, keep_default_na=False, encoding="utf-8-sig")
    table.columns = [canonical_name(c) for c in table.columns]
    if not len(table):
        raise TracksFileError(f"{_where(path, 2)}: the file has no data rows")
    return table


def _numbers(path: Path, table, column: str, kind: str = "float") -> np.ndarray:
    import pandas as pd

    text = table[column].astype(str).str.strip()
    values = pd.to_numeric(text, errors="coerce").to_numpy(dtype=float)
    bad = ~np.isfinite(values) | ((values != np.round(values)) if kind == "int" else False)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        what = "a whole number" if kind == "int" else "a number"
        raise TracksFileError(f"{_where(path, i + 2, column)}: {text.iloc[i]!r} is not {what}")
    return values


def lane_markings(text: str) -> np.ndarray:
    """highD ``upperLaneMarkings`` / ``lowerLaneMarkings``: y of each marking [m], ';'-separated.

    >>> lane_markings("8.51;12.59;16.43").tolist()
    [8.51, 12.59, 16.43]
    """
    parts = [p for p in str(text).replace(",", ";").split(";") if p.strip()]
    return np.array([float(p) for p in parts], dtype=float)


def _highd_meta(tracks_meta: Path, recording_meta: Path):
    rec = _read_small(recording_meta, HIGHD_RECORDING_REQUIRED)
    frame_rate = _numbers(recording_meta, rec, "framerate")[0]
    if not frame_rate > 0:
        raise TracksFileError(f"{_where(recording_meta, 2, 'frameRate')}: frame rate {frame_rate:g} must be > 0 Hz")
    markings = {}
    for direction, column in ((1, "upperlanemarkings"), (2, "lowerlanemarkings")):
        if column in rec.columns and str(rec[column].iloc[0]).strip():
            try:
                markings[direction] = lane_markings(rec[column].iloc[0])
            except ValueError:
                raise TracksFileError(f"{_where(recording_meta, 2, column)}: {rec[column].iloc[0]!r} is not a "
                                      "';'-separated list of y positions [m]") from None
    meta = _read_small(tracks_meta, HIGHD_META_REQUIRED)
    ids = _numbers(tracks_meta, meta, "id", "int").astype(np.int64)
    direction = _numbers(tracks_meta, meta, "drivingdirection", "int").astype(np.int64)
    bad = np.flatnonzero(~np.isin(direction, (1, 2)))
    if len(bad):
        i = int(bad[0])
        raise TracksFileError(f"{_where(tracks_meta, i + 2, 'drivingDirection')}: {direction[i]:g} is not 1 (-x, "
                              "upper carriageway) or 2 (+x, lower carriageway)")
    dup = np.flatnonzero(np.diff(np.sort(ids)) == 0)
    if len(dup):
        raise TracksFileError(f"{_where(tracks_meta, None, 'id')}: vehicle {int(np.sort(ids)[dup[0]])} has two rows")
    num_frames = (_numbers(tracks_meta, meta, "numframes", "int").astype(np.int64) if "numframes" in meta.columns
                  else None)
    vclass = meta["class"].astype(str).str.strip().to_numpy() if "class" in meta.columns else np.full(len(ids), "")
    location = str(rec["locationid"].iloc[0]).strip() if "locationid" in rec.columns else ""
    return frame_rate, markings, ids, direction, num_frames, vclass, location


def import_highd(paths, out, *, partial: str = "error", progress: bool = True) -> dict[str, Any]:
    """A highD recording to a Trajectory Parquet file (module docstring)."""
    import pyarrow as pa
    import pyarrow.compute as pc

    start = time.perf_counter()
    if partial not in PARTIAL:
        raise ValueError(f"partial={partial!r}; accepted: {', '.join(PARTIAL)}")
    tracks, tracks_meta, recording_meta = highd_files(paths)
    frame_rate, markings, meta_ids, meta_dir, num_frames, meta_class, location = _highd_meta(tracks_meta,
                                                                                            recording_meta)
    header = read_header(tracks)
    columns = match_columns(tracks, header, HIGHD_REQUIRED)
    table = read_columns(tracks, columns, HIGHD_REQUIRED)
    if not table.num_rows:
        raise TracksFileError(f"{_where(tracks, 2)}: the file has no data rows")
    table = table.take(pc.sort_indices(table, sort_keys=[("id", "ascending"), ("frame", "ascending")]))
    vid, frame, rows = _column(table, "id"), _column(table, "frame"), _column(table, "row")
    starts = run_starts(vid)

    def label(k: int) -> str:
        return f"vehicle {int(vid[starts[k]])}"

    keep_rows = _check_duplicates(tracks, starts, frame, (_column(table, "x"), _column(table, "y")), rows, label)
    duplicates = int((~keep_rows).sum())
    if duplicates:
        table = table.filter(pa.array(keep_rows))
        vid, frame, rows = _column(table, "id"), _column(table, "frame"), _column(table, "row")
        starts = run_starts(vid)
    stops = np.r_[starts[1:], len(vid)]
    counts = stops - starts
    ids = vid[starts]
    pos = {int(v): i for i, v in enumerate(meta_ids)}
    missing = [int(v) for v in ids if int(v) not in pos]
    if missing:
        first = int(rows[starts[np.flatnonzero(ids == missing[0])[0]]])
        raise TracksFileError(f"{_where(tracks, first, 'id')}: vehicle {missing[0]} has no row in {tracks_meta.name} "
                              f"({len(missing)} vehicle(s) missing there)")
    m = np.array([pos[int(v)] for v in ids])
    expected = num_frames[m] if num_frames is not None else None
    keep, n_short = _check_counts(tracks, counts, expected, int(rows.max()), label, "numFrames", partial)
    direction = meta_dir[m]
    w, h = _column(table, "width"), _column(table, "height")
    cy = _column(table, "y") + h / 2.0
    # A vehicle must lie on its direction's carriageway: between the outer markings, 1 m slack.
    for d, name in ((1, "upperLaneMarkings"), (2, "lowerLaneMarkings")):
        if d not in markings or not len(markings[d]):
            continue
        lo, hi = float(markings[d].min()) - 1.0, float(markings[d].max()) + 1.0
        med = np.array([np.median(cy[a:b]) for a, b in zip(starts, stops)])
        off = np.flatnonzero((direction == d) & ((med < lo) | (med > hi)))
        if len(off):
            k = int(off[0])
            raise TracksFileError(f"{_where(tracks, int(rows[starts[k]]), 'y')}: vehicle {int(ids[k])} "
                                  f"(drivingDirection {d}) drives at y {med[k]:.2f} m, outside its carriageway "
                                  f"{lo + 1:.2f}-{hi - 1:.2f} m ({name} of {recording_meta.name})")
    if not keep.all():
        row_keep = np.repeat(keep, counts)
        table = table.filter(pa.array(row_keep))
        vid, frame, w, h, cy = _column(table, "id"), _column(table, "frame"), w[row_keep], h[row_keep], cy[row_keep]
        ids, direction, m, counts = ids[keep], direction[keep], m[keep], counts[keep]
        starts = run_starts(vid)
        stops = np.r_[starts[1:], len(vid)]
    if not len(vid):
        raise TracksFileError(f"{tracks.name}: no vehicle left (every vehicle misses rows; partial=keep keeps them)")
    sign = np.repeat(np.where(direction == 1, -1.0, 1.0), counts)
    # Centre of the box, turned by 180 degrees for the vehicles driving towards -x.
    x = sign * (_column(table, "x") + w / 2.0)
    y = sign * cy
    vx, vy = sign * _column(table, "xvelocity"), sign * _column(table, "yvelocity")
    first = int(frame.min())
    out_frame = frame - first
    dt = 1.0 / frame_rate
    n = len(ids)
    length = np.add.reduceat(w, starts) / counts
    width = np.add.reduceat(h, starts) / counts
    header_doc = {"n_frames": int(out_frame.max()) + 1, "n_vehicles": n, "dt": dt, "kind": ["HV"] * n,
                  "is_mission": [False] * n, "mission_status": "none",
                  "meta": {"source": {"format": "highd", "files": [tracks.name, tracks_meta.name, recording_meta.name],
                                      "first_frame": first, "frame_rate": frame_rate, "location_id": location,
                                      "duplicates_dropped": duplicates, "partial": partial,
                                      "lane_markings": {("upper" if d == 1 else "lower"): v.tolist()
                                                        for d, v in markings.items()}},
                           "vehicle_id": ids.astype(int).tolist(), "length": np.round(length, 4).tolist(),
                           "width": np.round(width, 4).tolist(),
                           "direction": ["-x" if d == 1 else "+x" for d in direction],
                           "vehicle_class": [str(meta_class[i]) for i in m],
                           "position": "vehicle centre [m]; every direction normalised to drive towards +x"}}
    lane = _column(table, "laneid")
    _write(Path(out), header_doc, lambda wr, bar: _convert(wr, starts, stops, out_frame, x, y, lane, dt, False, vx, vy,
                                                           bar), len(vid), progress, f"import {tracks.name}")
    return {"out": str(out), "format": "highd", "vehicles": n, "frames": int(out_frame.max()) + 1,
            "rows": int(len(vid)), "dt": float(dt), "seconds": time.perf_counter() - start,
            "duplicates_dropped": duplicates, "total_frames_checked": num_frames is not None,
            "partial_vehicles": n_short}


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
            "vehicles": int(len(ids)), "towards -x (1)": int((direction == 1).sum()),
            "towards +x (2)": int((direction == 2).sum()), "frame_rate": float(frame_rate), "rows": frames,
            "location_id": location, "lanes": {("upper" if d == 1 else "lower"): max(len(v) - 1, 0)
                                               for d, v in markings.items()}}
    return out


# -- entry points ----------------------------------------------------------------------------------
def detect_format(paths) -> str:
    """``highd`` for a folder or an ``XX_tracks.csv`` / ``XX_tracksMeta.csv`` / ``XX_recordingMeta.csv``,
    ``ngsim`` for a CSV whose header has a ``Vehicle_ID`` column; else a ValueError."""
    items = [Path(p) for p in ([paths] if isinstance(paths, (str, os.PathLike)) else list(paths))]
    p = items[0]
    if p.is_dir() or p.name.endswith(("_tracks.csv", "_tracksMeta.csv", "_recordingMeta.csv")):
        return "highd"
    header = [canonical_name(c) for c in read_header(p)]
    if "vehicle_id" in header:
        return "ngsim"
    raise ValueError(f"{p.name}: cannot tell the format (no Vehicle_ID column and not a highD XX_tracks.csv); "
                     f"give --format ({', '.join(FORMATS)})")


def import_tracks(path, format: str | None, out, *, progress: bool = True, location: Sequence[str] | None = None,
                  period: Sequence[int] | None = None, partial: str = "error", chunk_rows: int | None = None
                  ) -> dict[str, Any]:
    """Convert a recording to a ``traffic.Trajectory`` Parquet file (module docstring).

    Parameters
    ----------
    path : NGSIM: the CSV; highD: the recording's folder, one of its files, or a list of its three files.
    format : "highd", "ngsim", or None (told from the file: :func:`detect_format`).
    out : the Parquet file to write (replaced atomically; untouched when the input is malformed).
    progress : show a tqdm progress bar over the rows.
    location, period : NGSIM only: keep these locations / period numbers.
    partial : vehicles with fewer rows than ``Total_Frames`` / ``numFrames``: "error", "drop" or "keep".
    chunk_rows : unused (the whole file is read by pyarrow's multi-threaded reader); accepted for
        callers of the former streaming importer, checked to be >= 1.

    Returns ``{"out", "format", "vehicles", "frames", "rows", "dt", "seconds", ...}``.
    """
    if format is None:
        format = detect_format(path)
    if format not in FORMATS:
        raise ValueError(f"format={format!r}; accepted: {', '.join(FORMATS)}")
    if chunk_rows is not None and int(chunk_rows) < 1:
        raise ValueError(f"chunk_rows={chunk_rows!r} must be >= 1")
    if format == "highd":
        if location or period:
            raise ValueError("--location and --period select parts of an NGSIM file; a highD import is one recording")
        return import_highd(path, out, partial=partial, progress=progress)
    items = [path] if isinstance(path, (str, os.PathLike)) else list(path)
    if len(items) != 1:
        raise ValueError(f"an NGSIM import reads one CSV file, got {len(items)}")
    return import_ngsim(items[0], out, location=location, period=period, partial=partial, progress=progress)


def list_tracks(path, format: str | None = None) -> dict[str, Any]:
    """What a recording holds, without converting it (:func:`list_ngsim`, :func:`list_highd`)."""
    if format is None:
        format = detect_format(path)
    if format not in FORMATS:
        raise ValueError(f"format={format!r}; accepted: {', '.join(FORMATS)}")
    if format == "highd":
        return list_highd(path)
    items = [path] if isinstance(path, (str, os.PathLike)) else list(path)
    if len(items) != 1:
        raise ValueError(f"an NGSIM listing reads one CSV file, got {len(items)}")
    return list_ngsim(items[0])


def read_tracks(path: str | os.PathLike, columns: tuple[str, ...] | None = None):
    """The long table and header of a Trajectory Parquet file, without building the dense (T, N)
    arrays of ``Trajectory.load`` (a recording of hours and thousands of vehicles would not fit).

    Returns ``(DataFrame, header)``; ``header["meta"]`` holds the per-vehicle lists."""
    import pyarrow.parquet as pq

    path = Path(path)
    try:
        schema = pq.read_schema(path)
    except FileNotFoundError:
        raise ValueError(f"tracks file {str(path)!r} does not exist") from None
    except Exception as exc:  # pyarrow raises several kinds for a file that is not Parquet
        raise ValueError(f"{str(path)!r} is not a Parquet tracks file ({str(exc).splitlines()[0]})") from None
    raw = (schema.metadata or {}).get(b"socialdrive.trajectory")
    if raw is None:
        raise ValueError(f"{str(path)!r} is not a socialdrive trajectory file (import it with "
                         "`socialdrive import-tracks`)")
    table = pq.read_table(path, columns=list(columns) if columns else None)
    return table.to_pandas(), json.loads(raw)
