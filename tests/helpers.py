"""What several test modules share: the command line run in this process (``run_cli``), and the
base of the fake runner backends: a record of the calls (thread-safe, picklable for Ray workers),
a run folder with the spec's settings as its config, and an ``evaluate --json`` object from a
crash count and a DT (each test module derives its numbers from the cell)."""

from __future__ import annotations

import json
import sys
import threading

from socialdrive.cli import main
from socialdrive.reports import stats

#: ``socialdrive`` in a fresh process of this interpreter (the tests that kill or time a command).
SOCIALDRIVE = (sys.executable, "-m", "socialdrive")
#: The start of most ``simulate`` command lines in the tests: the merge road, aggressive HVs.
SIMULATE_MERGE = ("simulate", "--scenario", "merge", "--behavior", "aggressive")


def run_cli(capsys, *argv) -> tuple[int, str, str]:
    """``socialdrive ARGV...`` in this process: (exit status, stdout, stderr)."""
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


class RecordingBackend:
    """``train`` / ``evaluate`` calls recorded as (kind, key) in ``calls``."""

    def __init__(self):
        self.calls: list[tuple[str, str]] = []
        self.lock = threading.Lock()

    def __getstate__(self):  # picklable for Ray workers (the lock stays behind)
        return {k: v for k, v in self.__dict__.items() if k != "lock"}

    def __setstate__(self, state):
        self.__dict__.update(state, lock=threading.Lock())

    def record(self, kind: str, key: str) -> None:
        with self.lock:
            self.calls.append((kind, key))

    @staticmethod
    def write_config(spec, run_dir) -> None:
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / "config.json").write_text(json.dumps(spec.settings))

    @staticmethod
    def result(n: int, k: int, dt: float, **extra) -> dict:
        """``evaluate --json`` of ``n`` episodes, ``k`` of them with a crash (also counted as
        mission failures; the others completed), DT ``dt`` +- 5 m."""
        return {
            "episodes": n,
            "crash_rate": k / n,
            "crash_rate_ci": list(stats.wilson(k, n)),
            "mission_failure_rate": k / n,
            "mission_failure_rate_ci": list(stats.wilson(k, n)),
            "mission_completed_rate": (n - k) / n,
            "mission_completed_rate_ci": list(stats.wilson(n - k, n)),
            "distance_travelled_av": dt,
            "distance_travelled_av_ci": [dt - 5, dt + 5],
            "distance_travelled_all": dt,
            "distance_travelled_all_ci": [dt - 5, dt + 5],
            **extra,
        }
