"""What every simulation records: arrays over (time, vehicle), saved to / loaded from Parquet."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .atomic import atomic_write

KINDS = ("AV", "HV")
MISSION_STATUSES = ("none", "running", "success", "failed")
_FLOAT_FIELDS = ("x", "y", "vx", "vy", "heading")


@dataclass
class Trajectory:
    """One episode's record.

    ``x, y, vx, vy, heading``: (T, N) floats [m, m/s, rad], NaN where a vehicle is absent.
    ``lane``: (T, N) int lane index (-1 where absent). ``crashed``: (T, N) bool, True from the
    frame of a vehicle's crash on. ``kind``: (N,) "AV" or "HV". ``is_mission``: (N,) bool, the
    mission vehicle. ``mission_status``: "none" | "running" | "success" | "failed".
    ``dt``: seconds between frames. ``meta``: free-form provenance (scenario, seed, backend ...).
    """

    x: np.ndarray
    y: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    heading: np.ndarray
    lane: np.ndarray
    crashed: np.ndarray
    kind: np.ndarray
    is_mission: np.ndarray
    dt: float
    mission_status: str = "none"
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        for name in _FLOAT_FIELDS:
            setattr(self, name, np.asarray(getattr(self, name), dtype=float))
        self.lane = np.asarray(self.lane, dtype=np.int64)
        self.crashed = np.asarray(self.crashed, dtype=bool)
        self.kind = np.asarray(self.kind, dtype=object)
        self.is_mission = np.asarray(self.is_mission, dtype=bool)
        shape = self.x.shape
        if len(shape) != 2:
            raise ValueError(f"Trajectory.x must be (T, N), got shape {shape}")
        for name in (*_FLOAT_FIELDS, "lane", "crashed"):
            if getattr(self, name).shape != shape:
                raise ValueError(f"Trajectory.{name} has shape {getattr(self, name).shape}, expected {shape}")
        for name in ("kind", "is_mission"):
            if getattr(self, name).shape != (shape[1],):
                raise ValueError(f"Trajectory.{name} has shape {getattr(self, name).shape}, expected ({shape[1]},)")
        bad = set(self.kind.tolist()) - set(KINDS)
        if bad:
            raise ValueError(f"Trajectory.kind has {sorted(bad)}; accepted: {', '.join(KINDS)}")
        if self.mission_status not in MISSION_STATUSES:
            raise ValueError(f"mission_status={self.mission_status!r}; accepted: {', '.join(MISSION_STATUSES)}")
        if not self.dt > 0:
            raise ValueError(f"dt={self.dt!r} must be > 0 s")
        self.dt = float(self.dt)

    # -- views used by centrality and the metrics --------------------------------------------
    @property
    def n_frames(self) -> int:
        return self.x.shape[0]

    @property
    def n_vehicles(self) -> int:
        return self.x.shape[1]

    @property
    def positions(self) -> np.ndarray:
        """(T, N, 2) positions [m], NaN where absent."""
        return np.stack([self.x, self.y], axis=-1)

    @property
    def speeds(self) -> np.ndarray:
        """(T, N) speeds [m/s], NaN where absent."""
        return np.hypot(self.vx, self.vy)

    @property
    def present(self) -> np.ndarray:
        return ~np.isnan(self.x)

    @property
    def time(self) -> np.ndarray:
        return np.arange(self.n_frames) * self.dt

    # -- Parquet ------------------------------------------------------------------------------
    def to_frame(self):
        """Long format: one row per (frame, vehicle) present."""
        import pandas as pd

        t_idx, v_idx = np.nonzero(self.present)
        data = {"frame": t_idx, "time": t_idx * self.dt, "vehicle": v_idx}
        for name in (*_FLOAT_FIELDS, "lane", "crashed"):
            data[name] = getattr(self, name)[t_idx, v_idx]
        data["kind"] = self.kind[v_idx].astype(str)
        data["is_mission"] = self.is_mission[v_idx]
        return pd.DataFrame(data)

    def save(self, path: str | os.PathLike) -> Path:
        """Write to Parquet atomically; per-episode fields go in the file's metadata."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        table = pa.Table.from_pandas(self.to_frame(), preserve_index=False)
        header = {
            "n_frames": self.n_frames,
            "n_vehicles": self.n_vehicles,
            "dt": self.dt,
            "kind": self.kind.astype(str).tolist(),
            "is_mission": self.is_mission.tolist(),
            "mission_status": self.mission_status,
            "meta": self.meta,
        }
        table = table.replace_schema_metadata(
            {**(table.schema.metadata or {}), b"socialdrive.trajectory": json.dumps(header, default=str).encode()}
        )
        return atomic_write(path, lambda tmp: pq.write_table(table, tmp))

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Trajectory":
        import pyarrow.parquet as pq

        table = pq.read_table(path)
        raw = (table.schema.metadata or {}).get(b"socialdrive.trajectory")
        if raw is None:
            raise ValueError(f"{str(path)!r} is not a socialdrive trajectory file")
        header = json.loads(raw)
        T, N = header["n_frames"], header["n_vehicles"]
        df = table.to_pandas()
        t, v = df["frame"].to_numpy(), df["vehicle"].to_numpy()
        arrays: dict[str, np.ndarray] = {}
        for name in _FLOAT_FIELDS:
            a = np.full((T, N), np.nan)
            a[t, v] = df[name].to_numpy()
            arrays[name] = a
        lane = np.full((T, N), -1, dtype=np.int64)
        lane[t, v] = df["lane"].to_numpy()
        crashed = np.zeros((T, N), dtype=bool)
        crashed[t, v] = df["crashed"].to_numpy()
        return cls(
            **arrays,
            lane=lane,
            crashed=crashed,
            kind=np.array(header["kind"], dtype=object),
            is_mission=np.array(header["is_mission"], dtype=bool),
            dt=header["dt"],
            mission_status=header["mission_status"],
            meta=header.get("meta", {}),
        )
