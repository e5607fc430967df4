"""Run the cells' trainings and evaluations as ``python -m socialdrive train|evaluate`` processes.

A separate process per cell is the point here: one crash or memory blow-up cannot take the
other cells down, a cell can be killed on its timeout, torch starts with one thread per cell
(``OMP_NUM_THREADS`` must be set before torch loads), and each cell's output lands in its own
log. The process runs the same command a user would, so a cell's log replays as one command line.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any, Mapping

from .specs import EVAL_OPTIONS, REPO_ROOT, EvalSpec, TrainSpec


class CLIBackend:
    """Runs ``socialdrive train`` / ``socialdrive evaluate`` as subprocesses (one per cell).

    ``extra_env`` is added to the environment: by default one BLAS / torch thread per process,
    since the pool itself is the parallelism."""

    def __init__(self, python: str | None = None, extra_env: Mapping[str, str] | None = None,
                 timeout: float | None = None):
        self.python = python or sys.executable
        self.extra_env = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", **(extra_env or {})}
        self.timeout = timeout

    def _run(self, argv: list[str], log: Path) -> subprocess.CompletedProcess:
        env = {**os.environ, **self.extra_env}
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO_ROOT), env.get("PYTHONPATH", "")) if p)
        log.parent.mkdir(parents=True, exist_ok=True)
        # a process per cell, not a call: crash isolation, timeouts, one torch thread (module docstring)
        cmd = [self.python, "-m", "socialdrive", *argv]
        with open(log, "a") as fh:
            fh.write(f"$ {' '.join(cmd)}\n")
            fh.flush()
            proc = subprocess.run(cmd, cwd=str(REPO_ROOT), env=env, stdout=subprocess.PIPE,
                                  stderr=fh, text=True, timeout=self.timeout)
            fh.write(proc.stdout)
        if proc.returncode != 0:
            tail = log.read_text().strip().splitlines()[-1:] or ["(no output)"]
            raise RuntimeError(f"`socialdrive {argv[0]}` exited {proc.returncode}: {tail[0]} (log: {log})")
        return proc

    @staticmethod
    def train_argv(spec: TrainSpec, run_dir: Path, init_dir: Path | None) -> list[str]:
        argv = ["train", "--profile", spec.profile, "--out", str(run_dir), "--no-progress"]
        for k, v in spec.overrides:
            argv += ["--set", f"{k}={_format_value(v)}"]
        if init_dir is not None:
            argv += ["--init-from", str(init_dir)]
        return argv

    @staticmethod
    def evaluate_argv(spec: EvalSpec, run_dir: Path) -> list[str]:
        argv = ["evaluate", "--checkpoint", str(run_dir), "--scenario", spec.scenario, "--behavior", spec.behavior,
                "--episodes", str(spec.episodes), "--seed", str(spec.seed), "--json"]
        if spec.safe_th is not None:
            argv += ["--safe-th", _format_value(spec.safe_th)]
        if spec.presets:
            argv += ["--presets", str(spec.presets)]
        for k, v in spec.options:
            argv += [EVAL_OPTIONS[k], _format_value(v)]
        return argv

    def train(self, spec: TrainSpec, run_dir: Path, init_dir: Path | None) -> None:
        self._run(self.train_argv(spec, run_dir, init_dir), run_dir / "train.log")

    def evaluate(self, spec: EvalSpec, run_dir: Path, log: Path) -> dict[str, Any]:
        # one row per episode beside the cell's JSON (evals/KEY.parquet): the report's distributions
        argv = self.evaluate_argv(spec, run_dir) + ["--episodes-out", str(log.with_suffix(".parquet"))]
        proc = self._run(argv, log)
        return _last_json_object(proc.stdout)


def _format_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return json.dumps(list(v))
    return str(v)


def _last_json_object(text: str) -> dict[str, Any]:
    """The last line of ``text`` that parses as a JSON object (progress lines may precede it)."""
    for line in reversed(text.strip().splitlines()):
        line = line.strip()
        if line.startswith("{"):
            try:
                return json.loads(line)
            except json.JSONDecodeError:
                continue
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        raise RuntimeError(f"evaluate printed no JSON object: {text[-200:]!r}") from None
