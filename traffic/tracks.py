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

The code: ``tracks_io`` (shared reading, writing and checks), ``tracks_ngsim`` and ``tracks_highd``
(one format each); every name meant for users is importable from here (the other public names of
``tracks_io``, ``where``, ``column``, ``check_counts`` ..., are what the two readers share).

>>> import_tracks("trajectories.csv", "csv", "tracks.parquet")
Traceback (most recent call last):
ValueError: format='csv'; accepted: highd, ngsim
>>> import_tracks("trajectories.csv", "ngsim", "tracks.parquet", location="i-80")  # doctest: +SKIP
{'vehicles': 5678, 'frames': 31000, 'rows': 4400000, 'dt': 0.1, ...}
>>> list_tracks("trajectories.csv")["locations"]["i-80"]["periods"][1]["vehicles"]  # doctest: +SKIP
2052
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Sequence

from .tracks_highd import highd_files, import_highd, lane_markings, list_highd  # noqa: F401
from .tracks_io import (
    BLOCK_GAP,
    CHUNK_ROWS,
    FEET,
    FORMATS,
    HIGHD_META_REQUIRED,  # noqa: F401
    HIGHD_RECORDING_REQUIRED,
    HIGHD_REQUIRED,
    NGSIM_DIRECTIONS,
    NGSIM_FRAME_RATE,
    NGSIM_OPTIONAL,
    NGSIM_REQUIRED,
    NGSIM_SMOOTHING,
    NGSIM_TIME_ZONES,
    OUTPUT_COLUMNS,
    PARTIAL,
    PERIOD_TOLERANCE,
    ROW_GROUP,
    SPELLING,
    TracksFileError,
    canonical_name,
    match_columns,
    read_columns,
    read_header,
    run_starts,
    smooth_positions,
)
from .tracks_ngsim import import_ngsim, list_ngsim, recording_periods  # noqa: F401

#: the names for users, importable from here wherever they are defined (``tracks_io``: shared reading,
#: writing and checks; ``tracks_ngsim``, ``tracks_highd``: one format each)
__all__ = [
    "BLOCK_GAP",
    "CHUNK_ROWS",
    "FEET",
    "FORMATS",
    "HIGHD_META_REQUIRED",
    "HIGHD_RECORDING_REQUIRED",
    "HIGHD_REQUIRED",
    "NGSIM_DIRECTIONS",
    "NGSIM_FRAME_RATE",
    "NGSIM_OPTIONAL",
    "NGSIM_REQUIRED",
    "NGSIM_SMOOTHING",
    "NGSIM_TIME_ZONES",
    "OUTPUT_COLUMNS",
    "PARTIAL",
    "PERIOD_TOLERANCE",
    "ROW_GROUP",
    "SPELLING",
    "TracksFileError",
    "canonical_name",
    "detect_format",
    "highd_files",
    "import_highd",
    "import_ngsim",
    "import_tracks",
    "lane_markings",
    "list_highd",
    "list_ngsim",
    "list_tracks",
    "match_columns",
    "read_columns",
    "read_header",
    "read_tracks",
    "recording_periods",
    "run_starts",
    "smooth_positions",
]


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
    raise ValueError(
        f"{p.name}: cannot tell the format (no Vehicle_ID column and not a highD XX_tracks.csv); "
        f"give --format ({', '.join(FORMATS)})"
    )


def import_tracks(
    path,
    format: str | None,
    out,
    *,
    progress: bool = True,
    location: Sequence[str] | None = None,
    period: Sequence[int] | None = None,
    partial: str = "error",
    chunk_rows: int | None = None,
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
    if chunk_rows is not None and int(chunk_rows) < 1:
        raise ValueError(f"chunk_rows={chunk_rows!r} must be >= 1")
    format, item = _resolve(path, format, "import")
    if format == "highd":
        if location or period:
            raise ValueError("--location and --period select parts of an NGSIM file; a highD import is one recording")
        return import_highd(path, out, partial=partial, progress=progress)
    return import_ngsim(item, out, location=location, period=period, partial=partial, progress=progress)


def list_tracks(path, format: str | None = None) -> dict[str, Any]:
    """What a recording holds, without converting it (:func:`list_ngsim`, :func:`list_highd`)."""
    format, item = _resolve(path, format, "listing")
    return list_highd(path) if format == "highd" else list_ngsim(item)


def _resolve(path, format: str | None, what: str):
    """(format, the one NGSIM file or None for highD): the format told from the file when None,
    checked against ``FORMATS``; an NGSIM import or listing reads exactly one CSV."""
    if format is None:
        format = detect_format(path)
    if format not in FORMATS:
        raise ValueError(f"format={format!r}; accepted: {', '.join(FORMATS)}")
    if format == "highd":
        return format, None
    items = [path] if isinstance(path, (str, os.PathLike)) else list(path)
    if len(items) != 1:
        raise ValueError(f"an NGSIM {what} reads one CSV file, got {len(items)}")
    return format, items[0]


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
        raise ValueError(
            f"{str(path)!r} is not a socialdrive trajectory file (import it with `socialdrive import-tracks`)"
        )
    table = pq.read_table(path, columns=list(columns) if columns else None)
    return table.to_pandas(), json.loads(raw)
