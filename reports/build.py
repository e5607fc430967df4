"""Build the report: plan the chosen studies' grids, run (or resume) their cells, analyse and
write ``OUT/index.html`` + ``OUT/report.md`` (``socialdrive report``, ``socialdrive demo``).

Runs every cell the studies' grids ask for under ``OUT`` (see ``reports.runner``) and writes the
tidy results ``OUT/results/STUDY.parquet|csv``, every table as ``OUT/tables/*.csv``, every figure
as ``OUT/figures/*.png``, the hypotheses' verdicts as ``OUT/hypotheses.json`` and the wall time of
each invocation in ``OUT/timings.json``. A failed cell does not stop the others; it is listed in
``OUT/failures.json``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from .profiles import STUDIES, check_profile, load_grid
from .timings import Timings


def build_report(
    studies: list[str],
    profile: str,
    out: str | Path,
    workers: int | None = None,
    executor: str = "local",
    ray_address: str | None = None,
    run_cells: bool = True,
    progress: bool = True,
    backend=None,
    grids_dir=None,
    reuse_runs=None,
    train_overrides: dict | None = None,
    ray_options=None,
) -> dict:
    """Plan, run and report; returns {"index": path, "report_md": path, "failures": [...], ...}.
    ``backend`` replaces the CLI subprocesses (tests); ``grids_dir`` another grid folder;
    ``train_overrides``: flat training settings for every cell, on top of the grids' own.
    ``executor="ray"``: every cell and the calibration sweep run in one Ray session
    (``ray_options``; docs/ray.md), opened before anything is written."""
    from socialdrive.calibration.ray_session import scope
    from socialdrive.traffic.presets import write_json_atomic

    from .html import write_report
    from .runner import Runner, cell_ray_options, run_meta
    from .seeds import check_seeds, pool_seeds, seed_note, seed_table, with_seeds
    from .specs import repo_path
    from .studies import STUDY_CLASSES
    from .studies.common import Context

    check_profile(profile)
    ray_options = cell_ray_options(executor, ray_options, ray_address)
    # the Ray session (if any) is open before anything is written
    with scope(executor if run_cells else "local", ray_options, num_cpus=workers or None):
        t0 = time.time()
        grids = {s: load_grid(s, profile, grids_dir) for s in studies}
        for g in grids.values():
            g["train"] = {**g.get("train", {}), **(train_overrides or {})}
        workers = int(workers or grids[studies[0]]["workers"])
        if reuse_runs is None and grids[studies[0]].get("reuse_runs"):
            # The profile's shipped networks (data/reference/PROFILE/runs): used when present, so the
            # report works without training; a fresh checkout without them simply trains.
            default = repo_path(grids[studies[0]]["reuse_runs"])
            if default.is_dir():
                reuse_runs = default
            elif progress and run_cells:
                print(f"socialdrive report: no shipped runs at {default}; training what is missing", file=sys.stderr)
        shown_out = str(out)
        out = Path(out).resolve()  # subprocesses run in the repository; figures are embedded by path
        runner = Runner(
            out,
            profile,
            backend=backend,
            workers=workers,
            executor=executor,
            progress=progress,
            reuse_runs=reuse_runs,
            ray_options=ray_options,
        )
        ctx = Context(out_dir=out, profile=profile, runner=runner, workers=workers, progress=progress)
        objs = {s: STUDY_CLASSES[s]() for s in studies}
        plans = {s: objs[s].plan(grids[s], ctx) for s in studies}  # grid mistakes surface here, before any run
        for s in studies:  # a cell is a distribution over networks: one training per seed (reports.seeds)
            seeds = check_seeds(grids[s].get("train_seeds"), f"grid {grids[s]['grid_file']} [{profile}]")
            plans[s] = with_seeds(plans[s], seeds)

        command = (
            f"socialdrive report {','.join(studies) if studies != list(STUDIES) else 'all'} --profile {profile} "
            f"--out {shown_out} --workers {workers}"
            + (f" --executor {executor}" if executor != "local" else "")
            + "".join(f" --set {k}={v}" for k, v in (train_overrides or {}).items())
        )
        clock = Timings(
            out / "timings.json",
            {"command": command, "studies": studies, "workers": workers, "executor": executor, "run_cells": run_cells},
            t0,
        )
        failures: list[str] = []
        counts = {"trained": 0, "evaluated": 0, "skipped": 0}
        if run_cells:
            trainings = [t for p in plans.values() for t in p.trainings]
            evaluations = [e for p in plans.values() for e in p.evaluations]
            rep = runner.run(trainings, evaluations)
            counts = {"trained": rep.trained, "evaluated": rep.evaluated, "skipped": rep.skipped}
            failures += rep.failure_lines()
            # The sweep feeds only the calibration section (trainings use the grids' presets), so it
            # runs after the cells rather than delaying them.
            if "calibration" in objs:
                failures += objs["calibration"].run(grids["calibration"], ctx)
            if "qualitative" in objs:
                failures += objs["qualitative"].run(grids["qualitative"], ctx)
            write_json_atomic(failures, out / "failures.json")

        sections, hypotheses, n_cells, n_episodes = [], [], 0, 0
        for s in studies:
            networks = runner.results(plans[s].evaluations)  # one row per (cell, network)
            if not networks.empty:
                runner.write_results(s, networks)
                n_episodes += int(networks["episodes"].sum())
            df = pool_seeds(networks)
            n_cells += len(df)
            ctx.networks = networks
            sec = objs[s].analyze(grids[s], ctx, df, plans[s])
            if not df.empty:
                sec.notes += seed_note(df)
                sec.tables.append(
                    ctx.table(
                        seed_table(df),
                        f"{s}_networks",
                        "per cell: networks (training seeds); C % and MF % with the episode-level "
                        "95 % interval (Wilson, episodes as if independent) and the seed-level one "
                        "(bootstrap over networks); DT's seed-level interval; distinct outcomes; "
                        "how many networks fail fewer than half of their missions, where they split",
                    )
                )
            sections.append(sec)
            hypotheses += [h.to_dict() for h in sec.hypotheses]
        write_json_atomic(hypotheses, out / "hypotheses.json")

        wall = time.time() - t0
        timings = clock.finish(counts)

        facts = {
            "profile": profile,
            "studies": ", ".join(studies),
            "cells with results": n_cells,
            "evaluation episodes": n_episodes,
        }
        meta = run_meta(facts, workers, timings, command, failures)
        index, md = write_report(sections, out, title=f"socialdrive report — {profile} profile", meta=meta)
        return {
            "index": str(index.resolve()),
            "report_md": str(md.resolve()),
            "failures": failures,
            "hypotheses": hypotheses,
            "wall_s": wall,
            **counts,
        }
