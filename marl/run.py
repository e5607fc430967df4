"""The run folder: resolved config, checkpoints, metrics CSV, TensorBoard logs, learning curve.

Layout of ``RUN/``::

    config.json        the resolved TrainConfig (what `train` was given, after profile + --set)
    checkpoint.pt      the latest training state: networks, optimiser, counters, RNG states
                       (no replay buffer); torch.save of plain tensors/containers, loadable with
                       ``torch.load(..., weights_only=True)``; written atomically (tmp + rename)
    model.pt           the latest online Q-network (or actor-critic) state_dict + its grid key
    metrics.csv        one row per finished training episode
    tb/                TensorBoard event files
    learning_curve.png rolling means of the return, crash rate and distance travelled
    done.json          written when training finished (a rerun of the same command then says so)

Every write goes to a temporary name first and is renamed into place, so a ``kill -9`` leaves
either the previous or the new file, never half of one.
"""

from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import torch

from socialdrive.traffic.atomic import atomic_json, atomic_write
from socialdrive.traffic.checks import read_document

from .config import TrainConfig, config_document, from_dict

CHECKPOINT = "checkpoint.pt"
MODEL = "model.pt"
CONFIG = "config.json"
METRICS = "metrics.csv"
DONE = "done.json"


def atomic_torch_save(obj: Any, path: Path) -> None:
    buf = io.BytesIO()
    torch.save(obj, buf)
    atomic_write(path, buf.getvalue())


class BadCheckpoint(ValueError):
    """A run folder's file that cannot be used (missing, empty, truncated, not JSON, tampered,
    another architecture): a user-facing error naming the file."""


def read_config(run: Path) -> TrainConfig:
    path = Path(run) / CONFIG
    if not path.is_file():
        raise BadCheckpoint(
            f"{str(run)!r} is not a training run folder (no {CONFIG}); give the --out of `socialdrive train`"
        )
    values = read_document(path, "training config", BadCheckpoint)
    if not isinstance(values, dict):
        raise BadCheckpoint(f"{path}: expected a JSON object of training settings, got {type(values).__name__}")
    try:
        return from_dict(values)
    except (TypeError, ValueError) as exc:
        raise BadCheckpoint(f"{path}: not a valid training config ({str(exc).splitlines()[0]})") from None


def load_weights(path: Path, keys: tuple[str, ...] = ()) -> dict:
    """``torch.load(path, weights_only=True)`` onto the CPU, with every way the file can be bad
    reported as one ``BadCheckpoint`` line naming it. ``weights_only`` means a pickle payload that
    would build arbitrary objects is refused, never executed. ``keys``: entries the dict must hold."""
    import pickle
    import zipfile

    path = Path(path)
    if not path.is_file():
        raise BadCheckpoint(f"{path}: no such file (training has not written it yet, or the folder is not a run)")
    if path.stat().st_size == 0:
        raise BadCheckpoint(f"{path}: empty file")
    if not zipfile.is_zipfile(path):  # torch.save writes a zip archive; anything else is not ours
        raise BadCheckpoint(f"{path}: not a PyTorch checkpoint (not a zip archive: truncated, or another format)")
    try:
        blob = torch.load(path, weights_only=True, map_location="cpu")
    except pickle.UnpicklingError:
        raise BadCheckpoint(
            f"{path}: refused to load: it holds objects other than tensors and plain "
            "containers (tampered or not written by socialdrive; nothing was executed)"
        ) from None
    except (RuntimeError, EOFError, zipfile.BadZipFile, OSError, ValueError, KeyError, AttributeError) as exc:
        reason = (str(exc).strip().splitlines() or [type(exc).__name__])[0].split(". ")[0][:120]
        raise BadCheckpoint(f"{path}: not a readable PyTorch checkpoint (truncated or corrupted: {reason})") from None
    missing = [k for k in keys if not isinstance(blob, dict) or k not in blob]
    if missing:
        raise BadCheckpoint(f"{path}: not a socialdrive checkpoint (missing {', '.join(missing)})")
    return blob


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def acquire_lock(run: Path) -> None:
    """One training process per run folder: ``RUN/lock`` holds the owner's pid; a lock left by a
    killed process (pid gone) is taken over."""
    lock = Path(run) / "lock"
    if lock.is_file():
        try:
            pid = int(lock.read_text().strip() or 0)
        except ValueError:
            pid = 0
        if pid and pid != os.getpid() and _pid_alive(pid):
            raise ValueError(f"run folder {str(run)!r} is in use by another training process (pid {pid})")
    atomic_write(lock, f"{os.getpid()}\n".encode())


def release_lock(run: Path) -> None:
    lock = Path(run) / "lock"
    try:
        if lock.read_text().strip() == str(os.getpid()):
            lock.unlink()
    except OSError:
        pass


def prepare(run: Path, cfg: TrainConfig) -> bool:
    """Create the run folder or check it matches ``cfg``; True when a checkpoint exists to resume."""
    run = Path(run)
    run.mkdir(parents=True, exist_ok=True)
    acquire_lock(run)
    path = run / CONFIG
    if path.is_file():
        # Compare resolved configs: JSON lists vs tuples, and fields added since keep their defaults.
        old = from_dict(json.loads(path.read_text())).to_dict()
        new = cfg.to_dict()
        changed = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
        # The budget keys may grow on a resume (train longer); everything else must match.
        changed = [k for k in changed if k not in ("episodes", "checkpoint_episodes", "checkpoint_seconds")]
        if changed:
            raise ValueError(
                f"run folder {str(run)!r} was made with a different config "
                f"({', '.join(f'{k}: {old.get(k)!r} -> {new.get(k)!r}' for k in changed)}); "
                "use a new --out or the same settings"
            )
    atomic_json(config_document(cfg), path, sort_keys=True, default=float)
    return (run / CHECKPOINT).is_file()


def finished_run(run: Path, cfg: TrainConfig, resume: bool, log) -> dict | None:
    """The summary of a run that already trained its ``cfg.learner.episodes`` (its lock released), else None."""
    if not (resume and (run / DONE).is_file()):
        return None
    ck = load_checkpoint(run)
    if int(ck["counters"]["episodes"]) < cfg.learner.episodes:
        return None
    log(f"run {run} is already complete ({int(ck['counters']['episodes'])} episodes); nothing to do")
    release_lock(run)
    return {"resumed": False, "complete": True, **{k: int(v) for k, v in ck["counters"].items()}}


def save_checkpoint(run: Path, state: dict, model_state: dict, cfg: TrainConfig) -> None:
    atomic_torch_save({**state, "grid_key": cfg.grid_key}, Path(run) / CHECKPOINT)
    atomic_torch_save({"state_dict": model_state, "grid_key": cfg.grid_key}, Path(run) / MODEL)


def load_checkpoint(run: Path) -> dict:
    return load_weights(Path(run) / CHECKPOINT, keys=("counters",))


def check_grid(saved: dict, cfg: TrainConfig, source: str) -> None:
    """A ``ValueError`` naming every architecture/grid setting that differs."""
    want = cfg.grid_key
    diff = [k for k in want if k in saved and saved[k] != want[k]]
    if diff:
        raise BadCheckpoint(
            f"checkpoint {source} is of another architecture/grid: "
            + ", ".join(f"{k}={saved[k]!r} (this run: {want[k]!r})" for k in diff)
        )


def load_model(run: Path) -> tuple[dict, TrainConfig]:
    """(state_dict, config) of a run's latest model."""
    run = Path(run)
    cfg = read_config(run)
    path = run / MODEL
    if not path.is_file():
        raise BadCheckpoint(f"{path}: no such file (training has not written a checkpoint yet)")
    blob = load_weights(path, keys=("state_dict", "grid_key"))
    if not isinstance(blob["grid_key"], dict) or not isinstance(blob["state_dict"], dict):
        raise BadCheckpoint(f"{path}: not a socialdrive model (grid_key and state_dict must be dicts)")
    check_grid(blob["grid_key"], cfg, str(path))
    return blob["state_dict"], cfg


def rng_state(rng: np.random.Generator) -> dict:
    s = rng.bit_generator.state
    return {
        "bit_generator": s["bit_generator"],
        "state": str(s["state"]["state"]),
        "inc": str(s["state"]["inc"]),
        "has_uint32": int(s["has_uint32"]),
        "uinteger": int(s["uinteger"]),
    }


def set_rng_state(rng: np.random.Generator, saved: dict) -> None:
    rng.bit_generator.state = {
        "bit_generator": saved["bit_generator"],
        "state": {"state": int(saved["state"]), "inc": int(saved["inc"])},
        "has_uint32": int(saved["has_uint32"]),
        "uinteger": int(saved["uinteger"]),
    }


class MetricsCSV:
    """Append-only CSV of per-episode rows; ``truncate(n)`` drops rows after the n-th (on resume,
    the episodes after the last checkpoint are run again)."""

    def __init__(self, path: Path, columns: list[str]):
        self.path, self.columns = Path(path), columns

    def rows(self) -> list[dict]:
        if not self.path.is_file():
            return []
        with open(self.path, newline="") as fh:
            return list(csv.DictReader(fh))

    def truncate(self, n: int) -> None:
        rows = self.rows()[:n]
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=self.columns, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
        atomic_write(self.path, buf.getvalue().encode())

    def append(self, rows: list[dict]) -> None:
        if not self.path.is_file():
            self.truncate(0)
        with open(self.path, "a", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=self.columns, extrasaction="ignore")
            w.writerows(rows)
            fh.flush()


def plot_learning_curve(run: Path, window: int = 20) -> Path | None:
    """learning_curve.png from metrics.csv: rolling means over ``window`` episodes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = MetricsCSV(Path(run) / METRICS, []).rows()
    if not rows:
        return None
    ep = np.array([float(r["episode"]) for r in rows])
    series = {
        "mean return per AV": "return",
        "crash rate": "crashed",
        "mission failure rate": "mission_failed",
        "distance travelled by AVs [m]": "distance_travelled_av",
    }
    fig, axes = plt.subplots(len(series), 1, figsize=(7, 2.2 * len(series)), sharex=True)
    for ax, (label, key) in zip(axes, series.items()):
        v = np.array([float(r[key]) if r.get(key) not in (None, "", "nan") else np.nan for r in rows])
        w = max(1, min(window, len(v)))
        kernel = np.ones(w) / w
        finite = np.where(np.isnan(v), 0.0, v)
        count = np.convolve(~np.isnan(v), kernel, mode="valid")
        roll = np.convolve(finite, kernel, mode="valid") / np.maximum(count, 1e-9)
        ax.plot(ep, v, ".", alpha=0.25, ms=3)
        ax.plot(ep[w - 1 :], roll, "-")
        ax.set_ylabel(label, fontsize=8)
    axes[-1].set_xlabel(f"training episode (lines: rolling mean over {window})")
    fig.tight_layout()
    out = atomic_write(Path(run) / "learning_curve.png", lambda tmp: fig.savefig(tmp, format="png", dpi=90))
    plt.close(fig)
    return out
