"""A cell on a Ray worker, with no filesystem shared with the driver.

The driver (``reports.runner``) reads what a cell needs into bytes: for a training the run folder
so far (a checkpoint to resume from) and the ``init_from`` run's network; for an evaluation the
trained run's files (not its training checkpoint) and the presets file. ``run_cell`` lays them out
in a temporary directory of the worker, mirroring the results folder (``runs/KEY/``,
``evals/KEY.*``, ``inputs/``), runs the cell there through the backend, and returns the files it
wrote as ``{relative path: bytes}`` through the object store. Only the driver writes the results
folder (``store``), each file atomically and the cell's marker last, so a cell lost half-way
leaves nothing behind. The temporary directory goes with the task.

The default backend, ``JobBackend``, runs the typed job of ``reports.jobs`` in the worker process
through marl's API: the code comes from the socialdrive installed on the worker (or Ray's
``runtime_env``), never from the driver's checkout. Ray starts a fresh worker process for each
cell (``max_calls=1``), which keeps the isolation a process per cell gives the local pool.
"""

from __future__ import annotations

import dataclasses
import os
import socket
import sys
import tempfile
from pathlib import Path
from typing import Any, Mapping

from socialdrive.traffic.atomic import atomic_write
from socialdrive.traffic.presets import write_json_atomic

from .cli_backend import CLIBackend
from .jobs import run_job
from .specs import EvalSpec, TrainSpec

#: run-folder files an evaluation does not need (the training's resume state, tensorboard)
NOT_FOR_EVALUATION = ("checkpoint.pt", "tb")


def read_tree(root: Path, prefix: str, skip: tuple[str, ...] = ()) -> dict[str, bytes]:
    """Every file under ``root`` as ``{prefix/relative path: bytes}`` (none when it is absent)."""
    out: dict[str, bytes] = {}
    if not root.is_dir():
        return out
    for path in sorted(root.rglob("*")):
        rel = path.relative_to(root)
        if not path.is_file() or rel.parts[0] in skip or ".tmp" in path.name:
            continue
        out[f"{prefix}/{rel.as_posix()}"] = path.read_bytes()
    return out


def _unpack(files: Mapping[str, bytes], root: Path) -> None:
    for rel, data in files.items():
        path = root / rel
        if root.resolve() not in path.resolve().parents:  # a cell's own paths only
            raise ValueError(f"refusing to write {rel!r} outside the cell's directory")
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)


def _limit_threads(threads: int) -> None:
    """Torch's and BLAS's threads: the task's CPUs (1 by default, as in the local pool). A fresh
    worker has not loaded torch yet, so the variables suffice; importing torch here only to set
    them would cost seconds per cell."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = str(threads)
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(threads)


class JobBackend:
    """Runs each cell's ``reports.jobs`` job in this process (a Ray worker's) through marl's API;
    the job is the one ``CLIBackend`` would write, on the worker's paths."""

    @staticmethod
    def _log(path: Path, job) -> Any:
        def log(message: str) -> None:
            with open(path, "a") as fh:
                fh.write(f"{message}\n")

        # where it ran, as the local pool's log starts with the command it ran
        log(f"# reports.jobs {job.kind} in a Ray worker (host {socket.gethostname()}, pid {os.getpid()})")
        return log

    def train(self, spec: TrainSpec, run_dir: Path, init_dir: Path | None) -> None:
        run_dir.mkdir(parents=True, exist_ok=True)
        job = CLIBackend.train_job(spec, run_dir, init_dir)
        run_job(job, log=self._log(run_dir / "train.log", job))

    def evaluate(self, spec: EvalSpec, run_dir: Path, log: Path) -> dict[str, Any]:
        log.parent.mkdir(parents=True, exist_ok=True)
        job = CLIBackend.eval_job(spec, run_dir, log)
        run_job(job, log=self._log(log, job))
        # the result as the local pool's CLIBackend reads it back (JSON, sorted keys), so evals/KEY.json
        # and the results tables come out the same, column order included
        return CLIBackend.take_result(job)


def run_cell(
    backend: Any,
    kind: str,
    spec: TrainSpec | EvalSpec,
    files: Mapping[str, bytes],
    run_rel: str,
    init_rel: str | None = None,
    eval_rel: str | None = None,
    presets_rel: str | None = None,
    threads: int = 1,
) -> tuple[dict[str, bytes], dict[str, Any] | None]:
    """Run one cell in a temporary directory (module docstring); returns (files written, the
    evaluation's result or None). Paths are relative to that directory."""
    _limit_threads(max(1, int(threads)))
    backend = backend or JobBackend()
    with tempfile.TemporaryDirectory(prefix="socialdrive-cell-") as tmp:
        root = Path(tmp)
        _unpack(files, root)
        run_dir = root / run_rel
        if kind == "train":
            run_dir.mkdir(parents=True, exist_ok=True)
            backend.train(spec, run_dir, root / init_rel if init_rel else None)
            return read_tree(run_dir, run_rel), None
        if presets_rel:  # the same content, so the same evaluation key, at the worker's path
            spec = dataclasses.replace(spec, presets=str(root / presets_rel))
        log = root / eval_rel
        log.parent.mkdir(parents=True, exist_ok=True)
        result = backend.evaluate(spec, run_dir, log)
        return read_tree(log.parent, log.parent.relative_to(root).as_posix()), result


def store(out_dir: Path, files: Mapping[str, bytes], marker: tuple[str, dict] | None = None) -> None:
    """Write a cell's returned files under ``out_dir``, each atomically (a temporary name, then a
    rename), and its marker (``report_done.json``, ``evals/KEY.json``) last."""
    root = out_dir.resolve()
    for rel, data in files.items():
        path = out_dir / rel
        if root not in path.resolve().parents:
            raise ValueError(f"a cell returned {rel!r}, outside {str(out_dir)!r}")
        atomic_write(path, data)
    if marker is not None:
        write_json_atomic(marker[1], out_dir / marker[0])
