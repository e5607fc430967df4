"""A cell's work as a typed job: what the runner hands a worker process, and how the worker runs it.

``TrainJob`` and ``EvalJob`` are dataclasses written as JSON beside the cell's output
(``runs/KEY/job.json``, ``evals/KEY.job.json``). A worker runs one through marl's API,
``python -m socialdrive.reports.jobs JOB.json`` (``run_job``), and writes its result as a file
(``result_path``): the training summary, or the evaluation's summary (the keys of
``socialdrive evaluate --json``). One process per cell, as the runner always had: a crash or a
memory blow-up of one cell cannot take the others down, a cell can be killed on its timeout, and
torch starts with one thread per process. Nothing is parsed from a process's output. A job file
names what lies inside its results folder relative to that folder (``results_folder``), so a
folder that is moved, copied or committed replays from wherever it is.

>>> job = EvalJob(run_dir="runs/abc", scenario="merge", behavior="aggressive", episodes=10, seed=3,
...               result_path="evals/x.json")
>>> EvalJob.from_dict(json.loads(json.dumps(job.to_dict()))) == job
True
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


class _Job:
    """A job's file form: its fields as a flat dict (``kind`` says which job it is); ``from_dict``
    ignores keys that are not fields."""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]):
        return cls(**{f.name: d[f.name] for f in dataclasses.fields(cls) if f.name in d})


@dataclass(frozen=True)
class TrainJob(_Job):
    """Train (or resume) the run folder ``run_dir`` with marl's ``profile`` and flat ``overrides``
    (``socialdrive train --set`` keys), from ``init_from``'s network when given."""

    run_dir: str
    profile: str
    overrides: dict[str, Any] = field(default_factory=dict)
    init_from: str | None = None
    result_path: str = ""
    kind: str = "train"


@dataclass(frozen=True)
class EvalJob(_Job):
    """Evaluate the run folder ``run_dir`` greedily on ``episodes`` episodes of ``seed`` in the test
    domain (``scenario``, ``behavior``, a ``presets`` file, ``safe_th``; ``options``: the test
    traffic's counts and scenario options, ``reports.specs.EVAL_OPTIONS``); one row per episode to
    ``episodes_out`` when given."""

    run_dir: str
    scenario: str
    behavior: str
    episodes: int
    seed: int
    result_path: str
    safe_th: float | None = None
    presets: str | None = None
    options: dict[str, Any] = field(default_factory=dict)
    episodes_out: str | None = None
    kind: str = "evaluate"


JOB_TYPES = {"train": TrainJob, "evaluate": EvalJob}

#: the fields of an ``EvalJob`` that marl's ``evaluate`` takes as keyword arguments of the same
#: name (``run_dir`` goes first; ``options`` is split into the counts and the scenario changes)
EVAL_ARGUMENTS = ("scenario", "behavior", "episodes", "safe_th", "seed", "presets", "episodes_out")


#: the fields that name files or folders (``presets`` may also be a name: paper, authors). A job
#: file written with its ``results_folder`` holds those inside that folder relative to it and
#: lists them in ``in_results_folder``, so a results folder moves or is committed as it is.
PATH_FIELDS = ("run_dir", "init_from", "result_path", "episodes_out", "presets")


def read_job(path: str | Path) -> TrainJob | EvalJob:
    """A job from its JSON file; an unknown ``kind`` is a ``ValueError`` naming the accepted ones.
    The fields listed in ``in_results_folder`` are read against ``results_folder`` (that folder,
    relative to the job file's); a file written without them, as it is."""
    doc = json.loads(Path(path).read_text())
    kind = doc.get("kind")
    if kind not in JOB_TYPES:
        raise ValueError(f"{str(path)!r}: unknown job kind {kind!r}; accepted: {', '.join(JOB_TYPES)}")
    for name in doc.get("in_results_folder", ()):
        doc[name] = str((Path(path).parent / doc["results_folder"] / doc[name]).resolve())
    return JOB_TYPES[kind].from_dict(doc)


def write_job(job: TrainJob | EvalJob, path: str | Path, results_folder: str | Path | None = None) -> Path:
    """Write ``job`` to ``path`` as JSON; with ``results_folder``, the paths of ``PATH_FIELDS``
    inside it relative to it, the others absolute (``read_job`` reads them back as they were)."""
    from socialdrive.traffic.atomic import atomic_json

    from .results import folder_relative

    doc = job.to_dict()
    if results_folder is not None:
        inside = []
        for name in PATH_FIELDS:
            value = doc.get(name)
            if not value or (name == "presets" and not Path(value).is_file()):
                continue  # nothing there, or a presets name
            # resolved first: a path relative to this process's folder means nothing in the file
            doc[name] = folder_relative(str(Path(value).resolve()), results_folder)
            if not Path(doc[name]).is_absolute():
                inside.append(name)
        here = Path(path).resolve().parent
        doc["results_folder"] = Path(os.path.relpath(Path(results_folder).resolve(), here)).as_posix()
        doc["in_results_folder"] = inside
    return atomic_json(doc, path, sort_keys=True)


def run_job(job: TrainJob | EvalJob, log=None) -> dict[str, Any]:
    """Run ``job`` in this process through marl's API and write its result file; returns the result."""
    from socialdrive.traffic.atomic import atomic_json

    log = log or (lambda m: print(m, file=sys.stderr, flush=True))
    if isinstance(job, TrainJob):
        from socialdrive.marl.config import load_config
        from socialdrive.marl.training import trainer

        cfg = load_config(profile=job.profile, overrides=dict(job.overrides))
        result = trainer(cfg)(cfg, job.run_dir, init_from=job.init_from, progress=False, log=log)
    else:
        from socialdrive.marl.evaluate import evaluate

        opts = dict(job.options)
        counts = {k: opts.pop(k) for k in ("n_avs", "n_hvs") if k in opts}
        settings = {k: getattr(job, k) for k in EVAL_ARGUMENTS}
        result = evaluate(job.run_dir, **settings, scenario_changes=opts, **counts)
    if job.result_path:
        atomic_json(result, job.result_path, sort_keys=True, default=float)
    return result


def main(argv=None) -> int:
    """``python -m socialdrive.reports.jobs JOB.json``: run one job; a failure is one line on stderr, exit 1."""
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print("usage: python -m socialdrive.reports.jobs JOB.json", file=sys.stderr)
        return 2
    try:
        run_job(read_job(argv[0]))
    except Exception as exc:  # the runner records the cell as failed with this line
        print(f"socialdrive.reports.jobs: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
