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
cut off resumes from its last checkpoint: ``socialdrive train`` does that itself when pointed at
the same run folder). Each training and evaluation runs as its own process
(``python -m reports.cli train|evaluate ...``), ``workers`` at a time, so one crash or memory blow-up
cannot take the others down and torch's threads stay at one per cell.
"""
from __future__ import annotations

import concurrent.futures as cf
import functools
import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import pandas as pd

from traffic.atomic import atomic_parquet, atomic_write
from traffic.presets import write_json_atomic
from .profiles import check_profile, fingerprint

MANIFEST_SCHEMA = "socialdrive/report-results"
MANIFEST_VERSION = 1
#: metrics of ``socialdrive evaluate --json``; each also comes with ``_ci`` = [low, high]
METRICS = ("crash_rate", "mission_failure_rate", "distance_travelled_av", "distance_travelled_all")
#: ``EvalSpec.options`` -> the ``socialdrive evaluate`` flag that sets it
EVAL_OPTIONS = {"n_avs": "--n-avs", "n_hvs": "--n-hvs"}
#: columns of a results table that hold paths; stored relative to the results folder when inside it
PATH_COLUMNS = ("checkpoint", "presets")
REPO_ROOT = Path(__file__).resolve().parent.parent
EXTERNAL = "checkpoint"  # TrainSpec.profile of an existing run folder


def _canonical(value: Any) -> Any:
    """Values as they appear in a config hash: floats that are integers stay distinct from ints
    only through their type, so 1 and 1.0 hash the same (both mean the same to the trainer)."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _canonical(v) for k, v in value.items()}
    return str(value)


def _freeze(mapping: Mapping[str, Any] | None) -> tuple[tuple[str, Any], ...]:
    items = []
    for k, v in sorted((mapping or {}).items()):
        items.append((str(k), tuple(v) if isinstance(v, list) else v))
    return tuple(items)


def marl_profile_file(profile: str) -> Path:
    return REPO_ROOT / "marl" / "profiles" / f"{profile}.toml"


def resolve_training_config(profile: str, overrides: Mapping[str, Any]) -> dict[str, Any]:
    """The training configuration a ``socialdrive train --profile P --set k=v ...`` call runs.

    Uses marl's own resolver (``marl.config.load_config``: dataclass defaults, then the profile,
    then the overrides), so two spellings of the same configuration share one run; an unknown or
    invalid key is marl's ``ValueError`` naming it. Without marl (tests of the machinery) the
    profile file's content hash plus the overrides stand in, which still changes whenever the
    profile does, so a stale run is never reused for a changed profile."""
    try:
        from marl.config import load_config  # type: ignore
    except ImportError:
        load_config = None
    if load_config is not None and marl_profile_file(profile).exists():
        return {"resolved": _canonical(load_config(profile=profile, overrides=dict(overrides)).key_dict())}
    path = marl_profile_file(profile)
    text = path.read_text() if path.exists() else ""
    return {"profile": profile, "profile_sha": fingerprint(text, 16), "set": _canonical(dict(overrides))}


@functools.lru_cache(maxsize=4096)
def _resolved_cached(profile: str, overrides: tuple) -> dict[str, Any]:
    return resolve_training_config(profile, {k: (list(v) if isinstance(v, tuple) else v) for k, v in overrides})


@dataclass(frozen=True)
class TrainSpec:
    """One training run: ``socialdrive train --profile PROFILE --set k=v ... [--init-from RUN]``."""

    profile: str
    overrides: tuple[tuple[str, Any], ...] = ()
    init_from: "TrainSpec | None" = None

    @classmethod
    def make(cls, profile: str, overrides: Mapping[str, Any] | None = None,
             init_from: "TrainSpec | None" = None) -> "TrainSpec":
        return cls(profile=profile, overrides=_freeze(overrides), init_from=init_from)

    @classmethod
    def checkpoint(cls, path: str | os.PathLike) -> "TrainSpec":
        """An existing run folder (e.g. a shipped checkpoint under data/reference/): evaluated,
        never trained."""
        return cls(profile=EXTERNAL, overrides=(("path", str(Path(path).resolve())),))

    @property
    def external(self) -> bool:
        return self.profile == EXTERNAL

    @property
    def settings(self) -> dict[str, Any]:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.overrides}

    def resolved(self) -> dict[str, Any]:
        if self.external:
            path = Path(self.settings["path"])
            cfg_file = path / "config.json"
            return {"checkpoint": str(path), "config_sha": fingerprint(cfg_file.read_text(), 16) if cfg_file.exists() else None}
        cfg = dict(_resolved_cached(self.profile, self.overrides))
        if self.init_from is not None:
            cfg["init_from"] = self.init_from.key
        return cfg

    @property
    def key(self) -> str:
        return fingerprint(self.resolved())

    def depends_on(self) -> list["TrainSpec"]:
        return [] if self.init_from is None else [self.init_from]


@dataclass(frozen=True)
class EvalSpec:
    """One evaluation: ``socialdrive evaluate --checkpoint RUN --scenario S --behavior B ...``.

    ``labels`` become columns of the results table (e.g. ``mode``, ``level``, ``n_avs``)."""

    study: str
    cell: str
    train: TrainSpec
    scenario: str
    behavior: str
    episodes: int
    seed: int = 0
    safe_th: float | None = None
    presets: str | None = None
    labels: tuple[tuple[str, Any], ...] = ()
    options: tuple[tuple[str, Any], ...] = ()  # further evaluate settings: EVAL_OPTIONS

    @classmethod
    def make(cls, study: str, cell: str, train: TrainSpec, scenario: str, behavior: str, episodes: int,
             seed: int = 0, safe_th: float | None = None, presets: str | None = None,
             labels: Mapping[str, Any] | None = None, options: Mapping[str, Any] | None = None) -> "EvalSpec":
        if int(episodes) < 1:
            raise ValueError(f"episodes={episodes!r} must be >= 1")
        unknown = set(options or {}) - set(EVAL_OPTIONS)
        if unknown:
            raise ValueError(f"unknown evaluation option(s) {', '.join(sorted(unknown))}; accepted: {', '.join(EVAL_OPTIONS)}")
        return cls(study=study, cell=cell, train=train, scenario=scenario, behavior=behavior,
                   episodes=int(episodes), seed=int(seed), safe_th=None if safe_th is None else float(safe_th),
                   presets=presets, labels=_freeze(labels),
                   options=_freeze({k: int(v) for k, v in (options or {}).items() if v is not None}))

    @property
    def key(self) -> str:
        """Identifies what is evaluated (not which study asks), so studies share evaluations."""
        presets_sha = fingerprint(Path(self.presets).read_text(), 16) if self.presets else None
        ident = {"train": self.train.key, "scenario": self.scenario, "behavior": self.behavior,
                 "episodes": self.episodes, "seed": self.seed, "safe_th": self.safe_th, "presets": presets_sha}
        if self.options:  # only when set, so the keys of evaluations without options stay as they were
            ident["options"] = dict(self.options)
        return fingerprint(ident)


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
        cmd = [self.python, "-m", "reports.cli", *argv]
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
        proc = self._run(self.evaluate_argv(spec, run_dir), log)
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


def write_table(df: pd.DataFrame, stem: Path) -> tuple[Path, Path]:
    """Write ``stem.parquet`` and ``stem.csv`` atomically."""
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    out = []
    for suffix in (".parquet", ".csv"):
        path = stem.with_suffix(suffix)
        if suffix == ".parquet":
            atomic_parquet(df, path)
        else:
            atomic_write(path, lambda tmp: df.to_csv(tmp, index=False))
        out.append(path)
    return out[0], out[1]


def flatten_result(result: Mapping[str, Any]) -> dict[str, Any]:
    """``evaluate --json`` object -> flat columns: metric, metric_lo, metric_hi, plus counts."""
    row: dict[str, Any] = {"episodes": int(result.get("episodes", 0))}
    for m in METRICS:
        row[m] = float(result[m]) if result.get(m) is not None else float("nan")
        ci = result.get(f"{m}_ci") or [float("nan"), float("nan")]
        row[f"{m}_lo"], row[f"{m}_hi"] = float(ci[0]), float(ci[1])
    for m in ("crash_rate", "mission_failure_rate"):
        row[m.replace("_rate", "_count")] = int(round(row[m] * row["episodes"])) if row["episodes"] else 0
    for k, v in result.items():  # keep any further scalar the evaluator reports (e.g. interventions)
        if k not in row and not k.endswith("_ci") and isinstance(v, (int, float, str, bool)) and k not in METRICS:
            row[k] = v
            ci = result.get(f"{k}_ci")  # ... and its interval, as metric_lo / metric_hi
            if isinstance(ci, (list, tuple)) and len(ci) == 2 and not isinstance(v, (str, bool)):
                row[f"{k}_lo"], row[f"{k}_hi"] = (float("nan") if c is None else float(c) for c in ci)
    return row


@dataclass
class RunReport:
    """What a ``Runner.run`` did: counts and the failures (task, message)."""

    trained: int = 0
    evaluated: int = 0
    skipped: int = 0
    failures: list[tuple[str, str]] = field(default_factory=list)
    wall_s: float = 0.0


class Runner:
    """Execute ``TrainSpec`` s and ``EvalSpec`` s under ``out_dir`` (see the module docstring).

    ``backend`` has ``train(spec, run_dir, init_dir)`` and ``evaluate(spec, run_dir, log) -> dict``
    (the ``evaluate --json`` object); the default runs the CLI in subprocesses.
    ``executor``: ``"local"`` (a pool of ``workers``) or ``"ray"`` (``ray_address`` or a local Ray
    with ``workers`` CPUs)."""

    def __init__(self, out_dir: str | os.PathLike, profile: str, backend: Any | None = None, workers: int = 1,
                 executor: str = "local", ray_address: str | None = None, progress: bool = True,
                 reuse_runs: str | os.PathLike | None = None):
        self.out_dir = Path(out_dir)
        self.reuse_runs = Path(reuse_runs) if reuse_runs else None
        if self.reuse_runs is not None and not self.reuse_runs.is_dir():
            raise ValueError(f"--reuse-runs {str(reuse_runs)!r} is not a folder of trained runs")
        self.profile = check_profile(profile)
        self.backend = backend or CLIBackend()
        if int(workers) < 1:
            raise ValueError(f"workers={workers!r} must be >= 1")
        self.workers = int(workers)
        if executor not in ("local", "ray"):
            raise ValueError(f"unknown executor {executor!r}; accepted: local, ray")
        self.executor = executor
        self.ray_address = ray_address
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
                raise ValueError(f"results folder {str(self.out_dir)!r} has a corrupt manifest.json; "
                                 f"use another --out") from None
            if doc.get("schema") != MANIFEST_SCHEMA:
                raise ValueError(f"{str(self.out_dir)!r} is not a socialdrive results folder; use another --out")
            if doc.get("profile") != self.profile:
                raise ValueError(f"results folder {str(self.out_dir)!r} holds profile {doc.get('profile')!r} "
                                 f"results, not {self.profile!r}; use another --out or --profile {doc.get('profile')}")
        elif self.out_dir.exists() and any(self.out_dir.iterdir()):
            raise ValueError(f"{str(self.out_dir)!r} exists, is not empty and is not a socialdrive results folder; "
                             f"use another --out")
        else:
            write_json_atomic({"schema": MANIFEST_SCHEMA, "version": MANIFEST_VERSION, "profile": self.profile,
                               "created": time.strftime("%Y-%m-%dT%H:%M:%S")}, path)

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
        write_json_atomic({"key": spec.key, "profile": spec.profile, "set": spec.settings,
                           "init_from": spec.init_from.key if spec.init_from else None,
                           "resolved": spec.resolved()}, run_dir / "spec.json")
        t0 = time.time()
        init_dir = self.run_dir(spec.init_from) if spec.init_from is not None else None
        self.backend.train(spec, run_dir, init_dir)
        write_json_atomic({"key": spec.key, "wall_s": round(time.time() - t0, 3),
                           "finished": time.strftime("%Y-%m-%dT%H:%M:%S")}, run_dir / "report_done.json")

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
        write_json_atomic({"key": spec.key, "reused_from": str(src), "wall_s": 0.0,
                           "finished": time.strftime("%Y-%m-%dT%H:%M:%S")}, dst / "report_done.json")
        return True

    def _eval_task(self, spec: EvalSpec) -> None:
        path = self.eval_path(spec)
        t0 = time.time()
        result = self.backend.evaluate(spec, self.run_dir(spec.train), path.with_suffix(".log"))
        for m in ("episodes", *METRICS):
            if m not in result:
                raise RuntimeError(f"evaluate's JSON lacks {m!r} (got {', '.join(result)})")
        write_json_atomic({"key": spec.key, "train": spec.train.key, "scenario": spec.scenario,
                           "behavior": spec.behavior, "episodes": spec.episodes, "seed": spec.seed,
                           "safe_th": spec.safe_th, "presets": spec.presets, "options": dict(spec.options),
                           "result": result,
                           "wall_s": round(time.time() - t0, 3)}, path)

    def _pool(self):
        if self.executor == "ray":
            import ray  # optional extra
            if not ray.is_initialized():
                if self.ray_address:
                    ray.init(address=self.ray_address, ignore_reinit_error=True, log_to_driver=False)
                else:
                    ray.init(num_cpus=self.workers, ignore_reinit_error=True, log_to_driver=False,
                             include_dashboard=False)
            remote = ray.remote(num_cpus=1)(_call)

            class _RayPool:
                def submit(self, fn, *args):
                    return remote.remote(fn, *args).future()

                def shutdown(self, wait=True):
                    pass

            return _RayPool()
        # Threads suffice: each task is a subprocess (CLIBackend), the threads only wait on it.
        return cf.ThreadPoolExecutor(max_workers=self.workers)

    def run(self, trainings: Iterable[TrainSpec], evaluations: Iterable[EvalSpec]) -> RunReport:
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
            bar = tqdm(total=len(pending), desc=f"report [{self.profile}]", unit="cell", file=sys.stderr,
                       dynamic_ncols=True)
        pool = self._pool() if pending else None
        running: dict[Any, str] = {}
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
                        running[pool.submit(_call, fn, *args)] = tid
                        del pending[tid]
                if not running:
                    if pending:  # unreachable dependencies (a cycle cannot happen: init_from is a tree)
                        raise RuntimeError(f"cannot schedule {', '.join(pending)}")
                    break
                finished, _ = cf.wait(list(running), return_when=cf.FIRST_COMPLETED)
                for fut in finished:
                    tid = running.pop(fut)
                    exc = fut.exception()
                    if exc is None:
                        done.add(tid)
                        if tid.startswith("train:"):
                            report.trained += 1
                        else:
                            report.evaluated += 1
                    else:
                        failed.add(tid)
                        report.failures.append((tid, str(exc).splitlines()[0] if str(exc) else repr(exc)))
                    if bar is not None:
                        bar.update(1)
                        bar.set_postfix_str(tid.split(":")[0])
        finally:
            if bar is not None:
                bar.close()
            if pool is not None:
                pool.shutdown(wait=True)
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
            row = {"study": spec.study, "cell": spec.cell, **dict(spec.labels), "scenario": spec.scenario,
                   "behavior": spec.behavior, "safe_th": spec.safe_th, "seed": spec.seed,
                   "train_key": spec.train.key, "eval_key": spec.key,
                   "train_set": json.dumps(spec.train.settings, sort_keys=True),
                   "init_from": spec.train.init_from.key if spec.train.init_from else None}
            row.update(flatten_result(doc["result"]))
            # where the run is now (the evaluation's JSON has the path of the machine that ran it)
            row["checkpoint"] = str(self.run_dir(spec.train).resolve())
            row["eval_wall_s"] = doc.get("wall_s")
            rows.append(row)
        return pd.DataFrame(rows)

    def write_results(self, study: str, df: pd.DataFrame) -> tuple[Path, Path]:
        """``OUT/results/STUDY.parquet|csv``; paths in it relative to ``OUT`` (``read_results``)."""
        return write_table(relative_paths(df, self.out_dir), self.out_dir / "results" / study)


def relative_paths(df: pd.DataFrame, folder: str | os.PathLike) -> pd.DataFrame:
    """``df`` with the paths of ``PATH_COLUMNS`` that lie inside ``folder`` made relative to it
    (POSIX separators), so a results folder copied elsewhere still finds its runs; paths outside
    it (a shipped checkpoint, a presets file of the repository) are kept as they are."""
    root = Path(folder).resolve()
    out = df.copy()
    for col in PATH_COLUMNS:
        if col not in out:
            continue

        def rel(v, root=root):
            if not isinstance(v, str) or not v or not Path(v).is_absolute():
                return v
            try:
                return Path(v).resolve().relative_to(root).as_posix()
            except ValueError:
                return v
        out[col] = out[col].map(rel)
    return out


def read_results(path: str | os.PathLike, folder: str | os.PathLike | None = None) -> pd.DataFrame:
    """A results table (``.parquet`` or ``.csv``) with its relative paths resolved against the
    results folder ``folder`` (default: the table's folder's parent, ``OUT`` of ``OUT/results/X``)."""
    path = Path(path)
    df = pd.read_parquet(path) if path.suffix == ".parquet" else pd.read_csv(path)
    root = Path(folder) if folder is not None else path.resolve().parent.parent
    for col in PATH_COLUMNS:
        if col in df:
            df[col] = df[col].map(lambda v: str(root / v) if isinstance(v, str) and v and not Path(v).is_absolute() else v)
    return df


def _call(fn, *args):
    return fn(*args)
