"""Run the cells' trainings and evaluations as worker processes (``python -m socialdrive.reports.jobs``).

The runner hands each cell to a worker as a typed job (``reports.jobs``: a dataclass written as
JSON beside the cell's output); the worker runs it through marl's API and writes the result as a
file. A separate process per cell is the point here: one crash or memory blow-up cannot take the
other cells down, a cell can be killed on its timeout, torch starts with one thread per cell
(``OMP_NUM_THREADS`` must be set before torch loads), and each cell's output lands in its own log.
The job file replays the cell, from any folder: ``python -m socialdrive.reports.jobs OUT/runs/KEY/job.json``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any, Mapping

from .jobs import EvalJob, TrainJob, write_job
from .specs import REPO_ROOT, EvalSpec, TrainSpec


class CLIBackend:
    """Runs each cell's ``reports.jobs`` job in a process of its own (``python -m socialdrive.reports.jobs``).

    ``extra_env`` is added to the environment: by default one BLAS / torch thread per process,
    since the pool itself is the parallelism."""

    def __init__(
        self, python: str | None = None, extra_env: Mapping[str, str] | None = None, timeout: float | None = None
    ):
        self.python = python or sys.executable
        self.extra_env = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", **(extra_env or {})}
        self.timeout = timeout

    def _run(self, job_file: Path, log: Path) -> None:
        env = {**os.environ, **self.extra_env}
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO_ROOT), env.get("PYTHONPATH", "")) if p)
        log.parent.mkdir(parents=True, exist_ok=True)
        # a process per cell, not a call: crash isolation, timeouts, one torch thread (module docstring)
        cmd = [self.python, "-m", "socialdrive.reports.jobs", str(job_file)]
        with open(log, "a") as fh:
            fh.write(f"$ {' '.join(cmd)}\n")
            fh.flush()
            proc = subprocess.run(
                cmd, cwd=str(REPO_ROOT), env=env, stdout=fh, stderr=subprocess.STDOUT, text=True, timeout=self.timeout
            )
        if proc.returncode != 0:
            tail = log.read_text().strip().splitlines()[-1:] or ["(no output)"]
            raise RuntimeError(f"`python -m socialdrive.reports.jobs` exited {proc.returncode}: {tail[0]} (log: {log})")

    @staticmethod
    def train_job(spec: TrainSpec, run_dir: Path, init_dir: Path | None) -> TrainJob:
        return TrainJob(
            run_dir=str(run_dir),
            profile=spec.profile,
            overrides=spec.settings,
            init_from=None if init_dir is None else str(init_dir),
            result_path=str(run_dir / "train_result.json"),
        )

    @staticmethod
    def eval_job(spec: EvalSpec, run_dir: Path, log: Path) -> EvalJob:
        # one row per episode beside the cell's JSON (evals/KEY.parquet): the report's distributions
        return EvalJob(
            run_dir=str(run_dir),
            scenario=spec.scenario,
            behavior=spec.behavior,
            episodes=spec.episodes,
            seed=spec.seed,
            safe_th=spec.safe_th,
            presets=None if spec.presets is None else str(spec.presets),
            options=dict(spec.options),
            result_path=str(log.with_suffix(".result.json")),
            episodes_out=str(log.with_suffix(".parquet")),
        )

    @staticmethod
    def take_result(job: EvalJob) -> dict[str, Any]:
        """The result the job wrote, read back and its file removed (the runner keeps the result in
        evals/KEY.json)."""
        result = Path(job.result_path)
        try:
            return json.loads(result.read_text())
        finally:
            result.unlink(missing_ok=True)

    # The job files beside a cell's output, their paths relative to the results folder OUT of the
    # runner's layout (OUT/runs/KEY, OUT/evals/KEY.log); the runner writes them too for Ray cells.
    @classmethod
    def write_train_job(cls, spec: TrainSpec, run_dir: Path, init_dir: Path | None) -> Path:
        """``runs/KEY/job.json``: the training job of ``spec``."""
        run_dir.mkdir(parents=True, exist_ok=True)
        return write_job(cls.train_job(spec, run_dir, init_dir), run_dir / "job.json", run_dir.parent.parent)

    @classmethod
    def write_eval_job(cls, spec: EvalSpec, run_dir: Path, log: Path) -> tuple[EvalJob, Path]:
        """``evals/KEY.job.json`` (``log`` is ``evals/KEY.log``): the evaluation job of ``spec``, and its file."""
        job = cls.eval_job(spec, run_dir, log)
        return job, write_job(job, log.with_suffix(".job.json"), log.parent.parent)

    def train(self, spec: TrainSpec, run_dir: Path, init_dir: Path | None) -> None:
        self._run(self.write_train_job(spec, run_dir, init_dir), run_dir / "train.log")

    def evaluate(self, spec: EvalSpec, run_dir: Path, log: Path) -> dict[str, Any]:
        job, job_file = self.write_eval_job(spec, run_dir, log)
        self._run(job_file, log)
        return self.take_result(job)
