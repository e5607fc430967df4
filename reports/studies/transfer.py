"""Transfer learning (T1-T6): learning curves and episodes to a threshold of networks trained from
scratch or from another task."""

from __future__ import annotations

import json

import pandas as pd

from .. import figures, stats
from ..html import Figure, Section
from ..results import write_table
from ..specs import TrainSpec
from .common import Plan, Study, ci_text, train


class Transfer(Study, name="transfer", title="Transfer learning (T1–T6)"):
    def _source(self, grid, task):
        src = task.get("from", "")
        if not src:
            return None
        beh = grid.get("behavior", "mixed")
        if src == "drive":  # learning to drive in traffic without a mission (drive_set: the highway scenario)
            settings = {"scenario": task["scenario"], "behavior": beh, "mode": "AV_S", **grid.get("drive_set", {})}
            return train(grid, **settings)
        return train(grid, scenario=src, behavior=beh, mode="AV_S")

    def specs(self, grid):
        out = []
        beh = grid.get("behavior", "mixed")
        for task in grid["tasks"]:
            src = self._source(grid, task)
            spec = train(grid, scenario=task["scenario"], behavior=beh, mode="AV_S")
            if src is not None:
                spec = TrainSpec.make(spec.profile, spec.settings, init_from=src)
            out.append((task, src, spec))
        return out

    def plan(self, grid, ctx) -> Plan:
        plan = Plan()
        for task, src, spec in self.specs(grid):
            if src is not None:
                plan.trainings.append(src)
            beh, tid = grid.get("behavior", "mixed"), task["id"]
            self.add_cell(plan, grid, tid, spec, task["scenario"], beh, task=tid, label=task["label"])
        return plan

    def analyze(self, grid, ctx, df, plan) -> Section:
        metric, thr, window = grid.get("curve_metric", "return"), grid.get("threshold"), int(grid.get("window", 10))
        intro = (
            "T1 merging from scratch, T2 drive-to-merging, T3 exiting-to-merging, T4 exiting from scratch, "
            "T5 drive-to-exiting, T6 merging-to-exiting. 'Drive' pre-training: "
            f"{json.dumps(grid.get('drive_set', {}))} (no mission vehicle). Episodes to threshold: the first "
            f"training episode whose trailing mean ({window} episodes) of '{metric}' reaches {thr}."
        )
        sec = self.section(plan, df, ctx, intro)
        curves, rows = [], []
        for task, src, spec in self.specs(grid):
            path = ctx.runner.run_dir(spec) / "metrics.csv"
            if not path.exists():
                continue
            m = pd.read_csv(path)
            if metric not in m.columns or "episode" not in m.columns:
                sec.notes.append(f"{task['id']}: metrics.csv has no '{metric}' column")
                continue
            m = m.assign(task=f"{task['id']} {task['label']}")
            curves.append(m[["task", "episode", metric]])
            r = df[df["task"] == task["id"]] if not df.empty else df
            higher = grid.get("higher_is_better", True)
            rows.append(
                {
                    "task": task["id"],
                    "label": task["label"],
                    "from": task.get("from") or "scratch",
                    "training_episodes": int(m["episode"].max()),
                    "episodes_to_threshold": stats.episodes_to_threshold(
                        m["episode"], m[metric], float(thr), window, higher
                    )
                    if thr is not None
                    else float("nan"),
                    "final_" + metric: float(m[metric].tail(window).mean()),
                    "C_eval": ci_text(r.iloc[0], "crash_rate", scale=100) if not r.empty else "–",
                    "DT_eval": ci_text(r.iloc[0], "distance_travelled_av", 4) if not r.empty else "–",
                }
            )
        if rows:
            sec.tables.append(
                ctx.table(
                    pd.DataFrame(rows), "transfer", "transfer tasks: episodes to threshold and evaluation", index=False
                )
            )
        if curves:
            c = pd.concat(curves, ignore_index=True)
            write_table(c, ctx.tables_dir / "transfer_curves")
            for scen, ids in (("merging", ("T1", "T2", "T3")), ("exiting", ("T4", "T5", "T6"))):
                part = c[c["task"].str.split().str[0].isin(ids)]
                if not part.empty:
                    sec.figures.append(
                        Figure(
                            f"learning curves, {scen} tasks (trailing mean over {window}, band +- 1 sd)",
                            str(
                                figures.learning_curves(
                                    part,
                                    "episode",
                                    metric,
                                    "task",
                                    ctx.figures_dir / f"transfer_{scen}.png",
                                    f"transfer learning: {scen}",
                                    metric,
                                    window,
                                    thr,
                                )
                            ),
                        )
                    )
        sec.notes.append(
            "The paper shows the transfer curves as a figure without numbers; it reports faster learning "
            "with similar final performance."
        )
        return sec
