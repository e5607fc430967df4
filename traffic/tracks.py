"""Recorded vehicle tracks (highD-style, NGSIM-style) to a ``traffic.Trajectory`` Parquet file.

Two formats, the two most used in highway research:

- ``highd``: a highD-style recording ``XX_tracks.csv`` (one row per vehicle and frame: ``frame, id,
  x, y, width, height, xVelocity, yVelocity, laneId, ...``; ``x, y`` the upper-left corner of the
  bounding box, ``width`` its extent along x, i.e. the vehicle's length), ``XX_tracksMeta.csv``
  (``id, drivingDirection, class, ...``) and ``XX_recordingMeta.csv`` (``frameRate``). Metres,
  usually 25 Hz. ``drivingDirection`` 1 drives towards -x, 2 towards +x. Each direction is
  normalised to drive towards +x: a vehicle of direction 1 is turned by 180 degrees about the
  origin (x -> -x, y -> -y, and its velocities alike), which keeps left left and right right.
  The velocities of the file are used (highD's own are already smoothed).
- ``ngsim``: NGSIM-style trajectories (US-101 / I-80 columns: ``Vehicle_ID, Frame_ID,
  Global_Time, Local_X, Local_Y, v_Length, v_Width, v_Class, v_Vel, v_Acc, Lane_ID, ...``). Feet,
  10 Hz. ``Local_Y`` (the front bumper, along the road) becomes x, ``Local_X`` becomes y. The raw
  speeds are known to be noisy (Thiemann, Treiber and Kesting 2008), so the positions are smoothed
  per vehicle by a Gaussian kernel of ``NGSIM_SMOOTHING`` seconds' standard deviation and the
  velocities are their central differences; ``v_Vel`` is not used.

Positions are written as the vehicle's centre (the simulator's convention), so the bumper-to-bumper
gap to a leader is ``x_leader - x - (length_leader + length) / 2``. Vehicle lengths, widths, the
files' ids, classes and driving directions go into ``Trajectory.meta`` (lists indexed by vehicle).

Streaming: each file is read in chunks of ``chunk_rows`` rows (two passes: the first reads only the
id and frame columns to check their order and to size the output; the second converts), and the
output is written row group by row group to a temporary file that replaces ``out`` only once the
whole input has been read. A malformed input raises :class:`TracksFileError` (a ``ValueError``)
naming the file, the row (1 = the header line) and the column; nothing is written then.

>>> import_tracks("data/01_tracks.csv", "highd", "tracks.parquet")  # doctest: +SKIP
{'vehicles': 1047, 'frames': 22539, 'rows': 1123560, 'dt': 0.04, ...}
"""
from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

from .atomic import AtomicTarget

FORMATS = ("highd", "ngsim")
FEET = 0.3048  # [m] per foot
NGSIM_FRAME_RATE = 10.0  # [Hz]
NGSIM_SMOOTHING = 0.5  # [s] standard deviation of the Gaussian position smoothing
CHUNK_ROWS = 200_000

HIGHD_TRACK_COLUMNS = ("frame", "id", "x", "y", "width", "height", "xVelocity", "yVelocity", "laneId")
HIGHD_META_COLUMNS = ("id", "drivingDirection")
HIGHD_RECORDING_COLUMNS = ("frameRate",)
NGSIM_COLUMNS = ("Vehicle_ID", "Frame_ID", "Local_X", "Local_Y", "v_Length", "v_Width", "Lane_ID")

#: columns of the long table, as ``Trajectory.to_frame`` writes them
OUTPUT_COLUMNS = ("frame", "time", "vehicle", "x", "y", "vx", "vy", "heading", "lane", "crashed",
                  "kind", "is_mission")


class TracksFileError(ValueError):
    """A malformed tracks file: the message names the file, the row and the column."""


def _where(path: Path, row: int | None = None, column: str | None = None) -> str:
    parts = [str(path.name)]
    if row is not None:
        parts.append(f"row {row}")
    if column is not None:
        parts.append(f"column {column!r}")
    return ", ".join(parts)


def _read_csv_chunks(path: Path, columns: tuple[str, ...], chunk_rows: int) -> Iterator[tuple[int, Any]]:
    """(first data row number, chunk) of ``path`` restricted to ``columns``, every value numeric.

    Row numbers count lines of the file from 1 (the header), so the first data row is 2.
    """
    import pandas as pd

    if not path.is_file():
        raise TracksFileError(f"{path.name}: no such file (looked for {str(path)!r})")
    try:
        header = pd.read_csv(path, nrows=0)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise TracksFileError(f"{_where(path, 1)}: not a CSV file ({str(exc).splitlines()[0]})") from None
    names = [str(c).strip() for c in header.columns]
    for column in columns:
        if column not in names:
            raise TracksFileError(f"{_where(path, 1, column)}: missing column (the header has "
                                  f"{', '.join(names[:12])}{' ...' if len(names) > 12 else ''})")
    usecols = [header.columns[names.index(c)] for c in columns]
    row = 2
    try:
        reader = pd.read_csv(path, usecols=usecols, dtype=str, chunksize=chunk_rows, keep_default_na=False)
        for chunk in reader:
            chunk.columns = [str(c).strip() for c in chunk.columns]
            out = {}
            for column in columns:
                text = chunk[column].str.strip()
                values = pd.to_numeric(text, errors="coerce")
                bad = values.isna().to_numpy() | ~np.isfinite(values.to_numpy(dtype=float))
                if bad.any():
                    i = int(np.flatnonzero(bad)[0])
                    raise TracksFileError(f"{_where(path, row + i, column)}: {text.iloc[i]!r} is not a number")
                out[column] = values.to_numpy(dtype=float)
            yield row, pd.DataFrame(out)
            row += len(chunk)
    except pd.errors.ParserError as exc:
        raise TracksFileError(f"{_where(path, row)}: cannot parse the CSV ({str(exc).splitlines()[0]})") from None


@dataclass
class _Layout:
    """What the first pass learns: vehicles in file order, frames, rows, and per vehicle the mean
    of each ``sizes`` column (vehicle length and width)."""

    ids: list[int]
    first_frame: int
    last_frame: int
    rows: int
    sizes: dict[str, np.ndarray]


def _scan(path: Path, id_column: str, frame_column: str, chunk_rows: int, sizes: tuple[str, ...] = ()) -> _Layout:
    """First pass: each vehicle's rows are contiguous with strictly increasing whole frames."""
    ids: list[int] = []
    seen: set[int] = set()
    last_id, last_frame = None, None
    lo, hi, rows = math.inf, -math.inf, 0
    totals = {c: [] for c in sizes}
    counts = []
    for row0, chunk in _read_csv_chunks(path, (id_column, frame_column, *sizes), chunk_rows):
        vid = chunk[id_column].to_numpy()
        frame = chunk[frame_column].to_numpy()
        for column, values in ((id_column, vid), (frame_column, frame)):
            bad = values != np.round(values)
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise TracksFileError(f"{_where(path, row0 + i, column)}: {values[i]:g} is not a whole number")
        prev_id = np.concatenate(([np.nan if last_id is None else last_id], vid[:-1]))
        prev_frame = np.concatenate(([np.nan if last_frame is None else last_frame], frame[:-1]))
        same = vid == prev_id
        unsorted = same & (frame <= prev_frame)
        if unsorted.any():
            i = int(np.flatnonzero(unsorted)[0])
            raise TracksFileError(f"{_where(path, row0 + i, frame_column)}: frame {frame[i]:g} of vehicle "
                                  f"{vid[i]:g} follows frame {prev_frame[i]:g} (frames must increase within a vehicle)")
        for i in np.flatnonzero(~same):
            v = int(vid[i])
            if v in seen:
                raise TracksFileError(f"{_where(path, row0 + int(i), id_column)}: the rows of vehicle {v} are not "
                                      "contiguous (sort the file by vehicle, then frame)")
            seen.add(v)
            ids.append(v)
            counts.append(0)
            for c in sizes:
                totals[c].append(0.0)
        # Per-vehicle sums of the size columns: rows of a vehicle are contiguous, so a running index works.
        k = np.cumsum(~same) - int((~same).sum()) + len(ids) - 1
        c_arr = np.asarray(counts)
        np.add.at(c_arr, k, 1)
        counts = c_arr.tolist()
        for c in sizes:
            t = np.asarray(totals[c])
            np.add.at(t, k, chunk[c].to_numpy())
            totals[c] = t.tolist()
        last_id, last_frame = vid[-1], frame[-1]
        lo, hi, rows = min(lo, frame.min()), max(hi, frame.max()), rows + len(chunk)
    if not rows:
        raise TracksFileError(f"{_where(path, 2)}: the file has no data rows")
    n = np.maximum(np.asarray(counts, dtype=float), 1.0)
    return _Layout(ids=ids, first_frame=int(lo), last_frame=int(hi), rows=rows,
                   sizes={c: np.asarray(totals[c]) / n for c in sizes})


def _vehicle_blocks(path: Path, columns: tuple[str, ...], id_column: str, chunk_rows: int,
                    progress: Callable[[int], None]) -> Iterator[tuple[int, Any]]:
    """Second pass: (vehicle id, its rows as one DataFrame), in file order, across chunk edges."""
    import pandas as pd

    carry = None
    for _, chunk in _read_csv_chunks(path, columns, chunk_rows):
        if carry is not None:
            chunk = pd.concat([carry, chunk], ignore_index=True)
        vid = chunk[id_column].to_numpy()
        starts = np.flatnonzero(np.concatenate(([True], vid[1:] != vid[:-1])))
        # The last vehicle of a chunk may go on in the next one: keep it back.
        for a, b in zip(starts[:-1], starts[1:]):
            yield int(vid[a]), chunk.iloc[a:b]
        carry = chunk.iloc[starts[-1]:]
        progress(int(starts[-1]))
    if carry is not None and len(carry):
        yield int(carry[id_column].iloc[0]), carry
        progress(len(carry))


class _Writer:
    """The long table of ``Trajectory.to_frame`` written row group by row group to a temporary
    file next to ``out``; ``close`` adds the Trajectory header and moves it into place."""

    def __init__(self, out: Path, header: dict[str, Any]):
        import pyarrow as pa
        import pyarrow.parquet as pq

        self.out = out
        self.target = AtomicTarget(out)
        self.tmp = self.target.tmp
        self.schema = pa.schema([("frame", pa.int64()), ("time", pa.float64()), ("vehicle", pa.int64()),
                                 *[(c, pa.float64()) for c in ("x", "y", "vx", "vy", "heading")],
                                 ("lane", pa.int64()), ("crashed", pa.bool_()), ("kind", pa.string()),
                                 ("is_mission", pa.bool_())],
                                metadata={b"socialdrive.trajectory": json.dumps(header, default=str).encode()})
        self.writer = pq.ParquetWriter(self.tmp, self.schema)
        self.buffer: list[dict[str, np.ndarray]] = []
        self.buffered = 0

    def add(self, columns: dict[str, np.ndarray]) -> None:
        self.buffer.append(columns)
        self.buffered += len(columns["frame"])
        if self.buffered >= CHUNK_ROWS:
            self.flush()

    def flush(self) -> None:
        import pyarrow as pa

        if not self.buffer:
            return
        data = {c: np.concatenate([b[c] for b in self.buffer]) for c in OUTPUT_COLUMNS if c != "kind"}
        n = len(data["frame"])
        arrays = [pa.array(data[c], type=self.schema.field(c).type) if c != "kind" else pa.array(["HV"] * n)
                  for c in OUTPUT_COLUMNS]
        self.writer.write_table(pa.Table.from_arrays(arrays, schema=self.schema))
        self.buffer, self.buffered = [], 0

    def close(self) -> Path:
        self.flush()
        self.writer.close()
        return self.target.commit()

    def abort(self) -> None:
        try:
            self.writer.close()
        finally:
            self.target.discard()


def _columns(frame0: int, dt: float, vehicle: int, frames, x, y, vx, vy, lane) -> dict[str, np.ndarray]:
    n = len(frames)
    f = np.asarray(frames, dtype=np.int64) - frame0
    return {"frame": f, "time": f * dt, "vehicle": np.full(n, vehicle, dtype=np.int64), "x": x, "y": y,
            "vx": vx, "vy": vy, "heading": np.arctan2(vy, vx), "lane": np.asarray(lane, dtype=np.int64),
            "crashed": np.zeros(n, dtype=bool), "is_mission": np.zeros(n, dtype=bool)}


def _progress_bar(total: int, enabled: bool, desc: str):
    from tqdm.auto import tqdm

    return tqdm(total=total, unit="row", unit_scale=True, desc=desc, disable=not enabled, leave=False)


# -- highD -------------------------------------------------------------------------------------
def highd_files(path: str | os.PathLike) -> tuple[Path, Path, Path]:
    """(tracks, tracksMeta, recordingMeta) of a highD recording given as its ``XX_tracks.csv`` or
    a directory holding exactly one ``*_tracks.csv``."""
    path = Path(path)
    if path.is_dir():
        found = sorted(path.glob("*_tracks.csv"))
        if len(found) != 1:
            raise ValueError(f"{str(path)!r} holds {len(found)} highD recordings (*_tracks.csv); "
                             "give the XX_tracks.csv of one")
        path = found[0]
    if not path.name.endswith("_tracks.csv"):
        raise ValueError(f"{path.name!r} is not a highD tracks file (expected XX_tracks.csv)")
    prefix = path.name[: -len("tracks.csv")]
    return path, path.with_name(prefix + "tracksMeta.csv"), path.with_name(prefix + "recordingMeta.csv")


def _read_small(path: Path, columns: tuple[str, ...], optional: tuple[str, ...] = ()):
    """A small CSV (meta files) whole, required columns numeric; optional columns as text."""
    import pandas as pd

    parts = [chunk for _, chunk in _read_csv_chunks(path, columns, CHUNK_ROWS)]
    table = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=list(columns))
    if optional:
        extra = pd.read_csv(path, dtype=str, keep_default_na=False)
        extra.columns = [str(c).strip() for c in extra.columns]
        for column in optional:
            if column in extra.columns:
                table[column] = extra[column].str.strip().to_numpy()
    return table


def _prepare_highd(path, chunk_rows: int):
    tracks, tracks_meta, recording_meta = highd_files(path)
    rec = _read_small(recording_meta, HIGHD_RECORDING_COLUMNS)
    if len(rec) == 0:
        raise TracksFileError(f"{_where(recording_meta, 2, 'frameRate')}: no recording row")
    frame_rate = float(rec["frameRate"].iloc[0])
    if not frame_rate > 0:
        raise TracksFileError(f"{_where(recording_meta, 2, 'frameRate')}: frame rate {frame_rate:g} must be > 0 Hz")
    meta = _read_small(tracks_meta, HIGHD_META_COLUMNS, optional=("class",))
    direction_of = {}
    for i, (vid, direction) in enumerate(zip(meta["id"].to_numpy(), meta["drivingDirection"].to_numpy())):
        if direction not in (1, 2):
            raise TracksFileError(f"{_where(tracks_meta, i + 2, 'drivingDirection')}: {direction:g} is not 1 (-x) or 2 (+x)")
        direction_of[int(vid)] = int(direction)
    class_of = dict(zip(meta["id"].astype(int), meta["class"])) if "class" in meta else {}
    layout = _scan(tracks, "id", "frame", chunk_rows, sizes=("width", "height"))
    missing = [v for v in layout.ids if v not in direction_of]
    if missing:
        raise TracksFileError(f"{_where(tracks_meta, None, 'id')}: vehicle {missing[0]} of {tracks.name} has no row")
    dt = 1.0 / frame_rate
    index = {v: k for k, v in enumerate(layout.ids)}

    def convert(writer: _Writer, update) -> None:
        for vid, block in _vehicle_blocks(tracks, HIGHD_TRACK_COLUMNS, "id", chunk_rows, update):
            sign = -1.0 if direction_of[vid] == 1 else 1.0
            w, h = block["width"].to_numpy(), block["height"].to_numpy()
            # Centre of the box, turned by 180 degrees for the vehicles driving towards -x.
            x = sign * (block["x"].to_numpy() + w / 2.0)
            y = sign * (block["y"].to_numpy() + h / 2.0)
            writer.add(_columns(layout.first_frame, dt, index[vid], block["frame"].to_numpy(), x, y,
                                sign * block["xVelocity"].to_numpy(), sign * block["yVelocity"].to_numpy(),
                                block["laneId"].to_numpy()))

    info = {"dt": dt, "files": [tracks.name, tracks_meta.name, recording_meta.name], "name": tracks.name,
            "length": layout.sizes["width"], "width": layout.sizes["height"],
            "direction": ["-x" if direction_of[v] == 1 else "+x" for v in layout.ids],
            "vehicle_class": [str(class_of.get(v, "")) for v in layout.ids]}
    return layout, info, convert


# -- NGSIM -------------------------------------------------------------------------------------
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


def _prepare_ngsim(path, chunk_rows: int):
    path = Path(path)
    layout = _scan(path, "Vehicle_ID", "Frame_ID", chunk_rows, sizes=("v_Length", "v_Width"))
    dt = 1.0 / NGSIM_FRAME_RATE
    index = {v: k for k, v in enumerate(layout.ids)}
    length = layout.sizes["v_Length"] * FEET

    def convert(writer: _Writer, update) -> None:
        for vid, block in _vehicle_blocks(path, NGSIM_COLUMNS, "Vehicle_ID", chunk_rows, update):
            k = index[vid]
            frames = block["Frame_ID"].to_numpy()
            # Local_Y is the front bumper: the centre lies half a length behind it.
            x = smooth_positions(block["Local_Y"].to_numpy() * FEET, dt) - length[k] / 2.0
            y = smooth_positions(block["Local_X"].to_numpy() * FEET, dt)
            writer.add(_columns(layout.first_frame, dt, k, frames, x, y, _derivative(x, frames, dt),
                                _derivative(y, frames, dt), block["Lane_ID"].to_numpy()))

    info = {"dt": dt, "files": [path.name], "name": path.name, "length": length,
            "width": layout.sizes["v_Width"] * FEET, "direction": ["+x"] * len(index),
            "vehicle_class": [""] * len(index)}
    return layout, info, convert


_PREPARE = {"highd": _prepare_highd, "ngsim": _prepare_ngsim}


def import_tracks(path: str | os.PathLike, format: str, out: str | os.PathLike, *, progress: bool = True,
                  chunk_rows: int = CHUNK_ROWS) -> dict[str, Any]:
    """Convert a recording to a ``traffic.Trajectory`` Parquet file (module docstring).

    Parameters
    ----------
    path : the highD ``XX_tracks.csv`` (or its directory) or the NGSIM CSV.
    format : "highd" or "ngsim".
    out : the Parquet file to write (replaced atomically; untouched when the input is malformed).
    progress : show a tqdm progress bar over the rows.
    chunk_rows : rows read at a time.

    Returns ``{"out", "format", "vehicles", "frames", "rows", "dt", "seconds"}``.
    """
    if format not in FORMATS:
        raise ValueError(f"format={format!r}; accepted: {', '.join(FORMATS)}")
    if int(chunk_rows) < 1:
        raise ValueError(f"chunk_rows={chunk_rows!r} must be >= 1")
    start = time.perf_counter()
    out = Path(out)
    layout, info, convert = _PREPARE[format](path, int(chunk_rows))
    n_frames = layout.last_frame - layout.first_frame + 1
    n = len(layout.ids)
    header = {"n_frames": n_frames, "n_vehicles": n, "dt": info["dt"], "kind": ["HV"] * n,
              "is_mission": [False] * n, "mission_status": "none",
              "meta": {"source": {"format": format, "files": info["files"], "first_frame": layout.first_frame,
                                  "frame_rate": 1.0 / info["dt"]},
                       "vehicle_id": layout.ids, "length": np.round(info["length"], 4).tolist(),
                       "width": np.round(info["width"], 4).tolist(), "direction": info["direction"],
                       "vehicle_class": info["vehicle_class"],
                       "position": "vehicle centre [m]; every direction normalised to drive towards +x"}}
    writer = _Writer(out, header)
    bar = _progress_bar(layout.rows, progress, f"import {info['name']}")
    try:
        convert(writer, bar.update)
        writer.close()
    except BaseException:
        writer.abort()
        raise
    finally:
        bar.close()
    return {"out": str(out), "format": format, "vehicles": n, "frames": n_frames, "rows": layout.rows,
            "dt": info["dt"], "seconds": time.perf_counter() - start}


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
