"""The calibration sweep: sample parameters -> simulate the probe protocol -> score -> presets.

``run_sweep(config, out_dir, workers=W, executor="local"|"ray")`` writes into ``out_dir``:

- ``config.json``: the sweep configuration (space, sampler, samples, seeds, protocol). A
  directory holding a different configuration is refused, never mixed;
- ``parts/part-*.parquet``: finished chunks of samples, each written atomically by the parent
  process as it arrives, so an interruption loses at most the chunks in flight, and a re-run
  skips every finished sample;
- ``sweep.parquet``: one row per (sample, seed): the sample's parameters, the probes' figures
  (``calibration.protocol``), and after the fit its scores and classes (``lateral``,
  ``longitudinal``, ``behavior``). Rows with ``role = "anchor"`` are the paper's three presets
  simulated under the same protocol (``sample`` -1, -2, -3 for aggressive, moderate,
  conservative); ``"anchor_lateral"`` (-4, -5, -6) the moderate preset with each paper preset's
  MOBIL fields, ``"anchor_longitudinal"`` (-7, -8, -9) with its IDM fields: the anchors of the
  classifier's two axes (``axis_anchors``);
- ``presets.json``, ``figures/``, ``summary.md`` (``calibration.summary``).

Results do not depend on the number of workers or the executor: a sample's rows depend only on
its parameters and the protocol (fixed episode seeds), samples come from the seeded sampler, and
rows are sorted before anything is fitted.
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

from socialdrive.traffic import presets as _presets
from socialdrive.traffic.atomic import atomic_parquet
from socialdrive.traffic.checks import check_choice, check_int
from socialdrive.traffic.params import DriverParams

from .anchors import ANCHOR_IDS, ANCHOR_ROLES, axis_anchors  # noqa: F401 (the sweep's anchor rows)
from .parts import read_rows
from .protocol import Protocol, run_samples
from .ray_session import RayOptions, one_line, ray_session, scope, wait_one, with_address
from .space import SAMPLERS, ParameterSpace

CONFIG_FORMAT = "socialdrive/calibration-sweep"
CONFIG_VERSION = 2  # 2: lateral figures and the two axes' anchors
EXECUTORS = ("local", "ray")


@dataclass(frozen=True)
class SweepConfig:
    """Everything that determines a sweep's numbers (workers and executor do not)."""

    space: ParameterSpace = field(default_factory=ParameterSpace)
    protocol: Protocol = field(default_factory=Protocol)
    samples: int = 1000
    seeds: int = 3
    sampler: str = "lhs"
    seed: int = 0  # the sampler's seed

    def __post_init__(self):
        object.__setattr__(self, "samples", check_int("samples", self.samples, low=1))
        object.__setattr__(self, "seeds", check_int("seeds", self.seeds, low=1))
        check_choice("sampler", self.sampler, SAMPLERS)
        object.__setattr__(self, "seed", check_int("seed", self.seed, low=0))

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": CONFIG_FORMAT,
            "version": CONFIG_VERSION,
            "samples": self.samples,
            "seeds": self.seeds,
            "sampler": self.sampler,
            "seed": int(self.seed),
            "space": self.space.to_dict(),
            "protocol": self.protocol.to_dict(),
        }

    def sample_table(self) -> list[tuple[int, str, str, DriverParams]]:
        """(sample id, role, name, params) of every sample: the sweep's, then the anchors."""
        points = self.space.sample(self.samples, self.sampler, self.seed)
        rows = [(i, "sweep", "", p) for i, p in enumerate(points)]
        anchors = axis_anchors()
        for role, ids in ANCHOR_ROLES.items():
            for name, sid in ids.items():
                rows.append((sid, role, name, anchors[role][name]))
        return rows


# -- the worker side ---------------------------------------------------------------------------
def _limit_threads() -> None:
    """One thread per worker: workers are the parallelism (2 shared cores)."""
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    try:
        import torch

        torch.set_num_threads(1)
    except Exception:  # torch is not needed here; only limit it when present
        pass


def run_chunk(task: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Simulate and score one chunk of samples (runs in a worker; plain data in and out)."""
    _limit_threads()
    protocol = Protocol.from_dict(task["protocol"])
    params = [DriverParams.from_dict(p) for p in task["params"]]
    per_sample = run_samples(params, protocol, int(task["seeds"]))
    out = []
    for (sid, role, name), p, rows in zip(task["ids"], params, per_sample):
        for row in rows:
            out.append({"sample": int(sid), "role": role, "name": name, **p.to_dict(), **row})
    return out


# -- the directory -----------------------------------------------------------------------------
def _canonical(doc: Any) -> str:
    return json.dumps(doc, sort_keys=True, default=float)


def prepare_dir(config: SweepConfig, out_dir: str | os.PathLike) -> Path:
    """Create ``out_dir`` with ``config.json``, or check that it holds this configuration."""
    out = Path(out_dir)
    cfg_path = out / "config.json"
    doc = config.to_dict()
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {str(out)!r} exists and is not a directory")
    if cfg_path.exists():
        try:
            old = json.loads(cfg_path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError):
            raise ValueError(f"{str(cfg_path)!r} is corrupt; remove {str(out)!r} or choose another --out") from None
        if _canonical(old) != _canonical(json.loads(_canonical(doc))):
            diff = sorted(k for k in set(old) | set(doc) if _canonical(old.get(k)) != _canonical(doc.get(k)))
            raise ValueError(
                f"{str(out)!r} holds a sweep with a different configuration (differs in: "
                f"{', '.join(diff)}); use another --out, or the same options to resume"
            )
        return out
    if out.exists() and any(out.iterdir()):
        raise ValueError(
            f"{str(out)!r} is not empty and holds no calibration sweep (no config.json); choose a new or empty --out"
        )
    out.mkdir(parents=True, exist_ok=True)
    os.chmod(_presets.write_json_atomic(doc, cfg_path), 0o644)
    return out


# -- executors ---------------------------------------------------------------------------------
def _chunks(
    todo: Sequence[tuple[int, str, str, DriverParams]], size: int, protocol: Protocol, seeds: int
) -> list[dict[str, Any]]:
    tasks = []
    for i in range(0, len(todo), size):
        part = todo[i : i + size]
        tasks.append(
            {
                "ids": [(sid, role, name) for sid, role, name, _ in part],
                "params": [p.to_dict() for *_, p in part],
                "protocol": protocol.to_dict(),
                "seeds": seeds,
            }
        )
    return tasks


def _retry_note(task: Mapping[str, Any], attempt: int, retries: int, exc: BaseException) -> None:
    first = task["ids"][0][0] if task["ids"] else 0
    print(
        f"socialdrive calibrate: the chunk from sample {first} failed ({one_line(exc)}); retry {attempt} of {retries}",
        file=sys.stderr,
        flush=True,
    )


def _run_local(tasks, workers: int, retries: int = 0):
    """Yield each chunk's rows as it finishes (in-process for one worker, else a process pool);
    a failed chunk is retried ``retries`` times before the sweep stops with its error."""
    if workers <= 1:
        for task in tasks:
            for attempt in range(retries + 1):
                try:
                    rows = run_chunk(task)
                    break
                except Exception as exc:
                    if attempt == retries:
                        raise
                    _retry_note(task, attempt + 1, retries, exc)
            yield rows
        return
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    # spawn: workers start clean (no inherited threads or simulator state) on every platform.
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"), initializer=_limit_threads)
    try:
        pending = {pool.submit(run_chunk, t): (t, 0) for t in tasks}
        while pending:
            done, _ = wait(set(pending), return_when=FIRST_COMPLETED)
            for fut in done:
                task, attempt = pending.pop(fut)
                exc = fut.exception()
                if exc is None:
                    yield fut.result()
                elif attempt < retries:
                    _retry_note(task, attempt + 1, retries, exc)
                    pending[pool.submit(run_chunk, task)] = (task, attempt + 1)
                else:
                    raise exc
    finally:
        pool.shutdown(wait=False, cancel_futures=True)


def _run_ray(tasks, workers: int, ray_options: RayOptions):
    """Yield each chunk's rows as a Ray task returns them (plain data through the object store;
    only the caller writes files). Runs in the caller's session, or opens one (``ray_session``)."""
    with ray_session(ray_options, num_cpus=workers) as ray:
        remote = ray.remote(run_chunk).options(max_retries=0, **ray_options.task_options())
        pending = {remote.remote(t): (t, 0) for t in tasks}
        try:
            while pending:
                done, _ = wait_one(ray, list(pending))
                for ref in done:
                    task, attempt = pending.pop(ref)
                    try:
                        rows = ray.get(ref)
                    except Exception as exc:  # a task's error, or its worker or node lost
                        if attempt >= ray_options.retries:
                            # one line for the command (a ValueError is what it prints as one line);
                            # the finished chunks are already written
                            raise ValueError(
                                f"a chunk of samples failed on Ray ({one_line(exc)}); the finished ones are kept: "
                                f"rerun the same command to resume, or give --retries N"
                            ) from None
                        _retry_note(task, attempt + 1, ray_options.retries, exc)
                        pending[remote.remote(task)] = (task, attempt + 1)
                        continue
                    yield rows
        finally:
            for ref in pending:
                ray.cancel(ref, force=True)


def _stream(tasks, workers: int, executor: str, ray_options: RayOptions):
    if executor == "local":
        return _run_local(tasks, workers, ray_options.retries)
    return _run_ray(tasks, workers, ray_options)


def score_many_with(
    workers: int,
    executor: str,
    ray_address: str | None = None,
    chunk: int | None = None,
    ray_options: RayOptions | None = None,
):
    """A ``score_many(params, protocol, seeds)`` running on the sweep's executor: per parameter
    set its per-episode rows, in input order (for the fit's validation episodes)."""
    ray_options = with_address(ray_options, ray_address)

    def score_many(params: Sequence[DriverParams], protocol: Protocol, seeds: int) -> list[list[dict]]:
        todo = [(i, "validation", "", p) for i, p in enumerate(params)]
        size = int(chunk or default_chunk(protocol.backend))
        tasks = _chunks(todo, size, protocol, seeds)
        stream = _stream(tasks, workers, executor, ray_options)
        out: list[list[dict]] = [[] for _ in params]
        for rows in stream:
            for row in rows:
                out[row["sample"]].append(row)
        return [sorted(rows, key=lambda r: r["seed"]) for rows in out]

    return score_many


def default_chunk(backend: str) -> int:
    """Samples per task: the fast backend batches a chunk's episodes in one simulator."""
    return 32 if backend == "fast" else 1


def run_sweep(
    config: SweepConfig,
    out_dir: str | os.PathLike,
    workers: int = 1,
    executor: str = "local",
    ray_address: str | None = None,
    chunk: int | None = None,
    progress: bool = True,
    finish: bool = True,
    ray_options: RayOptions | None = None,
) -> dict[str, Any]:
    """Run (or resume) a sweep into ``out_dir`` and, with ``finish``, fit and write the results.

    Returns ``{"dir", "simulated", "skipped", "seconds", "samples_per_minute", ...}`` plus,
    when finished, the fit (``calibration.fit.finish``'s result). ``executor="ray"`` runs the
    sweep and the fit's validation episodes in one Ray session (``calibration.ray_session``):
    a running Ray (``ray.init`` already called), the cluster at ``ray_address`` or
    ``ray_options.address`` or ``RAY_ADDRESS`` (its workers need socialdrive installed, or
    ``ray_options.runtime_env``), or else a local one with ``workers`` CPUs. Chunks come back
    through the object store and only this process writes ``out_dir``; nothing is written when
    Ray is missing or the cluster does not answer. A failed chunk is retried
    ``ray_options.retries`` times (either executor). The local pool starts its workers with
    ``spawn``: a script calling this must guard its entry point with ``if __name__ == "__main__":``.
    """
    check_choice("executor", executor, EXECUTORS)
    workers = check_int("workers", workers, low=1)
    ray_options = with_address(ray_options, ray_address)
    size = int(chunk or default_chunk(config.protocol.backend))
    if size < 1:
        raise ValueError(f"chunk={chunk!r} must be >= 1")
    with scope(executor, ray_options, num_cpus=workers):  # one session for the sweep and the fit
        return _sweep(config, out_dir, workers, executor, size, chunk, progress, finish, ray_options)


def _sweep(
    config: SweepConfig,
    out_dir,
    workers: int,
    executor: str,
    size: int,
    chunk: int | None,
    progress: bool,
    finish: bool,
    ray_options: RayOptions,
) -> dict[str, Any]:
    out = prepare_dir(config, out_dir)
    table = config.sample_table()
    done = read_rows(out)
    finished = set()
    if len(done):
        counts = done.groupby("sample")["seed"].nunique()
        finished = set(int(s) for s, n in counts.items() if n >= config.seeds)
    todo = [t for t in table if t[0] not in finished]
    tasks = _chunks(todo, size, config.protocol, config.seeds)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(
            total=len(table), initial=len(table) - len(todo), unit="sample", desc="calibrate", dynamic_ncols=True
        )
    t0 = time.perf_counter()
    stream = _stream(tasks, workers, executor, ray_options)
    import pandas as pd

    n_done = 0
    try:
        for rows in stream:
            first = rows[0]["sample"] if rows else 0
            name = f"part-{'a' if first < 0 else 's'}{abs(first):07d}-{os.getpid()}-{time.time_ns()}.parquet"
            atomic_parquet(pd.DataFrame(rows), out / "parts" / name)
            k = len({r["sample"] for r in rows})
            n_done += k
            if bar is not None:
                bar.update(k)
    finally:
        if bar is not None:
            bar.close()
        close = getattr(stream, "close", None)
        if close:
            close()
    seconds = time.perf_counter() - t0
    result = {
        "dir": str(out),
        "simulated": n_done,
        "skipped": len(table) - len(todo),
        "seconds": seconds,
        "samples_per_minute": (60.0 * n_done / seconds) if n_done and seconds > 0 else float("nan"),
        "workers": workers,
        "executor": executor,
    }
    if finish:
        from .fit import finish as _finish

        result.update(
            _finish(config, out, score_many=score_many_with(workers, executor, chunk=chunk, ray_options=ray_options))
        )
    return result
