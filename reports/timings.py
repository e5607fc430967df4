"""Wall time of each invocation of a resumable command, kept in ``OUT/timings.json``."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

from socialdrive.traffic.presets import write_json_atomic


class Timings:
    """This invocation's entry in ``timings.json``, rewritten every ``every`` seconds while it runs,
    so an interrupted (even ``kill -9``) invocation still counts its wall time, to within ``every``."""

    def __init__(self, path: Path, entry: dict, t0: float, every: float = 30.0):
        self.path, self.t0 = path, t0
        self.entry = {**entry, "started": time.strftime("%Y-%m-%dT%H:%M:%S"), "wall_s": 0.0, "finished": None}
        doc = self._read()
        self.index = len(doc["invocations"])
        self.lock = threading.Lock()
        self._write()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._tick, args=(every,), daemon=True)
        self.thread.start()

    def _read(self) -> dict:
        try:
            return json.loads(self.path.read_text())
        except (FileNotFoundError, json.JSONDecodeError):
            return {"invocations": []}

    def _write(self) -> dict:
        with self.lock:
            doc = self._read()
            inv = doc["invocations"]
            self.entry["wall_s"] = round(time.time() - self.t0, 1)
            if self.index < len(inv):
                inv[self.index] = self.entry
            else:
                inv.append(self.entry)
            doc["total_wall_s"] = round(sum(float(i.get("wall_s") or 0.0) for i in inv), 1)
            write_json_atomic(doc, self.path)
            return doc

    def _tick(self, every: float) -> None:
        while not self.stop.wait(every):
            self._write()

    def finish(self, counts: dict) -> dict:
        self.stop.set()
        self.entry.update(counts, finished=time.strftime("%Y-%m-%dT%H:%M:%S"))
        return self._write()
