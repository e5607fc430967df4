"""Scripted ablations: a user-written grid of settings -> trainings, evaluations, tidy results, figures, page.

The grid file's format and its checks are ``reports.ablation_grid``: base settings, training
axes (each value trains a network), evaluation axes (the networks are tested on each value),
seeds, metrics and plots. The profile's shared settings (``reports/grids/profiles.toml``) come
first, then ``base``, then the axes' values, so a cell whose resolved training configuration
equals a study's trains nothing new: trainings are keyed by that configuration's hash
(``reports.specs``), and ``--reuse-runs`` (by default the profile's shipped networks) or the same
``--out`` share them.

Cells pool their training seeds: a rate (C, MF, completed) is k / n over every episode of every
seed with Wilson's 95 % interval; a mean (DT, speeds) is the episode-weighted mean of the seeds'
means with the normal interval of the pooled standard error (each seed's from its bootstrap
interval), so it measures the evaluation noise, not the spread between seeds (``seed_sd`` has
that).
"""

from __future__ import annotations

import json
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pandas as pd

from . import figures, stats
from .ablation_grid import DERIVED, METRICS, AblationGrid, Metric, axis_label, column, load_grid
from .html import Figure, Section, write_report
from .results import relative_paths, write_table
from .runner import Runner, cell_ray_options, run_meta
from .specs import EVAL_OPTIONS, REPO_ROOT, EvalSpec, TrainSpec, repo_path
from .studies.common import Context


# -- plan -----------------------------------------------------------------------------------------
def hv_presets(grid: AblationGrid, level: float, out_dir: Path) -> str:
    """A presets file whose three names all map to ``hv_from`` interpolated towards ``hv_to`` by
    ``level`` in ``hv_fields`` (``traffic.presets.interpolate``), so every HV drives that driver."""
    from socialdrive.traffic import presets as tp
    from socialdrive.traffic.params import LATERAL_FIELDS, LONGITUDINAL_FIELDS

    src = grid.files.get(grid.eval_base.get("presets")) or grid.train_base.get("presets") or None
    table = tp.load(src) if src else tp.paper()
    a, b = grid.eval_base.get("hv_from", "conservative"), grid.eval_base.get("hv_to", "aggressive")
    spec = grid.eval_base.get("hv_fields", "all")
    fields = (
        {"all": None, "lateral": LATERAL_FIELDS, "longitudinal": LONGITUDINAL_FIELDS}.get(spec)
        if isinstance(spec, str)
        else tuple(spec)
    )
    driver = tp.interpolate(table[a], table[b], float(level), fields)
    name = "hv_level_" + re.sub(
        r"[^0-9a-zA-Z_.-]", "_", f"{level:g}_{a}_{b}_{spec if isinstance(spec, str) else '-'.join(spec)}"
    )
    path = out_dir / "presets" / f"{name}.json"
    if not path.exists():  # the content (and so the evaluation's key) depends on the settings only
        tp.save(
            {k: driver for k in tp.NAMES},
            path,
            provenance={
                "made_by": "socialdrive ablate",
                "hv_level": float(level),
                "from": a,
                "to": b,
                "fields": spec,
                "base": str(src) if src else "paper Table 3",
            },
        )
    return str(path)


@dataclass
class Cell:
    point: dict[str, Any]
    seed: int
    train: TrainSpec
    evaluation: EvalSpec


def _show(v: Any) -> str:
    return (
        f"{v:g}" if isinstance(v, float) else (Path(v).stem if isinstance(v, str) and v.endswith(".json") else str(v))
    )


def plan(grid: AblationGrid, out_dir: Path) -> list[Cell]:
    """One ``Cell`` (a training and its evaluation) per point of the grid and training seed."""
    cells = []
    for point in grid.points():
        ev = {**grid.eval_base, **{k: point[k] for k in grid.eval_axes}}
        for seed in grid.train_seeds:
            spec = grid.training(point, seed)
            cfg = spec.resolved().get("resolved", {})
            presets = grid.files.get(ev.get("presets"))
            if "hv_level" in ev:
                presets = hv_presets(grid, ev["hv_level"], out_dir)
            label = ", ".join(f"{a}={_show(point[a])}" for a in grid.axes)
            labels = {a: (json.dumps(point[a]) if isinstance(point[a], list) else point[a]) for a in grid.axes}
            e = EvalSpec.make(
                f"ablation {grid.name}",
                f"{label}, seed={seed}",
                spec,
                ev.get("scenario", cfg.get("scenario", grid.train_base.get("scenario", "merge"))),
                ev.get("behavior", cfg.get("behavior", grid.train_base.get("behavior", "aggressive"))),
                grid.episodes,
                seed=grid.eval_seed,
                safe_th=ev.get("safe_th"),
                presets=presets,
                labels={**labels, "train_seed": seed},
                options={k: ev[k] for k in EVAL_OPTIONS if k in ev},
            )
            cells.append(Cell(point, seed, spec, e))
    return cells


# -- results: pooled cells, derived metrics -------------------------------------------------------
def pool(df: pd.DataFrame, grid: AblationGrid) -> pd.DataFrame:
    """One row per point of the grid: the training seeds' evaluations pooled (module docstring)."""
    need = {METRICS[m].column for m in ("C", "MF", "DT")} | {METRICS[m].column for m in grid.metrics if m in METRICS}
    rows = []
    for point in grid.points():
        mask = np.ones(len(df), bool)
        for a in grid.axes:
            mask &= (df[column(a)] == (json.dumps(point[a]) if isinstance(point[a], list) else point[a])).to_numpy()
        g = df[mask]
        if g.empty:
            continue
        n_i = g["episodes"].to_numpy(float)
        n = float(n_i.sum())
        row: dict[str, Any] = {column(a): point[a] for a in grid.axes}
        row.update(seeds=len(g), episodes=int(n))
        for col in sorted(need):
            if col not in g:
                continue
            v = g[col].to_numpy(float)
            if col in {m.column for m in METRICS.values() if m.rate}:
                k = float(np.round(v * n_i).sum())
                lo, hi = stats.wilson(int(k), int(n))
                row.update({col: k / n, f"{col}_lo": lo, f"{col}_hi": hi, col.replace("_rate", "_count"): int(k)})
            else:
                ok = np.isfinite(v)
                w = n_i[ok] / n_i[ok].sum() if ok.any() else n_i[ok]
                mean = float((w * v[ok]).sum()) if ok.any() else float("nan")
                if f"{col}_lo" in g:
                    se_i = (g[f"{col}_hi"].to_numpy(float) - g[f"{col}_lo"].to_numpy(float))[ok] / (2 * stats.Z95)
                    se = float(np.sqrt((w**2 * se_i**2).sum())) if ok.any() else float("nan")
                    if len(g) == 1:  # one seed: the evaluator's own (bootstrap) interval
                        lo, hi = float(g[f"{col}_lo"].iloc[0]), float(g[f"{col}_hi"].iloc[0])
                    else:
                        lo, hi = mean - stats.Z95 * se, mean + stats.Z95 * se
                else:
                    lo = hi = float("nan")
                row.update({col: mean, f"{col}_lo": lo, f"{col}_hi": hi})
                if len(g) > 1:
                    row[f"{col}_seed_sd"] = float(np.std(v[ok], ddof=1)) if ok.sum() > 1 else float("nan")
        rows.append(row)
    cells = pd.DataFrame(rows)
    if "A_error" in grid.metrics and not cells.empty:
        cells = _with_a_error(cells, grid)
    return cells


def _with_a_error(cells: pd.DataFrame, grid: AblationGrid) -> pd.DataFrame:
    """A_error per cell; DT_max over the cells with the same evaluation settings (the test domain)."""
    by = [column(a) for a in grid.eval_axes]
    dt = cells["distance_travelled_av"]
    dt_max = cells.groupby(by, sort=False)["distance_travelled_av"].transform("max") if by else dt.max()
    out = cells.assign(DT_max=dt_max)
    out["A_error"] = stats.a_error(100 * out["crash_rate"], dt, out["DT_max"])
    return out


def gains(cells: pd.DataFrame, grid: AblationGrid) -> pd.DataFrame:
    """PG_safety and PG_efficiency of AV_S over AV_E for every combination of the other axes."""
    by = [column(a) for a in grid.axes if a != "mode"]
    if not by:
        return stats.performance_gains(cells.assign(_all="all"), ["_all"]).drop(columns="_all")
    return stats.performance_gains(cells, by)


# -- the page -------------------------------------------------------------------------------------
def _ci(v: float, lo: float, hi: float, rate: bool) -> str:
    s = 100.0 if rate else 1.0
    if not np.isfinite(v):
        return "–"
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return f"{s * v:.3g}"
    return f"{s * v:.3g} [{s * lo:.3g}, {s * hi:.3g}]"


def _frame_of(metric: Metric, cells: pd.DataFrame, pg: pd.DataFrame | None) -> pd.DataFrame | None:
    if metric.column.startswith("PG_"):
        return pg
    return cells if metric.column in cells else None


def _facets(d: pd.DataFrame, fixed: Sequence[str], grid: AblationGrid, skip: Sequence[str] = ()):
    """(title suffix, file suffix, rows) per combination of the axes a plot does not show."""
    rest = [column(a) for a in grid.axes if column(a) not in fixed and a not in skip]
    if not rest:
        yield "", "", d
        return
    for keys, g in d.groupby(rest, sort=False):
        keys = keys if isinstance(keys, tuple) else (keys,)
        title = ", ".join(f"{c} = {_show(v)}" for c, v in zip(rest, keys))
        yield f" ({title})", "_" + re.sub(r"[^0-9a-zA-Z.]+", "_", title), g


def _numeric(values) -> bool:
    return all(isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) for v in values)


def _scaled(d: pd.DataFrame, m: Metric) -> pd.DataFrame:
    if not m.rate:
        return d
    d = d.copy()
    for c in (m.column, f"{m.column}_lo", f"{m.column}_hi"):
        if c in d:
            d[c] = 100.0 * d[c]
    return d


def _plot_figures(grid: AblationGrid, p: dict, cells: pd.DataFrame, pg, figdir: Path, i: int) -> tuple[list, list]:
    figs, tables = [], []
    for mname in p["metrics"]:
        for m in DERIVED[mname] if mname in DERIVED else (METRICS[mname],):
            d = _frame_of(m, cells, pg)
            if d is None or d.empty or m.column not in d:
                continue
            d = _scaled(d, m)
            has_ci = f"{m.column}_lo" in d and np.isfinite(d[f"{m.column}_lo"].to_numpy(float)).any()
            lo, hi = (f"{m.column}_lo", f"{m.column}_hi") if has_ci else (None, None)
            skip = ("mode",) if m.column.startswith("PG_") else ()
            fixed = [column(p[k]) for k in ("x", "y", "group") if k in p]
            for title_sfx, file_sfx, g in _facets(d, fixed, grid, skip):
                stem = f"{i:02d}_{p['kind']}_{m.column}{file_sfx}"
                ylabel = f"{mname if mname in METRICS else m.column} [{m.unit}]"
                if p["kind"] == "line":
                    x, grp = column(p["x"]), (column(p["group"]) if "group" in p else None)
                    if _numeric(g[x]):
                        png = figures.curves(
                            g,
                            x,
                            m.column,
                            figdir / f"{stem}.png",
                            f"{m.label}{title_sfx}",
                            axis_label(p["x"]),
                            ylabel,
                            group=grp,
                            lo=lo,
                            hi=hi,
                            hline=0.0 if m.column.startswith("PG_") else None,
                        )
                    else:  # a categorical axis (behaviour, scenario, mode): bars with their intervals
                        g = g if grp else g.assign(_all="all")
                        png = figures.bars(
                            g,
                            x,
                            grp or "_all",
                            m.column,
                            figdir / f"{stem}.png",
                            f"{m.label}{title_sfx}",
                            ylabel,
                            lo=lo,
                            hi=hi,
                            categories=list(dict.fromkeys(g[x])),
                        )
                    figs.append(
                        Figure(
                            f"{m.label} [{m.unit}] against {p['x']}"
                            + (f", a line per {p['group']}" if "group" in p else "")
                            + (", band = 95 % CI" if lo else "")
                            + title_sfx,
                            str(png),
                        )
                    )
                elif p["kind"] == "heatmap":
                    x, y = column(p["x"]), column(p["y"])
                    piv = g.pivot_table(index=y, columns=x, values=m.column, aggfunc="mean", sort=False)
                    piv.index = [_show(v) for v in piv.index]
                    piv.columns = [_show(v) for v in piv.columns]
                    piv.index.name, piv.columns.name = axis_label(p["y"]), axis_label(p["x"])
                    # a log colour scale (figures.heatmap's, with legible numbers) unless a value is negative
                    log = bool((piv.to_numpy(float)[np.isfinite(piv.to_numpy(float))] >= 0).all())
                    png = figures.heatmap(piv, figdir / f"{stem}.png", f"{m.label}{title_sfx}", ylabel, log=log)
                    figs.append(
                        Figure(
                            f"{m.label} [{m.unit}]: {p['y']} (rows) x {p['x']} (columns){title_sfx}"
                            f"{', log colour scale' if log else ''}; the table of cells has each one's "
                            "interval",
                            str(png),
                        )
                    )
                elif p["kind"] == "table" and "x" in p:
                    x, y = column(p["x"]), column(p["y"])
                    eps = "episodes" if "episodes" in g else ("episodes_S" if "episodes_S" in g else None)
                    txt = g.assign(
                        _v=[
                            _ci(r[m.column], r[lo] if lo else np.nan, r[hi] if hi else np.nan, False)
                            + (f" (n={int(r[eps])})" if eps else "")
                            for _, r in g.iterrows()
                        ]
                    )
                    piv = txt.pivot(index=y, columns=x, values="_v")
                    piv.index.name, piv.columns.name = p["y"], p["x"]
                    tables.append(
                        (
                            f"{m.label} [{m.unit}] [95 % CI] (episodes): {p['y']} (rows) x {p['x']} "
                            f"(columns){title_sfx}",
                            piv,
                            stem,
                        )
                    )
    return figs, tables


def cells_table(cells: pd.DataFrame, grid: AblationGrid) -> pd.DataFrame:
    """Every cell with its training seeds, episodes and each metric's value [95 % CI]."""
    cols = {column(a): cells[column(a)].map(_show) for a in grid.axes}
    out = pd.DataFrame({**cols, "seeds": cells["seeds"], "episodes": cells["episodes"]})
    for mname in grid.metrics:
        for m in DERIVED[mname] if mname in DERIVED else (METRICS[mname],):
            if m.column not in cells:
                continue
            lo, hi = cells.get(f"{m.column}_lo"), cells.get(f"{m.column}_hi")
            out[f"{mname if mname in METRICS else m.column} [{m.unit}]"] = [
                _ci(v, lo.iloc[j] if lo is not None else np.nan, hi.iloc[j] if hi is not None else np.nan, m.rate)
                for j, v in enumerate(cells[m.column])
            ]
    return out


def analyze(
    grid: AblationGrid, ctx: Context, df: pd.DataFrame, cells: pd.DataFrame, n_points: int, failures: list[str]
) -> Section:
    """The page's section: the figures and tables the grid's plots ask for, the table of every
    cell, the gains, and notes on what is missing."""
    axes_txt = "; ".join(
        f"{'training' if a in grid.train_axes else 'evaluation'} axis {a} = "
        f"{', '.join(_show(v) for v in grid.values[a])}"
        for a in grid.axes
    )
    base_txt = json.dumps({**grid.train_base, **({"eval": grid.eval_base} if grid.eval_base else {})}, default=str)
    intro = (f"{grid.description} " if grid.description else "") + (
        f"{axes_txt} ({grid.combine}); base {base_txt}; profile {grid.profile} (marl profile "
        f"{grid.settings['train_profile']} with {json.dumps(grid.settings.get('train', {}))}); "
        f"{len(grid.train_seeds)} training seed(s) {grid.train_seeds}, {grid.episodes} evaluation episodes per network "
        f"(seed {grid.eval_seed}). C, MF, completed: pooled over the seeds' episodes, Wilson 95 % CI; means: "
        "episode-weighted over the seeds, 95 % CI of the pooled evaluation standard error."
    )
    sec = Section("ablation", grid.title, intro)
    got = len(cells)
    if got < n_points:
        sec.notes.append(
            f"{n_points - got} of {n_points} cells have no result yet (failed or not run); rerun the same "
            f"command to resume (failures: failures.json)"
        )
    for f in failures[:10]:
        sec.notes.append(f"failed: {f}")
    for mname in grid.metrics:
        if mname in METRICS and (df.empty or METRICS[mname].column not in df):
            sec.notes.append(
                f"metric {mname!r} ({METRICS[mname].column}): the evaluation results have no such column"
                + ("" if df.empty else " (this version of `socialdrive evaluate` does not report it)")
                + "; not shown"
            )
    if cells.empty:
        return sec
    pg = gains(cells, grid) if "PG" in grid.metrics else None

    def add_table(caption, frame, name, index=True):
        sec.tables.append(ctx.table(frame, name, caption, index=index))

    for i, p in enumerate(grid.plots):
        if p["kind"] == "table" and "x" not in p:
            add_table(
                "every cell: training seeds, evaluation episodes and each metric [95 % CI]",
                cells_table(cells, grid),
                f"{i:02d}_cells",
                index=False,
            )
            continue
        figs, tabs = _plot_figures(grid, p, cells, pg, ctx.figures_dir, i)
        sec.figures += figs
        for caption, frame, stem in tabs:
            add_table(caption, frame, stem)
    if pg is not None and not pg.empty:
        add_table(
            "performance gains of AV_S over AV_E (95 % CI: Newcombe for PG_safety, delta method for PG_efficiency)",
            pg,
            "gains",
            index=False,
        )
    if pg is not None and pg.empty:
        sec.notes.append("PG: no pair of AV_S and AV_E cells with results yet")
    return sec


# -- run ------------------------------------------------------------------------------------------
def _shown(path: Path) -> str:
    """A path as the log shows it: relative to the repository when inside it."""
    try:
        return Path(path).resolve().relative_to(REPO_ROOT).as_posix()
    except ValueError:
        return str(path)


def _log(out_dir: Path, line: str, progress: bool) -> None:
    stamp = time.strftime("%Y-%m-%dT%H:%M:%S")
    with open(out_dir / "ablate.log", "a") as fh:
        fh.write(f"{stamp} {line}\n")
    if progress:
        print(f"socialdrive ablate: {line}", file=sys.stderr)


def run_ablation(
    grid_file: str | Path,
    out: str | Path,
    profile: str | None = None,
    workers: int | None = None,
    executor: str = "local",
    ray_address: str | None = None,
    reuse_runs: str | Path | None = None,
    progress: bool = True,
    backend: Any = None,
    run_cells: bool = True,
    ray_options: Any = None,
) -> dict[str, Any]:
    """Check the grid, run (or resume) its cells under ``out`` and write ``out/index.html``,
    ``out/report.md``, ``out/results.parquet|csv`` (one row per evaluation), ``out/cells.parquet|csv``
    (one row per cell, seeds pooled), ``out/tables/*.csv`` and ``out/figures/*.png``.
    ``backend`` replaces the CLI subprocesses (tests). ``executor="ray"``: the cells run in one
    Ray session (``ray_options``, a ``calibration.ray_session.RayOptions``; docs/ray.md), opened
    before anything is written, so Ray missing or a cluster that does not answer leaves ``out``
    untouched. Returns paths and counts."""
    from socialdrive.calibration.ray_session import scope

    t0 = time.time()
    grid = load_grid(grid_file, profile)  # every grid mistake surfaces here, before anything runs
    ray_options = cell_ray_options(executor, ray_options, ray_address)
    if workers is not None and int(workers) < 1:
        raise ValueError(f"--workers {workers} must be >= 1")
    workers = int(workers or grid.settings.get("workers", 1))
    if reuse_runs is None and grid.settings.get("reuse_runs"):
        default = repo_path(grid.settings["reuse_runs"])
        reuse_runs = default if default.is_dir() else None
    # the Ray session (for cells to run on Ray) connected, or failed, before anything is written
    with scope(executor if run_cells else "local", ray_options, num_cpus=workers):
        return _run_and_report(
            grid, grid_file, out, profile, workers, executor, ray_options, reuse_runs, progress, backend, run_cells, t0
        )


def _run_and_report(
    grid, grid_file, out, profile, workers, executor, ray_options, reuse_runs, progress, backend, run_cells, t0
) -> dict[str, Any]:
    from socialdrive.traffic.presets import write_json_atomic

    from .timings import Timings

    shown_out = str(out)
    out = Path(out).resolve()
    runner = Runner(
        out,
        grid.profile,
        backend=backend,
        workers=workers,
        executor=executor,
        progress=progress,
        reuse_runs=reuse_runs,
        ray_options=ray_options,
    )
    (out / "grid.toml").write_text(grid.path.read_text())  # what was asked, beside what came of it
    cells = plan(grid, out)
    trainings = list(dict.fromkeys(c.train for c in cells))
    evaluations = [c.evaluation for c in cells]
    command = f"socialdrive ablate {grid_file} --out {shown_out} --profile {grid.profile} --workers {workers}" + (
        f" --executor {executor}" if executor != "local" else ""
    )
    n_trained = sum(runner.is_trained(t) for t in trainings)
    n_evaluated = sum(runner.is_evaluated(e) for e in evaluations)
    n_reusable = sum(
        1
        for t in trainings
        if not runner.is_trained(t)
        and runner.reuse_runs is not None
        and (runner.reuse_runs / t.key / "model.pt").exists()
    )
    _log(
        out,
        f"{len(grid.points())} cells x {len(grid.train_seeds)} seed(s): {len(trainings)} trainings "
        f"({n_trained} finished before"
        + (f", {n_reusable} to copy from {_shown(runner.reuse_runs)}" if n_reusable else "")
        + f"), {len(evaluations)} evaluations ({n_evaluated} finished before)",
        progress,
    )
    clock = Timings(
        out / "timings.json", {"command": command, "workers": workers, "executor": executor, "run_cells": run_cells}, t0
    )
    failures: list[str] = []
    counts = {
        "trained": 0,
        "evaluated": 0,
        "skipped": 0,
        "finished_before": {"trainings": n_trained, "evaluations": n_evaluated},
    }
    if run_cells:
        rep = runner.run(trainings, evaluations)
        counts.update(trained=rep.trained, evaluated=rep.evaluated, skipped=rep.skipped)
        failures = rep.failure_lines()
        write_json_atomic(failures, out / "failures.json")
        _log(
            out,
            f"ran {rep.trained} trainings and {rep.evaluated} evaluations, skipped {rep.skipped} finished, "
            f"{len(failures)} failed, in {rep.wall_s:.0f} s",
            progress,
        )

    df = runner.results(evaluations)
    if not df.empty:
        by_key = {e.key: dict(e.labels) for e in evaluations}
        for a in [*grid.axes, "train_seed"]:  # the axes' values, over the runner's own columns of one name
            df[column(a)] = [by_key[k][a] for k in df["eval_key"]]
    write_table(relative_paths(df, out), out / "results")
    pooled = pool(df, grid) if not df.empty else pd.DataFrame()
    write_table(pooled, out / "cells")
    sec = analyze(
        grid,
        Context(out_dir=out, profile=grid.profile, runner=runner, workers=workers, progress=progress),
        df,
        pooled,
        len(grid.points()),
        failures,
    )
    timings = clock.finish(counts)
    facts = {
        "grid": str(grid_file),
        "profile": grid.profile,
        "cells with results": len(pooled),
        "evaluation episodes": int(df["episodes"].sum()) if not df.empty else 0,
        "trainings": len(trainings),
    }
    meta = run_meta(facts, workers, timings, command, failures)
    index, md = write_report([sec], out, title=f"socialdrive ablation — {grid.title}", meta=meta)
    return {
        "index": str(index),
        "report_md": str(md),
        "results": str(out / "results.parquet"),
        "failures": failures,
        "cells": len(pooled),
        "points": len(grid.points()),
        "wall_s": time.time() - t0,
        **counts,
    }
