"""Copy the publishable part of a results folder (``socialdrive report --export-reference DIR``):
the report, its data and each finished run's network, so that ``socialdrive evaluate`` and
``report --reuse-runs`` work on the copy without training."""

from __future__ import annotations

import json
from pathlib import Path

#: what --export-reference copies: the report, its data, and per run the files evaluate needs
#: (not index.html: it repeats figures/ as base64; `report --report-only` writes it again)
EXPORT_FILES = ("report.md", "hypotheses.json", "timings.json", "failures.json", "manifest.json")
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
    lines = [
        f"# Reference results: {manifest.get('profile', '?')} profile",
        "",
        "Made by (resumable; rerun the same command to continue an interrupted run):",
        "",
        "```",
    ]
    commands = []
    for inv in timings.get("invocations", []):
        cmd = inv.get("command") or (
            f"socialdrive report {','.join(inv['studies'])} --profile "
            f"{manifest.get('profile')} --workers {inv['workers']}"
        )
        if inv.get("run_cells") and cmd not in commands:
            commands.append(cmd)
    lines += commands
    lines += [
        "```",
        "",
        f"Wall time over all invocations: {timings.get('total_wall_s', float('nan')) / 60:.0f} min "
        f"({len(timings.get('invocations', []))} invocations; see timings.json). "
        f"Trained networks: {len(list((ref / 'runs').iterdir())) if (ref / 'runs').is_dir() else 0} "
        "(runs/KEY: config.json + model.pt; `socialdrive evaluate --checkpoint runs/KEY ...` works on them, "
        "and `socialdrive report ... --reuse-runs data/reference/PROFILE/runs` reuses them).",
        "",
    ]
    if failures:
        lines += [f"Cells that failed or did not finish: {len(failures)} (failures.json).", ""]
    if hyps:
        lines += ["## Hypotheses (computed from these results)", ""]
        lines += [f"- **{h['name']}** ({h['verdict']}): {h['summary']}" for h in sorted(hyps, key=lambda h: h["name"])]
        lines.append("")
    for name, title in (
        ("comparison", "Comparison with related architectures (ours beside the paper's C / MF / DT)"),
        ("coordination", "SAA vs MAA, C % (ours beside the paper's)"),
        ("safety", "Safety prioritizer: C %, MF %, DT against safe_th"),
        ("sensitivity_pg", "Performance gains against aggressiveness"),
    ):
        path = ref / "tables" / f"{name}.csv"
        if path.exists():
            df = pd.read_csv(path)
            lines += [f"## {title}", "", "| " + " | ".join(map(str, df.columns)) + " |", "|" + "---|" * len(df.columns)]
            for row in df.itertuples(index=False):
                lines.append("| " + " | ".join(f"{v:.4g}" if isinstance(v, float) else str(v) for v in row) + " |")
            lines.append("")
    lines += [
        "Everything else: report.md (the page; the command above also writes the self-contained "
        "index.html, reusing the networks here: it evaluates again, it does not train), tables/*.csv, "
        "figures/*.png, results/STUDY.parquet|csv (tidy, one row per cell with its episodes and 95 % CIs).",
        "",
    ]
    return "\n".join(lines)
