"""Synthetic files in the layout of the official NGSIM export (U.S. DOT data portal), for testing the
importer at full size and on every quirk of the published file. Not recorded data.

The layout: one CSV, 25 columns in the portal's order and spelling (``v_length`` lower case,
``v_Width`` ...), feet and milliseconds, all four locations in one file, rows ordered by time
(the portal sorts by ``Global_Time``, not by vehicle), ``Vehicle_ID`` restarting at 1 and
``Frame_ID`` restarting in every 15-minute period (within a period ``Global_Time = t0 + 100
Frame_ID``), ``Direction`` 1-4 on the arterials (blank on the freeways, as are ``O_Zone`` ...
``Movement``), opposing directions on the same ``Lane_ID`` numbers, and a few exact duplicate rows.

Motion: every vehicle drives along its lane at a speed that wanders smoothly (a sum of two
sinusoids of random phase, clipped at >= 0), entering in order, one per ``headway`` seconds and
lane; southbound / westbound arterial vehicles drive towards -``Local_Y``. Good enough for sizes,
orders and keys; not a traffic model.

>>> import tempfile, pathlib
>>> p = pathlib.Path(tempfile.mkdtemp()) / "export.csv"
>>> info = write_ngsim_export(p, SMALL, seed=0)
>>> info["rows"] > 0 and p.read_text().splitlines()[0].startswith("Vehicle_ID,Frame_ID,Total_Frames")
True
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: The portal's columns in its order, each with the type this module writes: "int", "float",
#: "text" or "blank" (never filled in the rows written here, as on the freeways).
COLUMN_TYPES = {
    "Vehicle_ID": "int",
    "Frame_ID": "int",
    "Total_Frames": "int",
    "Global_Time": "int",
    "Local_X": "float",
    "Local_Y": "float",
    "Global_X": "float",
    "Global_Y": "float",
    "v_length": "float",
    "v_Width": "float",
    "v_Class": "int",
    "v_Vel": "float",
    "v_Acc": "float",
    "Lane_ID": "int",
    "O_Zone": "blank",
    "D_Zone": "blank",
    "Int_ID": "blank",
    "Section_ID": "blank",
    "Direction": "text",
    "Movement": "blank",
    "Preceding": "int",
    "Following": "int",
    "Space_Headway": "float",
    "Time_Headway": "float",
    "Location": "text",
}
COLUMNS = tuple(COLUMN_TYPES)
LANE_WIDTH = 12.0  # [ft]


@dataclass(frozen=True)
class Site:
    """One location of the export: periods (first Global_Time [ms] of each), vehicles per period,
    section length [ft], lanes, the directions recorded (0: blank, the freeways) and speeds [ft/s]."""

    location: str
    starts: tuple[int, ...]
    vehicles: int
    length: float
    lanes: int
    directions: tuple[int, ...] = (0,)
    speed: float = 40.0


#: about the size of the published export: ~11.8 million rows over 10 periods
FULL = (
    Site("us-101", (1118846979700, 1118847879700, 1118848779700), 2240, 2100.0, 5, speed=38.0),
    Site("i-80", (1113433134900, 1113436734900, 1113437634900), 1970, 1650.0, 6, speed=28.0),
    Site("lankershim", (1118935799900, 1118936699900), 1350, 1600.0, 3, (2, 4), speed=30.0),
    Site("peachtree", (1163007899900, 1163019599900), 1120, 2100.0, 2, (2, 4), speed=28.0),
)
#: a few hundred rows, every quirk present
SMALL = (
    Site("us-101", (1118846979700, 1118847879700), 3, 200.0, 2, speed=40.0),
    Site("peachtree", (1163007899900,), 4, 200.0, 1, (2, 4), speed=40.0),
)


def _site_rows(site: Site, period: int, rng) -> dict[str, np.ndarray]:
    """The rows of one period of one site, in vehicle order."""
    t0 = site.starts[period]
    cols: dict[str, list[np.ndarray]] = {c: [] for c in COLUMNS}
    n_dir = len(site.directions)
    for vid in range(1, site.vehicles + 1):
        direction = site.directions[(vid - 1) % n_dir]
        lane = 1 + (vid // n_dir) % site.lanes
        enter = 1 + int(round(((vid - 1) // (n_dir * site.lanes)) * 20 + rng.uniform(0, 10)))  # [frames]
        speed0 = site.speed * rng.uniform(0.6, 1.2)
        # Smoothly wandering speed: enough frames to cross the section.
        k = int(np.ceil(site.length / (0.5 * speed0) / 0.1)) + 2
        t = np.arange(k) * 0.1
        v = speed0 * (1 + 0.3 * np.sin(t / 7 + rng.uniform(0, 6.3)) + 0.15 * np.sin(t / 2.3 + rng.uniform(0, 6.3)))
        v = np.maximum(v, 0.0)
        y = np.concatenate(([0.0], np.cumsum(v[:-1]) * 0.1)) + 20.0
        inside = y <= site.length
        y, v = y[inside], v[inside]
        n = len(y)
        if direction in (3, 4):  # southbound / westbound: towards -Local_Y
            y = site.length + 40.0 - y
        frames = enter + np.arange(n)
        length = float(rng.choice([14.5, 15.0, 16.0, 17.5, 45.0], p=[0.3, 0.3, 0.2, 0.15, 0.05]))
        cols["Vehicle_ID"].append(np.full(n, vid))
        cols["Frame_ID"].append(frames)
        cols["Total_Frames"].append(np.full(n, n))
        cols["Global_Time"].append(t0 + 100 * frames)
        cols["Local_X"].append(np.round(LANE_WIDTH * (lane - 0.5) + rng.normal(0, 0.3, n), 3))
        cols["Local_Y"].append(np.round(y, 3))
        cols["Global_X"].append(np.round(6042800.0 + y * 0.3, 3))
        cols["Global_Y"].append(np.round(2133000.0 + y * 0.95, 3))
        cols["v_length"].append(np.full(n, length))
        cols["v_Width"].append(np.full(n, 6.0 if length < 40 else 8.5))
        cols["v_Class"].append(np.full(n, 2 if length < 40 else 3))
        cols["v_Vel"].append(np.round(v + rng.normal(0, 1.0, n), 2))
        cols["v_Acc"].append(np.round(np.gradient(v, 0.1), 2) if n > 1 else np.zeros(n))
        cols["Lane_ID"].append(np.full(n, lane))
        cols["Direction"].append(np.full(n, direction))
        # the neighbour columns the portal fills (not used by the importer): plausible values
        cols["Preceding"].append(np.full(n, max(vid - n_dir * site.lanes, 0), dtype=np.int64))
        cols["Following"].append(np.full(n, vid + n_dir * site.lanes, dtype=np.int64))
        space = np.round(rng.uniform(20.0, 120.0, n), 2)
        cols["Space_Headway"].append(space)
        cols["Time_Headway"].append(np.round(np.minimum(space / np.maximum(v, 0.1), 9999.99), 2))
    out = {c: np.concatenate(v) for c, v in cols.items() if v}
    out["Location"] = np.full(len(out["Vehicle_ID"]), site.location, dtype=object)
    return out


def write_ngsim_export(path, sites=SMALL, seed: int = 0, duplicates: int = 2) -> dict:
    """Write ``sites`` as one CSV in the portal's layout, rows ordered by ``Global_Time`` (then by
    ``Vehicle_ID``), with ``duplicates`` exact duplicate rows per period. Returns ``{"rows",
    "vehicles", "periods"}``."""
    import pyarrow as pa
    import pyarrow.csv as pcsv

    rng = np.random.default_rng(seed)
    path = Path(path)
    rows = vehicles = periods = 0
    blank = tuple(c for c, kind in COLUMN_TYPES.items() if kind == "blank")
    arrow_types = {"int": pa.int64(), "float": pa.float64(), "text": pa.string(), "blank": pa.string()}
    schema = pa.schema([(c, arrow_types[kind]) for c, kind in COLUMN_TYPES.items()])
    with open(path, "wb") as f:
        f.write((",".join(COLUMNS) + "\n").encode())  # the portal's header is not quoted
        writer = pcsv.CSVWriter(f, schema, write_options=pcsv.WriteOptions(include_header=False, quoting_style="none"))
        for site in sites:
            for p in range(len(site.starts)):
                data = _site_rows(site, p, rng)
                n = len(data["Vehicle_ID"])
                # every row once, a few twice; then ordered by time as the portal orders them
                index = np.concatenate([np.arange(n), rng.choice(n, size=min(duplicates, n), replace=False)])
                index = index[np.lexsort((data["Vehicle_ID"][index], data["Global_Time"][index]))]
                arrays = []
                for c in COLUMNS:
                    if c in blank:
                        arrays.append(pa.nulls(len(index), type=pa.string()))
                    elif c == "Direction":
                        d = data[c][index]
                        arrays.append(
                            pa.array(np.where(d == 0, None, d.astype(int).astype(str)).tolist(), type=pa.string())
                        )
                    elif c == "Location":
                        arrays.append(pa.array(data[c][index].tolist(), type=pa.string()))
                    else:
                        arrays.append(pa.array(data[c][index], type=schema.field(c).type))
                writer.write_table(pa.Table.from_arrays(arrays, schema=schema))
                rows += len(index)
                vehicles += site.vehicles
                periods += 1
        writer.close()
    return {"rows": rows, "vehicles": vehicles, "periods": periods}


#: I-80, 4:00-4:15 pm period of 13 April 2005: Global_Time = this + 100 Frame_ID [ms]
I80_1600_OFFSET = 1113433134900
FEET = 0.3048


def pairs_to_layout(pairs, path, offset: int = I80_1600_OFFSET, location: str = "i-80", seed: int | None = 0) -> dict:
    """Leader-follower pairs (the columns of ``tests/data/ngsim_i80_pairs.parquet``: metres, one
    row per follower and frame with its leader's position) written as an NGSIM CSV in the portal's
    layout: one row per vehicle and frame (a vehicle in several pairs once; a vehicle seen only as a
    leader takes its follower's ``Local_X`` and lane), feet, ``Total_Frames`` = its rows here,
    ``Global_Time = offset + 100 Frame_ID``, rows shuffled (``seed``; None keeps vehicle order).
    The recorded values are unchanged apart from the unit; the columns the pairs do not hold are
    blank. Returns ``{"rows", "vehicles"}``."""
    import pandas as pd

    # each column of a vehicle's row from the pair's columns, as follower and as leader (a number:
    # that value); ``role`` orders a follower's own row before its row as somebody's leader
    sources = {
        "Vehicle_ID": ("vehicle_id", "preceding"),
        "Frame_ID": ("frame_id", "frame_id"),
        "Local_X": ("local_x", "local_x"),
        "Local_Y": ("local_y", "preceding_local_y"),
        "v_length": ("v_length", "preceding_length"),
        "v_Width": ("v_width", "preceding_width"),
        "v_Vel": ("v_vel", "preceding_vel"),
        "Lane_ID": ("lane_id", "lane_id"),
        "Preceding": ("preceding", 0),
        "role": (0, 1),
    }
    follower, leader = (
        pd.DataFrame({c: pairs[src[k]] if isinstance(src[k], str) else src[k] for c, src in sources.items()})
        for k in (0, 1)
    )
    rows = pd.concat([follower, leader], ignore_index=True).sort_values(["Vehicle_ID", "Frame_ID", "role"])
    rows = rows.drop_duplicates(["Vehicle_ID", "Frame_ID"], keep="first")  # a follower's own row wins
    rows["Total_Frames"] = rows.groupby("Vehicle_ID")["Frame_ID"].transform("size")
    rows["Global_Time"] = offset + 100 * rows["Frame_ID"].astype("int64")
    for c in ("Local_X", "Local_Y", "v_length", "v_Width", "v_Vel"):
        rows[c] = (rows[c] / FEET).round(3)
    out = pd.DataFrame({c: rows[c] if c in rows.columns else "" for c in COLUMNS})
    out["Location"] = location
    if seed is not None:
        out = out.sample(frac=1.0, random_state=seed)
    out.to_csv(path, index=False)
    return {"rows": int(len(out)), "vehicles": int(out["Vehicle_ID"].nunique())}
