"""What the importers of recorded tracks share (``traffic.tracks``): constants, the
:class:`TracksFileError`, CSV columns read with pyarrow (names matched without regard to case,
one-line errors naming file, row and column), the writer of the ``Trajectory`` long table, the
NGSIM position smoothing, and the per-vehicle checks (duplicate rows, rows against the file's own
count, values a vehicle repeats on every row).

The names without an underscore are the interface of the two format readers, which import the
module (``from . import tracks_io as io``; ``io.column``, ``io.check_counts`` ...);
``traffic.tracks`` re-exports those meant for users.
"""

from __future__ import annotations

import csv
import json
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
NGSIM_TIME_ZONES = {
    "us-101": "America/Los_Angeles",
    "i-80": "America/Los_Angeles",
    "lankershim": "America/Los_Angeles",
    "peachtree": "America/New_York",
}

# canonical (lower-case) column -> arrow type name; required first
NGSIM_REQUIRED = {
    "vehicle_id": "int64",
    "frame_id": "int64",
    "local_x": "float64",
    "local_y": "float64",
    "v_length": "float64",
    "v_width": "float64",
    "lane_id": "int64",
}
NGSIM_OPTIONAL = {
    "total_frames": "int64",
    "global_time": "int64",
    "direction": "int64",
    "location": "string",
    "v_class": "int64",
}
HIGHD_REQUIRED = {
    "frame": "int64",
    "id": "int64",
    "x": "float64",
    "y": "float64",
    "width": "float64",
    "height": "float64",
    "xvelocity": "float64",
    "yvelocity": "float64",
    "laneid": "int64",
}
HIGHD_META_REQUIRED = ("id", "drivingdirection")
#: canonical name -> the spelling of the published files (for messages)
SPELLING = {
    "vehicle_id": "Vehicle_ID",
    "frame_id": "Frame_ID",
    "total_frames": "Total_Frames",
    "global_time": "Global_Time",
    "local_x": "Local_X",
    "local_y": "Local_Y",
    "v_length": "v_length",
    "v_width": "v_Width",
    "v_class": "v_Class",
    "lane_id": "Lane_ID",
    "direction": "Direction",
    "location": "Location",
    "xvelocity": "xVelocity",
    "yvelocity": "yVelocity",
    "laneid": "laneId",
    "drivingdirection": "drivingDirection",
    "framerate": "frameRate",
    "numframes": "numFrames",
    "upperlanemarkings": "upperLaneMarkings",
    "lowerlanemarkings": "lowerLaneMarkings",
}
HIGHD_RECORDING_REQUIRED = ("framerate",)

#: columns of the long table, as ``Trajectory.to_frame`` writes them
OUTPUT_COLUMNS = ("frame", "time", "vehicle", "x", "y", "vx", "vy", "heading", "lane", "crashed", "kind", "is_mission")


class TracksFileError(ValueError):
    """A malformed tracks file: the message names the file, the row and the column or vehicle."""


def where(path: Path, row: int | None = None, column: str | None = None) -> str:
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
        raise TracksFileError(f"{where(path, 1)}: not a text CSV file") from None
    if not first.strip():
        raise TracksFileError(f"{where(path, 1)}: the file is empty (no header line)")
    return next(csv.reader([first]))


def match_columns(
    path: Path, header: Sequence[str], required: Iterable[str], optional: Iterable[str] = ()
) -> dict[str, str]:
    """canonical name -> the name as the file spells it, for the ``required`` and the ``optional``
    columns present (names compared by :func:`canonical_name`). A missing required column, or a
    name the file has twice, is a TracksFileError naming what the header holds."""
    seen: dict[str, str] = {}
    for name in header:
        key = canonical_name(name)
        if key in seen:
            raise TracksFileError(
                f"{where(path, 1, name)}: the header names this column twice "
                f"({seen[key]!r} and {name!r}, compared without regard to case)"
            )
        seen[key] = name
    out = {}
    for key in required:
        if key not in seen:
            shown = ", ".join(header[:12]) + (" ..." if len(header) > 12 else "")
            raise TracksFileError(
                f"{where(path, 1, SPELLING.get(key, key))}: missing column (compared without regard to "
                f"case; the header has {shown})"
            )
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
        pcsv.read_csv(
            path,
            read_options=pcsv.ReadOptions(use_threads=False),
            parse_options=pcsv.ParseOptions(invalid_row_handler=handler),
            convert_options=pcsv.ConvertOptions(
                include_columns=[read_header(path)[0]], column_types={read_header(path)[0]: _arrow_type("string")}
            ),
        )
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

    reader = pcsv.open_csv(
        path,
        convert_options=pcsv.ConvertOptions(
            include_columns=[name], column_types={name: _arrow_type("string")}, strings_can_be_null=False
        ),
    )
    row = 2
    for batch in reader:
        text = pd.Series(batch.column(0).to_numpy(zero_copy_only=False)).astype(str).str.strip()
        values = pd.to_numeric(text, errors="coerce").to_numpy(dtype=float)
        bad = ~np.isfinite(values)
        if kind == "int64":
            bad |= np.isfinite(values) & (values != np.round(values))
        i = first_index(bad)
        if i is not None:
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
        table = pcsv.read_csv(
            path,
            read_options=pcsv.ReadOptions(block_size=1 << 24),
            convert_options=pcsv.ConvertOptions(
                include_columns=list(types),
                column_types=types,
                null_values=["", " "],
                strings_can_be_null=True,
                quoted_strings_can_be_null=True,
            ),
        )
    except pa.ArrowInvalid as exc:
        message = str(exc)
        if "conversion error" in message or "In CSV column" in message:
            for key, name in columns.items():
                if kinds[key] == "string":
                    continue
                hit = _locate_bad_value(path, name, kinds[key])
                if hit and hit[1] != "" and hit[1].lower() != "nan":
                    what = "a whole number" if kinds[key] == "int64" else "a number"
                    raise TracksFileError(f"{where(path, hit[0], name)}: {hit[1]!r} is not {what}") from None
        row, why = _locate_parse_error(path)
        if row is not None:
            raise TracksFileError(f"{where(path, row)}: {why} (a file cut short or a broken line?)") from None
        raise TracksFileError(f"{where(path)}: cannot read the CSV ({message.splitlines()[0]})") from None
    out = {}
    for key, name in columns.items():
        col = table.column(name)
        if key not in nullable and col.null_count:
            i = int(np.flatnonzero(pc.is_null(col).to_numpy(zero_copy_only=False))[0])
            raise TracksFileError(f"{where(path, i + 2, name)}: empty value (a number is required)")
        out[key] = col
    n = table.num_rows
    out["row"] = pa.array(np.arange(2, n + 2, dtype=np.int64))
    return pa.table(out)


def column(table, name: str, fill=None) -> np.ndarray:
    """A Table column as numpy (nulls replaced by ``fill`` where given)."""
    col = table.column(name)
    if fill is not None and col.null_count:
        import pyarrow.compute as pc

        col = pc.fill_null(col, fill)
    return col.to_numpy(zero_copy_only=False)


def keep_rows(mask: np.ndarray, table, *arrays: np.ndarray) -> tuple:
    """``table`` and its per-row ``arrays`` restricted to the rows where ``mask`` holds: how a
    reader drops repeated rows and the vehicles it leaves out, keeping the arrays beside the table."""
    import pyarrow as pa

    return (table.filter(pa.array(mask)), *(a[mask] for a in arrays))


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


def run_bounds(*keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(starts, stops) of the runs of ``keys`` (:func:`run_starts`): run ``k``, one vehicle of a
    sorted table, is rows ``starts[k]:stops[k]``."""
    starts = run_starts(*keys)
    return starts, np.r_[starts[1:], len(keys[0])]


# -- writing ---------------------------------------------------------------------------------------
class _Writer:
    """The long table of ``Trajectory.to_frame`` written row group by row group to a temporary
    file next to ``out``; ``close`` moves it into place (the header goes in the schema)."""

    def __init__(self, out: Path, header: dict[str, Any]):
        import pyarrow as pa
        import pyarrow.parquet as pq

        self.target = AtomicTarget(out)
        self.schema = pa.schema(
            [
                ("frame", pa.int64()),
                ("time", pa.float64()),
                ("vehicle", pa.int64()),
                *[(c, pa.float64()) for c in ("x", "y", "vx", "vy", "heading")],
                ("lane", pa.int64()),
                ("crashed", pa.bool_()),
                ("kind", pa.string()),
                ("is_mission", pa.bool_()),
            ],
            metadata={b"socialdrive.trajectory": json.dumps(header, default=str).encode()},
        )
        self.writer = pq.ParquetWriter(self.target.tmp, self.schema)

    def add(self, columns: dict[str, np.ndarray]) -> None:
        import pyarrow as pa

        n = len(columns["frame"])
        if not n:
            return
        arrays = [
            pa.array(np.full(n, "HV", dtype=object), type=pa.string())
            if c == "kind"
            else pa.array(columns[c], type=self.schema.field(c).type)
            for c in OUTPUT_COLUMNS
        ]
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
    return gaussian_filter1d(padded, width, mode="nearest")[pad : pad + len(values)]


def _derivative(values: np.ndarray, frames: np.ndarray, dt: float) -> np.ndarray:
    if len(values) < 2:
        return np.zeros(len(values))
    return np.gradient(values, frames * dt)


def convert(
    writer: _Writer,
    starts: np.ndarray,
    stops: np.ndarray,
    frame: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    lane: np.ndarray,
    dt: float,
    smooth: bool,
    vx=None,
    vy=None,
    bar=None,
) -> None:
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
        buffer.append(
            {
                "frame": f,
                "time": f * dt,
                "vehicle": np.full(m, k, dtype=np.int64),
                "x": px,
                "y": py,
                "vx": ux,
                "vy": uy,
                "heading": np.arctan2(uy, ux),
                "lane": lane[a:b],
                "crashed": np.zeros(m, dtype=bool),
                "is_mission": np.zeros(m, dtype=bool),
            }
        )
        held += m
        if held >= ROW_GROUP or b == n:
            writer.add({c: np.concatenate([part[c] for part in buffer]) for c in buffer[0]})
            if bar is not None:
                bar.update(held)
            buffer, held = [], 0


def hv_header(n_frames: int, n: int, dt: float, source: dict[str, Any], **meta) -> dict[str, Any]:
    """The header of an imported recording: ``n`` human drivers, no mission, their positions the
    vehicle centres driving towards +x; ``meta``: per-vehicle columns after the ``source`` (file
    format, files, dropped rows ...)."""
    return {
        "n_frames": n_frames,
        "n_vehicles": n,
        "dt": dt,
        "kind": ["HV"] * n,
        "is_mission": [False] * n,
        "mission_status": "none",
        "meta": {
            "source": source,
            **meta,
            "position": "vehicle centre [m]; every direction normalised to drive towards +x",
        },
    }


def write(out: Path, header: dict[str, Any], convert, rows: int, progress: bool, desc: str) -> None:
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
def first_index(mask: np.ndarray) -> int | None:
    """The index of the first True of ``mask``, None where there is none: the row or vehicle a
    failed check names.

    >>> first_index(np.array([False, True, True])), first_index(np.zeros(2, dtype=bool))
    (1, None)
    """
    hit = np.flatnonzero(mask)
    return int(hit[0]) if len(hit) else None


def _vehicle_of(starts: np.ndarray, row: int) -> int:
    """The vehicle (index into ``starts``, the first sorted row of each) that sorted row ``row`` belongs to."""
    return int(np.searchsorted(starts, row, side="right") - 1)


def check_duplicates(
    path: Path,
    starts: np.ndarray,
    frame: np.ndarray,
    values: Sequence[np.ndarray],
    rows: np.ndarray,
    label,
    hint: str = "",
) -> np.ndarray:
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
        k = _vehicle_of(starts, i)
        raise TracksFileError(
            f"{where(path, int(rows[i]))}: {label(k)} has two different rows for frame "
            f"{int(frame[i])} (rows {int(min(rows[i], rows[i - 1]))} and "
            f"{int(max(rows[i], rows[i - 1]))}){hint}"
        )
    return ~repeat


def check_partial(partial: str) -> None:
    """A ValueError unless ``partial`` (what to do with a vehicle short of its recorded row count)
    is one of ``PARTIAL``; both readers check it before reading anything."""
    if partial not in PARTIAL:
        raise ValueError(f"partial={partial!r}; accepted: {', '.join(PARTIAL)}")


def check_counts(
    path: Path, counts: np.ndarray, expected: np.ndarray | None, last_row: int, label, column: str, partial: str
) -> tuple[np.ndarray, int]:
    """Vehicles to keep given rows found (``counts``) against the file's own count (``expected``,
    ``Total_Frames`` / ``numFrames``). Fewer rows: ``partial`` "error" (a TracksFileError: a file
    cut short, or an excerpt), "drop" (leave those vehicles out) or "keep". More rows than the
    count: always an error (two vehicles under one key). Returns (keep mask, vehicles short)."""
    keep = np.ones(len(counts), dtype=bool)
    if expected is None:
        return keep, 0
    k = first_index(counts > expected)
    if k is not None:
        raise TracksFileError(
            f"{where(path, None, column)}: {label(k)} has {int(counts[k])} rows but {column} says "
            f"{int(expected[k])} (two vehicles under one id?)"
        )
    short = counts < expected
    k = first_index(short)
    if k is not None and partial == "error":
        raise TracksFileError(
            f"{where(path, last_row)}: truncated: {label(k)} has {int(counts[k])} of its "
            f"{int(expected[k])} rows ({column}); {int(short.sum())} vehicle(s) miss rows "
            "(a file cut short or an excerpt; partial: error | drop | keep)"
        )
    if partial == "drop":
        keep[short] = False
    return keep, int(short.sum())


def check_codes(path: Path, values: np.ndarray, accepted, rows: np.ndarray, column: str, expected: str) -> None:
    """A TracksFileError naming the first row whose code (``Direction``, ``drivingDirection``) is not
    in ``accepted``; ``expected`` says what is accepted."""
    i = first_index(~np.isin(values, list(accepted)))
    if i is not None:
        raise TracksFileError(f"{where(path, int(rows[i]), column)}: {int(values[i])} is not {expected}")


def per_vehicle(
    path: Path, values: np.ndarray, starts: np.ndarray, counts: np.ndarray, rows: np.ndarray, label, column: str
) -> np.ndarray:
    """The one value per vehicle of a column the file repeats on every row (``Total_Frames``,
    ``Direction``); a vehicle whose rows disagree is a TracksFileError naming the row."""
    first = values[starts]
    i = first_index(values != np.repeat(first, counts))
    if i is not None:
        k = _vehicle_of(starts, i)
        raise TracksFileError(
            f"{where(path, int(rows[i]), column)}: {label(k)} changes its {column} from "
            f"{int(first[k])} to {int(values[i])}"
        )
    return first
