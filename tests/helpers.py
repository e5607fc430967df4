"""What several test modules share: the command line run in this process (``run_cli``) or in a
fresh one (``SOCIALDRIVE``, ``checkout_env``, ``start_quiet``, ``wait_until``, ``run_python``), a
smoke-profile ``train`` command line, the scripted-leader case of the IDM fits, and the base of the
fake runner backends: a record of the calls (thread-safe, picklable for Ray workers), a run folder
with the spec's settings as its config, and an ``evaluate --json`` object from a crash count and a
DT (each test module derives its numbers from the cell)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from socialdrive.cli import main
from socialdrive.reports import stats

#: ``socialdrive`` in a fresh process of this interpreter (the tests that kill or time a command).
SOCIALDRIVE = (sys.executable, "-m", "socialdrive")
#: The start of most ``simulate`` command lines in the tests: the merge road, aggressive HVs.
SIMULATE_MERGE = ("simulate", "--scenario", "merge", "--behavior", "aggressive")
#: What the tiny training runs share (each module adds its envs, episodes, checkpoints and backend):
#: 2 AVs among 4 HVs for 4 s, a 32 x 8 grid of 3 frames, a small batch and buffer, one pre-fill
#: episode, no checkpoint by the clock.
TINY_TRAIN = (
    "n_avs=2",
    "n_hvs=4",
    "duration=4",
    "prefill_episodes=1",
    "batch_size=8",
    "buffer_size=300",
    "grid_w=32",
    "grid_h=8",
    "frames=3",
    "checkpoint_seconds=1000",
)
#: The checkout (the folder above tests/).
REPO_ROOT = Path(__file__).resolve().parents[1]


def run_cli(capsys, *argv) -> tuple[int, str, str]:
    """``socialdrive ARGV...`` in this process: (exit status, stdout, stderr)."""
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def set_flags(settings: Iterable[str]) -> list[str]:
    """``--set KEY=VALUE`` for each of ``settings``."""
    return [arg for kv in settings for arg in ("--set", kv)]


def smoke_train_argv(out, *settings: str) -> list[str]:
    """``train --profile smoke --set SETTING... --out OUT --no-progress`` (without ``socialdrive``)."""
    return ["train", "--profile", "smoke", *set_flags(settings), "--out", str(out), "--no-progress"]


def checkout_env(**extra: str) -> dict[str, str]:
    """This process's environment with the checkout on ``PYTHONPATH`` (and ``extra``), for a command
    in a fresh process."""
    return {**os.environ, "PYTHONPATH": str(REPO_ROOT), **extra}


def start_quiet(cmd, **kwargs) -> subprocess.Popen:
    """``cmd`` started in a session of its own (``os.killpg(proc.pid, ...)`` reaches its children),
    its output discarded; ``kwargs`` go to ``subprocess.Popen`` (``cwd``, ``env``)."""
    return subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, **kwargs)


def wait_until(done: Callable[[], object], deadline: float, poll: float) -> None:
    """Polls ``done()`` every ``poll`` seconds until it is true or ``time.monotonic()`` passes ``deadline``
    (the caller asserts what it needs afterwards)."""
    while not done() and time.monotonic() < deadline:
        time.sleep(poll)


def assert_files(folder, *names: str) -> None:
    """Each of ``names`` (paths relative to ``folder``) is a file there."""
    for name in names:
        assert (Path(folder) / name).is_file(), name


def run_python(code: str, cwd) -> str:
    """``python -c CODE`` in a fresh interpreter in ``cwd``; asserts it succeeds and returns its stdout."""
    out = subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout


def scripted_leader_case(preset: str, draw: int, trapezoid: bool, dt: float = 0.1):
    """The controlled case of experiments/tracks_recovery/interval_coverage.py: the paper's
    ``preset`` behind a 40-s scripted leader (its speeds from draw 5; its positions summed from them
    by the trapezoid rule, or by left rectangles), then 0.1 m noise on both vehicles' positions
    (draw 1000 + ``draw``). Returns (the preset, the leader's true speed, the noisy leader and
    follower positions)."""
    from socialdrive.calibration.idm_fit import simulate_gap
    from socialdrive.calibration.synthetic import leader_speed
    from socialdrive.traffic import presets

    v_l = leader_speed(40.0, dt, np.random.default_rng(5))
    steps = 0.5 * (v_l[:-1] + v_l[1:]) if trapezoid else v_l[:-1]
    x_l = 60.0 + np.concatenate(([0.0], np.cumsum(steps) * dt))
    truth = presets.paper()[preset]
    gap = simulate_gap(truth, x_l, v_l, x0=0.0, v0=v_l[0], dt=dt, length=5.0)
    rng = np.random.default_rng(1000 + draw)
    nl = x_l + 0.1 * rng.standard_normal(len(x_l))
    nf = x_l - gap - 5.0 + rng.normal(0, 0.1, len(x_l))
    return truth, v_l, nl, nf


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
        return evaluate_json(n, k, dt, stats.wilson, **extra)


def evaluate_json(n: int, k: int, dt: float, wilson: Callable[[int, int], tuple[float, float]], **extra) -> dict:
    """``RecordingBackend.result`` with the rates' intervals from ``wilson`` (a Ray worker's backend
    passes ``traffic.metrics.wilson_interval``, which does not import scipy). It names no global of
    this module, so that a worker unpickling it by value imports nothing more."""
    return {
        "episodes": n,
        "crash_rate": k / n,
        "crash_rate_ci": list(wilson(k, n)),
        "mission_failure_rate": k / n,
        "mission_failure_rate_ci": list(wilson(k, n)),
        "mission_completed_rate": (n - k) / n,
        "mission_completed_rate_ci": list(wilson(n - k, n)),
        "distance_travelled_av": dt,
        "distance_travelled_av_ci": [dt - 5, dt + 5],
        "distance_travelled_all": dt,
        "distance_travelled_all_ci": [dt - 5, dt + 5],
        **extra,
    }
