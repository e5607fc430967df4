"""Comparison with related architectures: each approach's C %, MF %, DT per HV behaviour beside the
paper's comparison table."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd

from .. import figures
from ..html import Figure, Section, Table
from ..seeds import episode_files
from .common import HV_BEHAVIORS, Plan, Study, ci_text, paper_results, pct, speed_floor_note


class Comparison(Study, name="comparison", title="Comparison with related architectures"):
    def plan(self, grid, ctx) -> Plan:
        plan = Plan()
        for ap in grid["approaches"]:
            for b in grid["behaviors"]:
                self.add_trained_cell(
                    plan, grid, ap["key"], b, ap.get("set", {}), approach=ap["key"], approach_label=ap["label"]
                )
        return plan

    def analyze(self, grid, ctx, df, plan) -> Section:
        labels = {ap["key"]: ap["label"] for ap in grid["approaches"]}
        settings = "; ".join(f"{ap['label']}: {json.dumps(ap.get('set', {}))}" for ap in grid["approaches"])
        intro = (
            f"Each approach trained with the settings of its grid entry ({settings}) and evaluated on "
            f"{grid['eval_episodes']} episodes per HV behaviour, scenario {grid['scenario']}."
        )
        sec = self.section(plan, df, ctx, intro)
        paper = paper_results()["comparison"]
        if not df.empty:
            d = pct(pct(pct(df, "crash_rate"), "mission_failure_rate"), "mission_completed_rate")
            rows = []
            for key in labels:
                row = {"approach": labels[key]}
                for b in grid["behaviors"]:
                    r = d[(d.approach == key) & (d.behavior == b)]
                    if r.empty:
                        continue
                    r = r.iloc[0]
                    row[f"{b} C %"] = ci_text(r, "crash_rate")
                    row[f"{b} MF %"] = ci_text(r, "mission_failure_rate")
                    if "mission_completed_rate_lo" in r:  # results from before the paper layout lack it
                        row[f"{b} completed %"] = ci_text(r, "mission_completed_rate")
                    row[f"{b} DT m"] = ci_text(r, "distance_travelled_av", 4)
                    if key in paper and b in paper[key]:
                        c, mf, dt = paper[key][b]
                        row[f"{b} paper C/MF/DT"] = f"{c:g} / {mf:g} / {dt:g}"
                rows.append(row)
            sec.tables.append(
                ctx.table(
                    pd.DataFrame(rows).set_index("approach"),
                    "comparison",
                    "C %, MF % (authors' rule), missions completed, DT [95 % CI] per HV behaviour; "
                    "the paper's C / MF / DT beside ours",
                )
            )
            for metric, short, caption, title, unit in (
                ("crash_rate", "C", "C % per approach", "crashes", "C [%]"),
                ("distance_travelled_av", "DT", "DT per approach", "distance travelled", "DT [m]"),
            ):
                path = figures.bars(
                    d.assign(approach=d.approach.map(labels)),
                    "behavior",
                    "approach",
                    metric,
                    ctx.figures_dir / f"comparison_{short}.png",
                    f"comparison: {title}",
                    unit,
                    lo=f"{metric}_lo",
                    hi=f"{metric}_hi",
                    categories=[b for b in grid["behaviors"]],
                )
                sec.figures.append(Figure(f"{caption} and HV behaviour (95 % CI)", str(path)))
        dist = self.distribution_figure(grid, ctx, labels)
        if dist is not None:
            sec.figures.append(dist)
        prow = []
        for key, v in paper.items():
            prow.append(
                {"approach": v["label"], **{f"{b} C/MF/DT": "{:g} / {:g} / {:g}".format(*v[b]) for b in HV_BEHAVIORS}}
            )
        sec.paper.append(Table("paper, comparison table (C %, MF %, DT m)", pd.DataFrame(prow).set_index("approach")))
        sec.notes += speed_floor_note(df)
        return sec

    def distribution_figure(self, grid, ctx, labels) -> Figure | None:
        """Merge decision time and AV distance per approach, over every episode of every network,
        for the most aggressive behaviour of the grid (where the approaches differ most)."""
        nets = ctx.networks
        if nets is None or nets.empty:
            return None
        b = grid["behaviors"][0]
        tables = {}
        for key, label in labels.items():
            rows = nets[(nets.approach == key) & (nets.behavior == b)]
            files = [f for fs in episode_files(rows, ctx.out_dir).values() for f in fs]
            if files:
                tables[label] = pd.concat([pd.read_parquet(f) for f in files])
        if not tables:
            return None
        path = figures.distributions(
            tables,
            [
                ("mission_decision_time", "merge decision time [s]", np.arange(0, 18.5, 0.5)),
                ("distance_travelled_av", "AV distance per episode [m]", 40),
            ],
            ctx.figures_dir / "comparison_distributions.png",
            f"{grid['scenario']}, {b} HVs: every evaluation episode of every network",
        )
        return Figure(
            f"Distributions per approach ({b} HVs): merge decision time (episodes without a decision "
            "left out) and AV distance",
            str(path),
        )
