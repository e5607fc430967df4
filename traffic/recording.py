"""Recording one episode slot of a ``TrafficState`` stream into a ``Trajectory``."""

from __future__ import annotations

from typing import Any

import numpy as np

from .state import TrafficState
from .trajectory import Trajectory


class Recorder:
    """Accumulates the snapshots of one episode slot and builds its ``Trajectory``.

    ``add(state)`` appends frame ``state`` (slot ``slot`` of the batch); absent vehicles are
    stored as NaN (lane -1), so lane changes are counted from changes of ``lane`` between present
    frames by ``traffic.metrics``. ``build()`` returns the Trajectory with the mission status of
    the last frame: ``"success"`` once ``mission_done``, ``"failed"`` when the mission vehicle
    crashed or, with ``final=True``, when the episode ended unresolved; ``"running"`` otherwise.

    >>> rec = Recorder(dt=1.0)
    >>> len(rec)
    0
    """

    def __init__(self, dt: float, slot: int = 0, meta: dict[str, Any] | None = None):
        if not dt > 0:
            raise ValueError(f"dt={dt!r} must be > 0 s")
        self.dt = float(dt)
        self.slot = int(slot)
        self.meta = dict(meta or {})
        self.clear()

    def clear(self) -> None:
        self._frames: dict[str, list[np.ndarray]] = {
            k: [] for k in ("x", "y", "vx", "vy", "heading", "lane", "crashed")
        }
        self._kind = None
        self._is_mission = None
        self._mission_done = False
        self._mission_crashed = False
        self._episode = None
        self._decision_time = float("nan")

    def __len__(self) -> int:
        return len(self._frames["x"])

    def add(self, state: TrafficState) -> None:
        b = self.slot
        present = np.asarray(state.present[b], dtype=bool)
        if self._kind is None:
            self._kind = np.where(state.is_av, "AV", "HV").astype(object)
            self._is_mission = np.asarray(state.is_mission, dtype=bool).copy()
            self._episode = int(state.episode[b])
        for name in ("x", "y", "vx", "vy", "heading"):
            self._frames[name].append(np.where(present, np.asarray(getattr(state, name)[b], dtype=float), np.nan))
        self._frames["lane"].append(np.where(present, np.asarray(state.lane[b], dtype=np.int64), -1))
        self._frames["crashed"].append(np.asarray(state.crashed[b], dtype=bool).copy())
        self._mission_done = bool(state.mission_done[b])
        self._mission_crashed = bool((state.crashed[b] & state.is_mission).any())
        if state.mission_decision_time is not None:
            self._decision_time = float(state.mission_decision_time[b])

    def mission_status(self, final: bool = True) -> str:
        if self._is_mission is None or not self._is_mission.any():
            return "none"
        if self._mission_done:
            return "success"
        if self._mission_crashed or final:
            return "failed"
        return "running"

    def build(self, final: bool = True) -> Trajectory:
        if not len(self):
            raise ValueError("Recorder.build: no frames recorded (call add(state) first)")
        arrays = {k: np.stack(v) for k, v in self._frames.items()}
        meta = dict(self.meta)
        if self._episode is not None:
            meta.setdefault("episode", self._episode)
        meta["mission_decision_time"] = self._decision_time
        return Trajectory(
            **arrays,
            kind=self._kind,
            is_mission=self._is_mission,
            dt=self.dt,
            mission_status=self.mission_status(final),
            meta=meta,
        )
