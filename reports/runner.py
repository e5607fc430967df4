"""Execute experiment cells: trainings and evaluations, in a local pool or on Ray, resumable.

A study expands its grid into ``TrainSpec`` s (one training run each) and ``EvalSpec`` s (one
evaluation of a trained run in a test domain). The ``Runner`` executes them under a results
folder ``OUT``::

    OUT/manifest.json            profile of the folder; another profile's folder is refused
    OUT/runs/KEY/                one training run (KEY = hash of its resolved training config),
                                 shared by every study and cell with the same config
    OUT/runs/KEY/report_done.json  written by the runner once its training finished
    OUT/evals/KEY.json           one finished evaluation (KEY = hash of the run + test settings)
    OUT/results/STUDY.parquet    tidy results, one row per (study, cell); also STUDY.csv

What is finished is skipped, so an interrupted run resumes where it stopped (a training that was
cut off resumes from its last checkpoint: marl's trainer does that itself when pointed at the
same run folder). Each training and evaluation runs as its own process, a typed job run through
marl's API (``python -m socialdrive.reports.jobs JOB.json``, ``reports.jobs`` and ``reports.cli_backend``),
``workers`` at a time, so one
crash or memory blow-up cannot take the others down and torch's threads stay at one per cell.
On Ray (``executor="ray"``, docs/ray.md) a cell runs on a worker in a temporary directory of its
own, its inputs and outputs travel as bytes through the object store (``reports.remote``) and
only this process writes ``OUT``, so the nodes need no shared filesystem and no copy of the
driver's checkout. A failed cell is retried ``retries`` times, then reported without stopping
the others (either executor). The cells are ``reports.specs``; the tables ``reports.results``.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import pandas as pd

from socialdrive.calibration.ray_session import RayOptions, import_ray, one_line, ray_session, with_address
from socialdrive.traffic.presets import write_json_atomic

from .cli_backend import CLIBackend
from .profiles import check_profile
from .results import METRICS, PATH_COLUMNS, flatten_result, folder_relative, relative_paths, write_table
from .specs import REPO_ROOT, EvalSpec, TrainSpec

MANIFEST_SCHEMA = "socialdrive/report-results"
MANIFEST_VERSION = 1


def cell_ray_options(
    executor: str, ray_options: RayOptions | None = None, ray_address: str | None = None
) -> RayOptions:
    """The Ray options of a report's or an ablation's cells (``ray_address``, when given, over
    theirs), once ``executor`` is checked: local or ray."""
    if executor not in ("local", "ray"):
        raise ValueError(f"unknown executor {executor!r}; accepted: local, ray")
    return with_address(ray_options, ray_address)


def run_meta(facts: dict[str, Any], workers: int, timings: dict, command: str, failures: Sequence[str]) -> dict:
    """The header of a report's page: ``facts`` about its cells, then how they ran (workers, the
    wall time of all invocations, the command) and how many failed."""
    meta = {
        **facts,
        "workers": workers,
        "wall time (all invocations)": f"{timings['total_wall_s']:.0f} s",
        "command": command,
    }
    if failures:
        meta["failures"] = f"{len(failures)} (see failures.json)"
    return meta


@dataclass
class RunReport:
    """What a ``Runner.run`` did: counts and the failures (task, message)."""

    trained: int = 0
    evaluated: int = 0
    skipped: int = 0
    failures: list[tuple[str, str]] = field(default_factory=list)
    wall_s: float = 0.0

    def failure_lines(self) -> list[str]:
        """The failures as a report lists them (``failures.json``, stderr): ``task: message``."""
        return [f"{task}: {msg}" for task, msg in self.failures]


class Runner:
    """Execute ``TrainSpec`` s and ``EvalSpec`` s under ``out_dir`` (see the module docstring).

    ``backend`` has ``train(spec, run_dir, init_dir)`` and ``evaluate(spec, run_dir, log) -> dict``
    (the ``evaluate --json`` object); the default runs the CLI in subprocesses (on Ray: the job
    in the worker process, ``reports.remote.JobBackend``). ``executor``: ``"local"`` (a pool of
    ``workers``) or ``"ray"`` (``ray_options``: the cluster at ``ray_address``, its address, or
    ``RAY_ADDRESS``, else a local Ray with ``workers`` CPUs; ``workers`` cells in flight at once).
    ``retries``: how often a failed cell is tried again (default ``ray_options.retries``)."""

    def __init__(
        self,
        out_dir: str | os.PathLike,
        profile: str,
        backend: Any | None = None,
        workers: int = 1,
        executor: str = "local",
        ray_address: str | None = None,
        progress: bool = True,
        reuse_runs: str | os.PathLike | None = None,
        ray_options: RayOptions | None = None,
        retries: int | None = None,
    ):
        self.out_dir = Path(out_dir)
        self.reuse_runs = Path(reuse_runs) if reuse_runs else None
        if self.reuse_runs is not None and not self.reuse_runs.is_dir():
            raise ValueError(f"--reuse-runs {str(reuse_runs)!r} is not a folder of trained runs")
        self.profile = check_profile(profile)
        self._own_backend = backend is not None  # else the default: CLI subprocesses, on Ray the job in the worker
        self.backend = backend or CLIBackend()
        if int(workers) < 1:
            raise ValueError(f"workers={workers!r} must be >= 1")
        self.workers = int(workers)
        if executor not in ("local", "ray"):
            raise ValueError(f"unknown executor {executor!r}; accepted: local, ray")
        self.executor = executor
        self.ray_options = with_address(ray_options, ray_address)
        self.ray_address = self.ray_options.address
        self.retries = self.ray_options.retries if retries is None else int(retries)
        if self.retries < 0:
            raise ValueError(f"--retries {retries} must be >= 0")
        if executor == "ray":
            import_ray()  # Ray missing: one line, before the folder is touched
        self.progress = progress
        self._check_manifest()

    # -- folder ----------------------------------------------------------------------------
    @property
    def manifest_path(self) -> Path:
        return self.out_dir / "manifest.json"

    def _check_manifest(self) -> None:
        path = self.manifest_path
        if path.exists():
            try:
                doc = json.loads(path.read_text())
            except json.JSONDecodeError:
                raise ValueError(
                    f"results folder {str(self.out_dir)!r} has a corrupt manifest.json; use another --out"
                ) from None
            if doc.get("schema") != MANIFEST_SCHEMA:
                raise ValueError(f"{str(self.out_dir)!r} is not a socialdrive results folder; use another --out")
            if doc.get("profile") != self.profile:
                raise ValueError(
                    f"results folder {str(self.out_dir)!r} holds profile {doc.get('profile')!r} "
                    f"results, not {self.profile!r}; use another --out or --profile {doc.get('profile')}"
                )
        elif self.out_dir.exists() and any(self.out_dir.iterdir()):
            raise ValueError(
                f"{str(self.out_dir)!r} exists, is not empty and is not a socialdrive results folder; use another --out"
            )
        else:
            write_json_atomic(
                {
                    "schema": MANIFEST_SCHEMA,
                    "version": MANIFEST_VERSION,
                    "profile": self.profile,
                    "created": time.strftime("%Y-%m-%dT%H:%M:%S"),
                },
                path,
            )

    def run_dir(self, spec: TrainSpec) -> Path:
        if spec.external:
            return Path(spec.settings["path"])
        return self.out_dir / "runs" / spec.key

    def eval_path(self, spec: EvalSpec) -> Path:
        return self.out_dir / "evals" / f"{spec.key}.json"

    def is_trained(self, spec: TrainSpec) -> bool:
        if spec.external:
            return (Path(spec.settings["path"]) / "config.json").exists()
        done = self.run_dir(spec) / "report_done.json"
        if not done.exists():
            return False
        try:
            return json.loads(done.read_text()).get("key") == spec.key
        except json.JSONDecodeError:
            return False

    def is_evaluated(self, spec: EvalSpec) -> bool:
        path = self.eval_path(spec)
        if not path.exists():
            return False
        try:
            return "result" in json.loads(path.read_text())
        except json.JSONDecodeError:
            return False

    # -- tasks -----------------------------------------------------------------------------
    def _train_task(self, spec: TrainSpec) -> None:
        if spec.external:
            raise ValueError(f"checkpoint {spec.settings['path']!r} does not exist (no config.json there)")
        run_dir = self.run_dir(spec)
        run_dir.mkdir(parents=True, exist_ok=True)
        self._write_spec(spec, run_dir)
        t0 = time.time()
        init_dir = self.run_dir(spec.init_from) if spec.init_from is not None else None
        self.backend.train(spec, run_dir, init_dir)
        self._mark_trained(spec, run_dir, time.time() - t0)

    @staticmethod
    def _write_spec(spec: TrainSpec, run_dir: Path) -> None:
        write_json_atomic(
            {
                "key": spec.key,
                "profile": spec.profile,
                "set": spec.settings,
                "init_from": spec.init_from.key if spec.init_from else None,
                "resolved": spec.resolved(),
            },
            run_dir / "spec.json",
        )

    @staticmethod
    def _mark_trained(spec: TrainSpec, run_dir: Path, wall_s: float) -> None:
        write_json_atomic(
            {"key": spec.key, "wall_s": round(wall_s, 3), "finished": time.strftime("%Y-%m-%dT%H:%M:%S")},
            run_dir / "report_done.json",
        )

    def _reuse(self, spec: TrainSpec) -> bool:
        """Take a finished run with the same key from ``reuse_runs`` (e.g. the shipped reference
        checkpoints) instead of training it: its config, network and metrics are copied."""
        if self.reuse_runs is None or spec.external:
            return False
        src = self.reuse_runs / spec.key
        if not ((src / "config.json").exists() and (src / "model.pt").exists()):
            return False
        import shutil

        dst = self.run_dir(spec)
        dst.mkdir(parents=True, exist_ok=True)
        for name in ("config.json", "model.pt", "metrics.csv", "learning_curve.png", "spec.json"):
            if (src / name).exists():
                shutil.copyfile(src / name, dst / name)
        # the source by its place in the repository when it is there (the shipped runs), as committed
        origin = folder_relative(str(src.resolve()), REPO_ROOT)
        write_json_atomic(
            {"key": spec.key, "reused_from": origin, "wall_s": 0.0, "finished": time.strftime("%Y-%m-%dT%H:%M:%S")},
            dst / "report_done.json",
        )
        return True

    def _eval_task(self, spec: EvalSpec) -> None:
        path = self.eval_path(spec)
        t0 = time.time()
        result = self.backend.evaluate(spec, self.run_dir(spec.train), path.with_suffix(".log"))
        for m in ("episodes", *METRICS):
            if m not in result:
                raise RuntimeError(f"evaluate's JSON lacks {m!r} (got {', '.join(result)})")
        write_json_atomic(self._eval_doc(spec, result, time.time() - t0), path)

    # -- on Ray: inputs and outputs as bytes (reports.remote) ----------------------------
    def _rel(self, spec: TrainSpec, slot: str) -> str:
        """Where a run sits in a cell's temporary directory: as under OUT, or ``inputs/SLOT``
        for a run folder outside it (a shipped checkpoint)."""
        return f"inputs/{slot}" if spec.external else f"runs/{spec.key}"

    def _submit_ray(self, ray, remote, kind: str, spec) -> tuple[Any, Any]:
        """Start one cell on Ray; returns (its future, its object ref)."""
        from .remote import NOT_FOR_EVALUATION, read_tree

        backend = self.backend if self._own_backend else None
        threads = max(1, int(self.ray_options.cpus_per_task))
        if kind == "train":
            if spec.external:
                raise ValueError(f"checkpoint {spec.settings['path']!r} does not exist (no config.json there)")
            rel = self._rel(spec, "run")
            files = read_tree(self.run_dir(spec), rel)  # a checkpoint of an interrupted local run resumes
            init_rel = None
            if spec.init_from is not None:
                init_rel = self._rel(spec.init_from, "init")
                files.update(read_tree(self.run_dir(spec.init_from), init_rel, NOT_FOR_EVALUATION))
            ref = remote.remote(backend, "train", spec, files, rel, init_rel=init_rel, threads=threads)
        else:
            rel = self._rel(spec.train, "run")
            files = read_tree(self.run_dir(spec.train), rel, NOT_FOR_EVALUATION)
            presets_rel = None
            if spec.presets:
                presets_rel = f"inputs/presets/{Path(spec.presets).name}"
                files[presets_rel] = Path(spec.presets).read_bytes()
            ref = remote.remote(
                backend,
                "evaluate",
                spec,
                files,
                rel,
                eval_rel=f"evals/{spec.key}.log",
                presets_rel=presets_rel,
                threads=threads,
            )
        return ref.future(), ref

    def _store_ray(self, kind: str, spec, returned, wall_s: float) -> None:
        """Write what a Ray cell returned (``reports.remote.store``), then the records a local
        run has (``spec.json``, ``job.json`` on this machine's paths), the cell's marker last."""
        from .remote import store

        files, result = returned
        if kind == "train":
            run_dir = self.run_dir(spec)
            store(self.out_dir, files)
            self._write_spec(spec, run_dir)
            if not self._own_backend:
                init_dir = self.run_dir(spec.init_from) if spec.init_from is not None else None
                CLIBackend.write_train_job(spec, run_dir, init_dir)
            self._mark_trained(spec, run_dir, wall_s)
            return
        for m in ("episodes", *METRICS):
            if m not in result:
                raise RuntimeError(f"evaluate's JSON lacks {m!r} (got {', '.join(result)})")
        path = self.eval_path(spec)
        if "checkpoint" in result:  # the run as this machine has it, not the worker's temporary copy
            result = {**result, "checkpoint": str(self.run_dir(spec.train).resolve())}
        store(self.out_dir, files)
        if not self._own_backend:
            CLIBackend.write_eval_job(spec, self.run_dir(spec.train), path.with_suffix(".log"))
        write_json_atomic(self._eval_doc(spec, result, wall_s), path)

    def _eval_doc(self, spec: EvalSpec, result: dict, wall_s: float) -> dict:
        # what lies inside the folder by its place in it (the folder moves, or is committed, whole)
        result = {k: folder_relative(v, self.out_dir) if k in PATH_COLUMNS else v for k, v in result.items()}
        return {
            "key": spec.key,
            "train": spec.train.key,
            "scenario": spec.scenario,
            "behavior": spec.behavior,
            "episodes": spec.episodes,
            "seed": spec.seed,
            "safe_th": spec.safe_th,
            "presets": folder_relative(spec.presets, self.out_dir),
            "options": dict(spec.options),
            "result": result,
            "wall_s": round(wall_s, 3),
        }

    def run(self, trainings: Iterable[TrainSpec], evaluations: Iterable[EvalSpec]) -> RunReport:
        """Execute what is not finished yet (``_run``), on Ray in one session for all cells."""
        if self.executor == "ray":
            with ray_session(self.ray_options, num_cpus=self.workers) as ray:
                return self._run(trainings, evaluations, ray)
        return self._run(trainings, evaluations, None)

    def _run(self, trainings: Iterable[TrainSpec], evaluations: Iterable[EvalSpec], ray) -> RunReport:
        """Execute what is not finished yet. Trainings first as their dependencies allow
        (``init_from``), each evaluation as soon as its training is done."""
        t_start = time.time()
        report = RunReport()
        tasks: dict[str, tuple[Callable, tuple, list[str]]] = {}

        def add_training(spec: TrainSpec) -> str:
            tid = f"train:{spec.key}"
            if tid not in tasks and not self.is_trained(spec):
                self._reuse(spec)
            if tid in tasks or self.is_trained(spec):
                if tid not in tasks:
                    report.skipped += 1
                    tasks[tid] = (None, (), [])  # already done
                return tid
            deps = [add_training(d) for d in spec.depends_on()]
            tasks[tid] = (self._train_task, (spec,), deps)
            return tid

        for spec in trainings:
            add_training(spec)
        for spec in evaluations:
            tid = f"eval:{spec.key}"
            if tid in tasks:
                continue
            dep = add_training(spec.train)
            if self.is_evaluated(spec):
                report.skipped += 1
                tasks[tid] = (None, (), [])
            else:
                tasks[tid] = (self._eval_task, (spec,), [dep])

        done = {t for t, (fn, _, _) in tasks.items() if fn is None}
        pending = {t: v for t, v in tasks.items() if v[0] is not None}
        failed: set[str] = set()
        bar = None
        if self.progress and pending:
            from tqdm import tqdm

            bar = tqdm(
                total=len(pending), desc=f"report [{self.profile}]", unit="cell", file=sys.stderr, dynamic_ncols=True
            )
        # Local: threads suffice, each task is a subprocess (CLIBackend) the thread only waits on.
        # Ray: this thread submits; a fresh worker process per cell (max_calls=1) isolates it.
        pool = cf.ThreadPoolExecutor(max_workers=self.workers) if pending and ray is None else None
        remote = None
        if ray is not None and pending:
            from .remote import run_cell

            remote = ray.remote(max_calls=1)(run_cell).options(max_retries=0, **self.ray_options.task_options())
        running: dict[Any, str] = {}
        started: dict[Any, tuple[float, Any]] = {}  # future -> (start time, object ref on Ray)
        attempts: dict[str, int] = {}

        def submit(tid: str, fn, args) -> None:
            t0 = time.time()
            if ray is None:
                fut, ref = pool.submit(_call, fn, *args), None
            else:
                try:
                    fut, ref = self._submit_ray(ray, remote, tid.split(":")[0], args[0])
                except Exception as exc:  # e.g. an input file that is missing: the cell fails, not the run
                    fut, ref = cf.Future(), None
                    fut.set_exception(exc)
            running[fut] = tid
            started[fut] = (t0, ref)

        try:
            while pending or running:
                # Evaluations first once their training is done: results accumulate while the
                # remaining trainings run, so an interrupted run already has whole cells to report.
                for tid in sorted(pending, key=lambda t: not t.startswith("eval:")):
                    if tid not in pending:
                        continue
                    fn, args, deps = pending[tid]
                    if any(d in failed for d in deps):
                        failed.add(tid)
                        report.failures.append((tid, "skipped: a training it depends on failed"))
                        del pending[tid]
                        if bar is not None:
                            bar.update(1)
                    elif all(d in done for d in deps) and len(running) < self.workers:
                        submit(tid, fn, args)
                        del pending[tid]
                if not running:
                    if pending:  # unreachable dependencies (a cycle cannot happen: init_from is a tree)
                        raise RuntimeError(f"cannot schedule {', '.join(pending)}")
                    break
                finished, _ = cf.wait(list(running), return_when=cf.FIRST_COMPLETED)
                for fut in finished:
                    tid = running.pop(fut)
                    t0, _ = started.pop(fut)
                    exc = fut.exception()
                    if exc is None and ray is not None:
                        try:  # only this process writes OUT
                            self._store_ray(tid.split(":")[0], tasks[tid][1][0], fut.result(), time.time() - t0)
                        except Exception as store_exc:
                            exc = store_exc
                    if exc is not None and attempts.get(tid, 0) < self.retries:
                        attempts[tid] = attempts.get(tid, 0) + 1
                        print(
                            f"socialdrive: {tid} failed ({one_line(exc)}); retry {attempts[tid]} of {self.retries}",
                            file=sys.stderr,
                            flush=True,
                        )
                        submit(tid, tasks[tid][0], tasks[tid][1])
                        continue
                    if exc is None:
                        done.add(tid)
                        if tid.startswith("train:"):
                            report.trained += 1
                        else:
                            report.evaluated += 1
                    else:
                        failed.add(tid)
                        report.failures.append((tid, one_line(exc)))
                    if bar is not None:
                        bar.update(1)
                        bar.set_postfix_str(tid.split(":")[0])
        finally:
            if bar is not None:
                bar.close()
            if pool is not None:
                pool.shutdown(wait=True)
            for _, ref in started.values():  # interrupted: stop the cells still running on Ray
                if ref is not None:
                    ray.cancel(ref, force=True)
        report.wall_s = time.time() - t_start
        return report

    # -- results ---------------------------------------------------------------------------
    def results(self, evaluations: Sequence[EvalSpec]) -> pd.DataFrame:
        """Tidy table of the finished evaluations: one row per (study, cell)."""
        rows = []
        for spec in evaluations:
            path = self.eval_path(spec)
            if not self.is_evaluated(spec):
                continue
            doc = json.loads(path.read_text())
            row = {
                "study": spec.study,
                "cell": spec.cell,
                **dict(spec.labels),
                "scenario": spec.scenario,
                "behavior": spec.behavior,
                "safe_th": spec.safe_th,
                "seed": spec.seed,
                "train_key": spec.train.key,
                "eval_key": spec.key,
                "train_set": json.dumps(spec.train.settings, sort_keys=True),
                "init_from": spec.train.init_from.key if spec.train.init_from else None,
            }
            row.update(flatten_result(doc["result"]))
            # where the run is now (the evaluation's JSON has the path of the machine that ran it)
            row["checkpoint"] = str(self.run_dir(spec.train).resolve())
            row["eval_wall_s"] = doc.get("wall_s")
            rows.append(row)
        return pd.DataFrame(rows)

    def write_results(self, study: str, df: pd.DataFrame) -> tuple[Path, Path]:
        """``OUT/results/STUDY.parquet|csv``; paths in it relative to ``OUT`` (``read_results``)."""
        return write_table(relative_paths(df, self.out_dir), self.out_dir / "results" / study)


def _call(fn, *args):
    return fn(*args)
