"""Calibrated driver presets beside the paper's Table 3: a sweep per scenario
(``calibration.sweep.run_sweep``, resumed when rerun) or the shipped presets."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pandas as pd

from socialdrive.calibration.classify import shipped_presets

from ..html import Figure, Section
from .common import HV_BEHAVIORS, Plan, Study, check_file, paper_results


class Calibration(Study, name="calibration", title="Calibrated driver presets beside the paper's Table 3"):
    def plan(self, grid, ctx) -> Plan:
        for s in grid["scenarios"]:
            if grid.get("source", "sweep") == "shipped":
                check_file({**grid, "presets": str(shipped_presets(s))}, "presets", "shipped presets file")
        return Plan()

    def run(self, grid, ctx) -> list[str]:
        """Run (or resume) the sweep of ``socialdrive calibrate`` per scenario; the failures as messages.
        The grid's ``protocol`` table sets the protocol's fields (e.g. ``duration``), the rest keep
        the calibrate command's defaults."""
        from socialdrive.calibration.protocol import Protocol
        from socialdrive.calibration.space import ParameterSpace
        from socialdrive.calibration.sweep import SweepConfig, run_sweep

        failures = []
        if grid.get("source", "sweep") == "shipped":
            return failures
        for s in grid["scenarios"]:
            out = ctx.out_dir / "calibration" / s
            if (out / "presets.json").exists() and (out / "summary.md").exists():
                continue
            try:
                config = SweepConfig(
                    space=ParameterSpace.default(),
                    protocol=Protocol(scenario=s, **grid.get("protocol", {})),
                    samples=int(grid["samples"]),
                    seeds=int(grid["seeds"]),
                    sampler=grid.get("sampler", "lhs"),
                    seed=0,
                )
                # the sweep's own pool of worker processes is the parallelism
                run_sweep(config, out, workers=ctx.workers, progress=False)
            except Exception as exc:  # the rest of the report still runs
                failures.append(f"calibrate {s}: {exc}")
        return failures

    def presets_path(self, grid, ctx, s) -> Path:
        if grid.get("source", "sweep") == "shipped":
            return shipped_presets(s)
        return ctx.out_dir / "calibration" / s / "presets.json"

    def analyze(self, grid, ctx, df, plan) -> Section:
        from socialdrive.traffic import presets as tp

        src = (
            "the shipped calibration/presets/SCENARIO.json"
            if grid.get("source") == "shipped"
            else f"`socialdrive calibrate --samples {grid.get('samples')} --seeds {grid.get('seeds')} --sampler {grid.get('sampler', 'lhs')}`"
        )
        sec = Section(self.name, self.title, f"Presets from {src}, each field beside the paper's Table 3.")
        paper = paper_results()["presets"]
        fields = list(paper["aggressive"])
        for s in grid["scenarios"]:
            path = self.presets_path(grid, ctx, s)
            if not path.exists():
                sec.notes.append(f"{s}: no presets at {path} (calibration failed or not run)")
                continue
            doc = tp.read(path)
            rows = []
            for f in fields:
                row = {"field": f}
                for b in HV_BEHAVIORS:
                    p = doc["presets"].get(b)
                    row[f"{b}"] = getattr(p, f) if p is not None else float("nan")
                    row[f"{b} (paper)"] = paper[b][f]
                rows.append(row)
            sec.tables.append(
                ctx.table(
                    pd.DataFrame(rows).set_index("field"),
                    f"calibration_{s}",
                    f"{s}: calibrated presets beside the paper's Table 3",
                    note=f"provenance: {json.dumps(doc.get('provenance', {}))[:400]}",
                )
            )
            figdir = path.parent / "figures"
            for png in sorted(figdir.glob("*.png")) if figdir.is_dir() else []:
                dest = ctx.figures_dir / f"calibration_{s}_{png.name}"
                dest.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(png, dest)
                sec.figures.append(Figure(f"{s}: {png.stem.replace('_', ' ')} (from calibrate)", str(dest)))
        return sec
