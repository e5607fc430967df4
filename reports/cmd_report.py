"""``socialdrive report STUDY|all --profile P --out DIR``: run a study's grid and write the report.

Runs (or resumes) every cell the chosen studies' grids ask for under ``DIR`` (see
``reports.runner``), then writes ``DIR/index.html`` (self-contained) and ``DIR/report.md``, the
tidy results ``DIR/results/STUDY.parquet|csv``, every table as ``DIR/tables/*.csv``, every figure
as ``DIR/figures/*.png``, the hypotheses' verdicts as ``DIR/hypotheses.json`` and the wall time
of each invocation in ``DIR/timings.json``. A failed cell does not stop the others; it is listed
in ``DIR/failures.json`` and the exit status is 1. Rerunning the same command resumes.

    socialdrive report all --profile smoke --out runs/report-smoke
    socialdrive report adaptation,safety --profile standard --out runs/report-standard --workers 2
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from .profiles import PROFILES, STUDIES, check_profile, expand_studies, load_grid


def add_arguments(parser):
    parser.add_argument("study", help=f"a study ({', '.join(STUDIES)}), a comma-separated list, or all")
    parser.add_argument("--profile", default="smoke", help=f"scale: {', '.join(PROFILES)} (default smoke)")
    parser.add_argument("--out", required=True, help="results and report folder (resumed when rerun)")
    parser.add_argument("--workers", type=int, default=None, help="cells run at once (default: the profile's)")
    parser.add_argument("--executor", default="local", help="local (process per cell) or ray")
    parser.add_argument("--ray-address", default=None, help="a running Ray cluster (default: start a local one)")
    parser.add_argument("--reuse-runs", default=None, metavar="DIR",
                        help="take trained runs from DIR/KEY when their config matches (e.g. data/reference/standard/runs)")
    parser.add_argument("--report-only", action="store_true",
                        help="write the report from the finished cells without running anything")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--export-reference", default=None, metavar="DIR",
                        help="after the report, copy its tables, figures, results, page and the trained networks "
                             "(config.json, model.pt, metrics.csv per run) to DIR (e.g. data/reference/standard)")


#: what --export-reference copies: the report, its data, and per run the files evaluate needs
EXPORT_FILES = ("index.html", "report.md", "hypotheses.json", "timings.json", "failures.json", "manifest.json")
EXPORT_DIRS = ("tables", "figures", "results", "presets", "qualitative")  # qualitative: GIFs, trajectories
EXPORT_RUN_FILES = ("config.json", "model.pt", "metrics.csv", "spec.json", "report_done.json")


def export_reference(out: str | Path, dest: str | Path) -> Path:
    """Copy the publishable part of a results folder to ``dest`` (replacing what was there):
    the report and its data, and each finished run's network and config, so that
    ``socialdrive evaluate --checkpoint DEST/runs/KEY`` and ``report --reuse-runs DEST/runs`` work
    without training. Checkpoints with optimiser state, TensorBoard logs and evaluation logs stay."""
    import shutil
    out, dest = Path(out), Path(dest)
    tmp = dest.with_name(f".{dest.name}.tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    for name in EXPORT_FILES:
        if (out / name).exists():
            shutil.copyfile(out / name, tmp / name)
    for name in EXPORT_DIRS:
        if (out / name).is_dir():
            shutil.copytree(out / name, tmp / name, ignore=shutil.ignore_patterns("*.log"))
    for run in sorted((out / "runs").iterdir()) if (out / "runs").is_dir() else []:
        if not (run / "report_done.json").exists():
            continue  # unfinished training: nothing to ship
        (tmp / "runs" / run.name).mkdir(parents=True)
        for name in EXPORT_RUN_FILES:
            if (run / name).exists():
                shutil.copyfile(run / name, tmp / "runs" / run.name / name)
    if (out / "calibration").is_dir():
        for scen in (out / "calibration").iterdir():
            for name in ("presets.json", "summary.md"):
                if (scen / name).exists():
                    (tmp / "calibration" / scen.name).mkdir(parents=True, exist_ok=True)
                    shutil.copyfile(scen / name, tmp / "calibration" / scen.name / name)
    (tmp / "README.md").write_text(reference_readme(tmp))
    shutil.rmtree(dest, ignore_errors=True)
    tmp.rename(dest)
    return dest


def reference_readme(ref: Path) -> str:
    """What a reference folder holds, the command that made it, its wall time, the verdicts, and
    the headline tables (comparison and the paper's numbers when run, else what is there)."""
    import pandas as pd
    manifest = json.loads((ref / "manifest.json").read_text()) if (ref / "manifest.json").exists() else {}
    timings = json.loads((ref / "timings.json").read_text()) if (ref / "timings.json").exists() else {}
    hyps = json.loads((ref / "hypotheses.json").read_text()) if (ref / "hypotheses.json").exists() else []
    failures = json.loads((ref / "failures.json").read_text()) if (ref / "failures.json").exists() else []
    lines = [f"# Reference results: {manifest.get('profile', '?')} profile", "",
             "Made by (resumable; rerun the same command to continue an interrupted run):", "", "```"]
    commands = []
    for inv in timings.get("invocations", []):
        cmd = inv.get("command") or (f"socialdrive report {','.join(inv['studies'])} --profile "
                                     f"{manifest.get('profile')} --workers {inv['workers']}")
        if inv.get("run_cells") and cmd not in commands:
            commands.append(cmd)
    lines += commands
    lines += ["```", "",
              f"Wall time over all invocations: {timings.get('total_wall_s', float('nan')) / 60:.0f} min "
              f"({len(timings.get('invocations', []))} invocations; see timings.json). "
              f"Trained networks: {len(list((ref / 'runs').iterdir())) if (ref / 'runs').is_dir() else 0} "
              "(runs/KEY: config.json + model.pt; `socialdrive evaluate --checkpoint runs/KEY ...` works on them, "
              "and `socialdrive report ... --reuse-runs data/reference/PROFILE/runs` reuses them).", ""]
    if failures:
        lines += [f"Cells that failed or did not finish: {len(failures)} (failures.json).", ""]
    if hyps:
        lines += ["## Hypotheses (computed from these results)", ""]
        lines += [f"- **{h['name']}** ({h['verdict']}): {h['summary']}" for h in sorted(hyps, key=lambda h: h["name"])]
        lines.append("")
    for name, title in (("comparison", "Comparison with related architectures (ours beside the paper's C / MF / DT)"),
                        ("coordination", "SAA vs MAA, C % (ours beside the paper's)"),
                        ("safety", "Safety prioritizer: C %, MF %, DT against safe_th"),
                        ("sensitivity_pg", "Performance gains against aggressiveness")):
        path = ref / "tables" / f"{name}.csv"
        if path.exists():
            df = pd.read_csv(path)
            lines += [f"## {title}", "", "| " + " | ".join(map(str, df.columns)) + " |", "|" + "---|" * len(df.columns)]
            for row in df.itertuples(index=False):
                lines.append("| " + " | ".join(f"{v:.4g}" if isinstance(v, float) else str(v) for v in row) + " |")
            lines.append("")
    lines += ["Everything else: index.html (self-contained page), report.md, tables/*.csv, figures/*.png, "
              "results/STUDY.parquet|csv (tidy, one row per cell with its episodes and 95 % CIs).", ""]
    return "\n".join(lines)


class _Timings:
    """This invocation's entry in ``timings.json``, rewritten every ``every`` seconds while it runs,
    so an interrupted (even ``kill -9``) invocation still counts its wall time, to within ``every``."""

    def __init__(self, path: Path, entry: dict, t0: float, every: float = 30.0):
        import threading
        self.path, self.t0 = path, t0
        self.entry = {**entry, "started": time.strftime("%Y-%m-%dT%H:%M:%S"), "wall_s": 0.0, "finished": None}
        doc = self._read()
        self.index = len(doc["invocations"])
        self.lock = threading.Lock()
        self._write()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._tick, args=(every,), daemon=True)
        self.thread.start()

    def _read(self) -> dict:
        try:
            return json.loads(self.path.read_text())
        except (FileNotFoundError, json.JSONDecodeError):
            return {"invocations": []}

    def _write(self) -> dict:
        from .runner import write_json_atomic
        with self.lock:
            doc = self._read()
            inv = doc["invocations"]
            self.entry["wall_s"] = round(time.time() - self.t0, 1)
            if self.index < len(inv):
                inv[self.index] = self.entry
            else:
                inv.append(self.entry)
            doc["total_wall_s"] = round(sum(float(i.get("wall_s") or 0.0) for i in inv), 1)
            write_json_atomic(doc, self.path)
            return doc

    def _tick(self, every: float) -> None:
        while not self.stop.wait(every):
            self._write()

    def finish(self, counts: dict) -> dict:
        self.stop.set()
        self.entry.update(counts, finished=time.strftime("%Y-%m-%dT%H:%M:%S"))
        return self._write()


def build_report(studies: list[str], profile: str, out: str | Path, workers: int | None = None,
                 executor: str = "local", ray_address: str | None = None, run_cells: bool = True,
                 progress: bool = True, backend=None, grids_dir=None, reuse_runs=None) -> dict:
    """Plan, run and report; returns {"index": path, "report_md": path, "failures": [...], ...}.
    ``backend`` replaces the CLI subprocesses (tests); ``grids_dir`` another grid folder."""
    from .html import write_report
    from .runner import REPO_ROOT, Runner, write_json_atomic
    from .studies import STUDY_CLASSES, Context

    t0 = time.time()
    check_profile(profile)
    if executor not in ("local", "ray"):
        raise ValueError(f"unknown executor {executor!r}; accepted: local, ray")
    grids = {s: load_grid(s, profile, grids_dir) for s in studies}
    workers = int(workers or grids[studies[0]]["workers"])
    if reuse_runs is None and grids[studies[0]].get("reuse_runs"):
        # The profile's shipped networks (data/reference/PROFILE/runs): used when present, so the
        # report works without training; a fresh checkout without them simply trains.
        default = Path(grids[studies[0]]["reuse_runs"])
        default = default if default.is_absolute() else REPO_ROOT / default
        if default.is_dir():
            reuse_runs = default
        elif progress and run_cells:
            print(f"socialdrive report: no shipped runs at {default}; training what is missing", file=sys.stderr)
    shown_out = str(out)
    out = Path(out).resolve()  # subprocesses run in the repository; figures are embedded by path
    runner = Runner(out, profile, backend=backend, workers=workers, executor=executor, ray_address=ray_address,
                    progress=progress, reuse_runs=reuse_runs)
    ctx = Context(out_dir=out, profile=profile, runner=runner, workers=workers, progress=progress)
    objs = {s: STUDY_CLASSES[s]() for s in studies}
    plans = {s: objs[s].plan(grids[s], ctx) for s in studies}  # grid mistakes surface here, before any run

    command = (f"socialdrive report {','.join(studies) if studies != list(STUDIES) else 'all'} --profile {profile} "
               f"--out {shown_out} --workers {workers}" + (f" --executor {executor}" if executor != "local" else ""))
    clock = _Timings(out / "timings.json", {"command": command, "studies": studies, "workers": workers,
                                            "executor": executor, "run_cells": run_cells}, t0)
    failures: list[str] = []
    counts = {"trained": 0, "evaluated": 0, "skipped": 0}
    if run_cells:
        trainings = [t for p in plans.values() for t in p.trainings]
        evaluations = [e for p in plans.values() for e in p.evaluations]
        rep = runner.run(trainings, evaluations)
        counts = {"trained": rep.trained, "evaluated": rep.evaluated, "skipped": rep.skipped}
        failures += [f"{task}: {msg}" for task, msg in rep.failures]
        # The sweep feeds only the calibration section (trainings use the grids' presets), so it
        # runs after the cells rather than delaying them.
        if "calibration" in objs:
            failures += objs["calibration"].run(grids["calibration"], ctx)
        if "qualitative" in objs:
            failures += objs["qualitative"].run(grids["qualitative"], ctx)
        write_json_atomic(failures, out / "failures.json")

    sections, hypotheses, n_cells, n_episodes = [], [], 0, 0
    for s in studies:
        df = runner.results(plans[s].evaluations)
        if not df.empty:
            runner.write_results(s, df)
            n_cells += len(df)
            n_episodes += int(df["episodes"].sum())
        sec = objs[s].analyze(grids[s], ctx, df, plans[s])
        sections.append(sec)
        hypotheses += [h.to_dict() for h in sec.hypotheses]
    write_json_atomic(hypotheses, out / "hypotheses.json")

    wall = time.time() - t0
    timings = clock.finish(counts)

    meta = {"profile": profile, "studies": ", ".join(studies), "cells with results": n_cells,
            "evaluation episodes": n_episodes, "workers": workers,
            "wall time (all invocations)": f"{timings['total_wall_s']:.0f} s",
            "command": command}
    if failures:
        meta["failures"] = f"{len(failures)} (see failures.json)"
    index, md = write_report(sections, out, title=f"socialdrive report — {profile} profile", meta=meta)
    return {"index": str(index.resolve()), "report_md": str(md.resolve()), "failures": failures,
            "hypotheses": hypotheses, "wall_s": wall, **counts}


def run(args) -> int:
    studies = expand_studies(args.study)
    check_profile(args.profile)
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers {args.workers} must be >= 1")
    result = build_report(studies, args.profile, args.out, workers=args.workers, executor=args.executor,
                          ray_address=args.ray_address, run_cells=not args.report_only,
                          progress=not args.no_progress, reuse_runs=args.reuse_runs)
    for f in result["failures"]:
        print(f"socialdrive report: failed: {f}", file=sys.stderr)
    for h in result["hypotheses"]:
        print(f"{h['name']}: {h['summary']}", file=sys.stderr)
    if args.export_reference:
        dest = export_reference(args.out, args.export_reference)
        print(f"socialdrive report: reference results copied to {dest}", file=sys.stderr)
    print(result["index"])
    return 1 if result["failures"] else 0
