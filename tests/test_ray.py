"""The ray executor as a cluster user meets it, in the default suite: a two-node Ray cluster
(``ray.cluster_utils.Cluster``) reached through the project's own session (``RAY_ADDRESS`` or
``--ray-address``); a tiny calibration and a small ablation give what the local pool gives; the
cells see only their own temporary directories (no shared filesystem); a worker killed mid-cell
is retried; Ray missing, a bad flag and an address that does not answer are one line each and
write nothing. Kept small: one cluster for the module, 1 CPU per node."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from helpers import SOCIALDRIVE, evaluate_json, run_cli
from test_ablate import CellBackend, write_grid

from socialdrive.calibration.protocol import Protocol
from socialdrive.calibration.ray_session import RAY_MISSING, RayOptions, ray_session
from socialdrive.calibration.space import ParameterSpace
from socialdrive.calibration.sweep import SweepConfig, run_sweep
from socialdrive.reports.ablate import run_ablation
from socialdrive.reports.runner import Runner
from socialdrive.reports.specs import EvalSpec, TrainSpec

#: two trainings, each evaluated once against HVs of a presets file the driver writes
GRID = """
title = "t"
metrics = ["C", "DT"]
[base]
scenario = "merge"
behavior = "mixed"
[base.eval]
hv_level = 0.5
[axes.train]
mode = ["AV_S", "AV_E"]
[seeds]
train = [0]
episodes = 20
"""


def calibrate_on_ray(out: Path, *flags: str) -> list[str]:
    """``calibrate`` of two samples on the merge road into ``out``, on the ray executor."""
    head = ("calibrate", "--scenario", "merge", "--samples", "2", "--out", str(out))
    return [*head, "--executor", "ray", *flags, "--no-progress"]


def tiny_sweep() -> SweepConfig:
    return SweepConfig(
        space=ParameterSpace(ranges={"time_headway": (0.5, 3.0), "politeness": (0.0, 1.0)}),
        protocol=Protocol(scenario="merge", duration=6.0, backend="fast"),
        samples=3,
        seeds=1,
        sampler="lhs",
        seed=2,
    )


class Light(CellBackend):
    """``CellBackend`` without what its base imports for the intervals (scipy, seconds per fresh
    worker): the same numbers through ``traffic.metrics``."""

    @staticmethod
    def result(n, k, dt, **extra):
        from socialdrive.traffic.metrics import wilson_interval

        return evaluate_json(n, k, dt, wilson_interval, **extra)


class Isolated(Light):
    """``CellBackend`` that fails when a cell is handed a path of the driver's results folder:
    on Ray a cell must work in its worker's temporary directory only."""

    def __init__(self, driver_dir: Path):
        super().__init__()
        self.driver_dir = str(driver_dir)

    def _check(self, *paths):
        for p in paths:
            if p is not None and str(p).startswith(self.driver_dir):
                raise AssertionError(f"a cell on Ray was given the driver's path {p}")

    def train(self, spec, run_dir, init_dir):
        self._check(run_dir, init_dir)
        super().train(spec, run_dir, init_dir)
        (run_dir / "model.pt").write_bytes(b"weights of " + spec.key.encode())

    def evaluate(self, spec, run_dir, log):
        self._check(run_dir, log, spec.presets)
        log.parent.mkdir(parents=True, exist_ok=True)
        log.write_text("evaluated\n")
        return super().evaluate(spec, run_dir, log)


class DiesOnce(Light):
    """Its first training kills the worker process that runs it (a lost worker), as ``kill -9``
    would; ``flag`` (a file) remembers that it happened."""

    def __init__(self, flag: Path):
        super().__init__()
        self.flag = str(flag)

    def train(self, spec, run_dir, init_dir):
        if not os.path.exists(self.flag):
            Path(self.flag).write_text("killed")
            os._exit(1)
        super().train(spec, run_dir, init_dir)


@pytest.fixture(scope="module")
def cluster():
    pytest.importorskip("ray")
    from ray import cloudpickle
    from ray.cluster_utils import Cluster

    # The fake backends reach the workers by value (socialdrive itself is installed): the
    # workers then need not import these test modules and what they import.
    for module in ("test_ablate", "test_ray", "helpers"):
        cloudpickle.register_pickle_by_value(sys.modules[module])
    c = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
    c.add_node(num_cpus=1)
    c.wait_for_nodes()
    yield c
    c.shutdown()


def test_ray_address_connects_to_the_cluster_without_local_arguments(cluster, monkeypatch):
    monkeypatch.setenv("RAY_ADDRESS", cluster.address)
    with ray_session(RayOptions(), num_cpus=7) as ray:  # num_cpus is for a local Ray only
        assert sum(n["Alive"] for n in ray.nodes()) == 2
        assert ray.cluster_resources()["CPU"] == 2
        with ray_session(RayOptions(), num_cpus=7):  # nested: the same session, nothing restarted
            assert ray.is_initialized()
        assert ray.is_initialized()
    assert not ray.is_initialized()  # shut down on exit (the cluster itself keeps running)


def test_calibration_through_ray_address_equals_the_local_pool(cluster, monkeypatch, tmp_path):
    local = run_sweep(tiny_sweep(), tmp_path / "local", workers=1, chunk=6, progress=False)
    monkeypatch.setenv("RAY_ADDRESS", cluster.address)
    remote = run_sweep(tiny_sweep(), tmp_path / "ray", workers=2, executor="ray", chunk=6, progress=False)
    assert remote["simulated"] == local["simulated"] == 3 + 9
    pd.testing.assert_frame_equal(
        pd.read_parquet(tmp_path / "local" / "sweep.parquet"), pd.read_parquet(tmp_path / "ray" / "sweep.parquet")
    )
    presets = [json.loads((tmp_path / d / "presets.json").read_text()) for d in ("local", "ray")]
    assert presets[0]["presets"] == presets[1]["presets"] and presets[0]["classifier"] == presets[1]["classifier"]
    assert remote["validation"] == local["validation"]


def test_ablation_on_two_nodes_equals_the_local_pool_and_shares_no_path(cluster, tmp_path):
    grid = write_grid(tmp_path, GRID)
    run_ablation(grid, tmp_path / "local", backend=Isolated(tmp_path / "nothing"), progress=False, workers=2)
    out = tmp_path / "ray"
    res = run_ablation(
        grid,
        out,
        backend=Isolated(out),
        progress=False,
        workers=2,
        executor="ray",
        ray_options=RayOptions(address=cluster.address),
    )
    assert res["failures"] == [] and res["trained"] == 2 and res["evaluated"] == 2
    pd.testing.assert_frame_equal(
        pd.read_parquet(tmp_path / "local" / "cells.parquet"), pd.read_parquet(out / "cells.parquet")
    )
    cols = ["mode", "episodes", "crash_rate", "distance_travelled_av", "checkpoint", "train_key"]
    pd.testing.assert_frame_equal(
        pd.read_parquet(tmp_path / "local" / "results.parquet")[cols], pd.read_parquet(out / "results.parquet")[cols]
    )
    for run in (out / "runs").iterdir():  # the workers' files came back, the driver wrote them
        local_run = tmp_path / "local" / "runs" / run.name
        for name in ("config.json", "model.pt", "spec.json"):
            assert (run / name).read_bytes() == (local_run / name).read_bytes(), name
        assert json.loads((run / "report_done.json").read_text())["key"] == run.name
    for ev in (tmp_path / "local" / "evals").glob("*.json"):
        mine, local = (json.loads(p.read_text())["result"] for p in (out / "evals" / ev.name, ev))
        # the run by its place in the results folder (not the worker's temporary copy), like the local pool's
        assert mine["checkpoint"].startswith("runs/")
        assert mine == local
        assert (out / "evals" / ev.name).with_suffix(".log").read_text() == "evaluated\n"
    assert not list(out.rglob("*.tmp*"))


class Fails(Light):
    def train(self, spec, run_dir, init_dir):
        raise RuntimeError(f"no luck for {spec.settings['mode']}")


def test_a_worker_killed_mid_cell_is_retried_and_a_failing_cell_reported_without_stopping_the_others(
    cluster, tmp_path, capsys
):
    ok, bad = (TrainSpec.make("smoke", {"episodes": 2, "scenario": "merge", "mode": m}) for m in ("AV_S", "AV_E"))
    evals = [EvalSpec.make("s", f"c{i}", t, "merge", "aggressive", 10) for i, t in enumerate((ok, bad))]

    class Mixed(DiesOnce):
        def train(self, spec, run_dir, init_dir):
            if spec.settings["mode"] == "AV_E":
                return Fails.train(self, spec, run_dir, init_dir)
            return super().train(spec, run_dir, init_dir)

    runner = Runner(
        tmp_path / "out",
        "smoke",
        backend=Mixed(tmp_path / "flag"),
        executor="ray",
        workers=2,
        ray_options=RayOptions(address=cluster.address, retries=1),
        progress=False,
    )
    rep = runner.run([ok, bad], evals)
    err = capsys.readouterr().err
    # the killed worker's cell ran again on a fresh worker and finished, its evaluation too
    assert (tmp_path / "flag").exists() and rep.trained == 1 and rep.evaluated == 1
    assert f"socialdrive: train:{ok.key} failed (" in err and "worker" in err.lower()
    # the failing one was tried twice, then reported as one line; its evaluation skipped
    assert f"socialdrive: train:{bad.key} failed (no luck for AV_E); retry 1 of 1" in err
    assert rep.failures == [
        (f"train:{bad.key}", "no luck for AV_E"),
        (f"eval:{evals[1].key}", "skipped: a training it depends on failed"),
    ]
    assert sorted(p.name for p in (tmp_path / "out" / "runs").iterdir()) == [ok.key]  # nothing half-written


def test_ray_missing_is_one_line_and_writes_nothing(capsys, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    grid = write_grid(tmp_path, GRID)
    for argv in (
        ["ablate", grid, "--out", tmp_path / "abl", "--executor", "ray"],
        ["report", "adaptation", "--out", tmp_path / "rep", "--executor", "ray"],
        calibrate_on_ray(tmp_path / "cal"),
    ):
        code, out, err = run_cli(capsys, *argv)
        assert code == 2 and out == "" and err.strip() == f"socialdrive {argv[0]}: error: {RAY_MISSING}", err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["grid.toml"]


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--ray-address", "10.0.0.1:6379"], "--ray-address needs --executor ray (got --executor local)"),
        (["--executor", "ray", "--ray-timeout", "0"], "--ray-timeout 0.0 must be a number > 0"),
        (["--executor", "ray", "--retries", "-1"], "--retries -1 must be an integer >= 0"),
        (["--executor", "ray", "--cpus-per-task", "-2"], "--cpus-per-task -2.0 must be a number >= 0"),
        (["--executor", "ray", "--ray-runtime-env", "{pip"], "--ray-runtime-env '{pip' is neither a JSON object"),
    ],
)
def test_bad_ray_flags_are_one_line_and_write_nothing(capsys, tmp_path, flags, message):
    grid = write_grid(tmp_path, GRID)
    code, out, err = run_cli(capsys, "ablate", grid, "--out", tmp_path / "abl", *flags)
    assert code == 2 and len(err.strip().splitlines()) == 1 and message in err, err
    assert not (tmp_path / "abl").exists()


def test_an_address_that_does_not_answer_fails_in_bounded_time_with_one_line(tmp_path):
    """A real command in its own process: Ray's connection attempt outlives the error there."""
    out = tmp_path / "cal"
    cmd = [*SOCIALDRIVE, *calibrate_on_ray(out, "--ray-address", "127.0.0.1:1", "--ray-timeout", "3")]
    t0 = time.monotonic()
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env={**os.environ, "RAY_ADDRESS": ""})
    elapsed = time.monotonic() - t0
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and "'127.0.0.1:1'" in lines[0], proc.stderr
    assert elapsed < 30 and not out.exists()


def test_the_workers_job_backend_returns_the_result_as_the_local_pool_reads_it(tmp_path, monkeypatch):
    """On Ray the job runs in the worker (``JobBackend``): its result must come back as the CLI
    backend's does (JSON read back, keys sorted), or the result tables' columns change order."""
    import socialdrive.reports.remote as remote

    def fake_run_job(job, log):
        log("evaluating")
        # as reports.jobs.run_job: the file with sorted keys, the dict in the evaluator's order
        Path(job.result_path).write_text(json.dumps({"z": 1, "episodes": 2, "a": 0.5}, sort_keys=True))
        return {"z": 1, "episodes": 2, "a": 0.5}

    monkeypatch.setattr(remote, "run_job", fake_run_job)
    t = TrainSpec.make("smoke", {"episodes": 2})
    spec = EvalSpec.make("s", "c", t, "merge", "aggressive", 2)
    log = tmp_path / "evals" / "k.log"
    result = remote.JobBackend().evaluate(spec, tmp_path / "runs" / "r", log)
    assert list(result) == ["a", "episodes", "z"]
    assert log.read_text().splitlines()[0].startswith("# reports.jobs evaluate in a Ray worker (host ")
    assert not (tmp_path / "evals" / "k.result.json").exists()
    with pytest.raises(ValueError, match="outside"):
        remote.store(tmp_path / "out", {"../escape.txt": b"x"})
