"""Importance of social coordination: SAA (one altruistic AV) against MAA (all AV_S), C % per HV
behaviour beside the paper's table."""

from __future__ import annotations

import pandas as pd

from .. import figures
from ..html import Figure, Section, Table
from .common import HV_BEHAVIORS, Plan, Study, ci_text, mission_cells, paper_results, pct, speed_floor_note


class Coordination(Study, name="coordination", title="Importance of social coordination: SAA vs MAA"):
    def plan(self, grid, ctx) -> Plan:
        plan = Plan()
        for b in grid["behaviors"]:
            for label, mode in (("MAA", "AV_S"), ("SAA", "SAA")):
                self.add_trained_cell(plan, grid, label, b, {"mode": mode}, agents=label)
        return plan

    def analyze(self, grid, ctx, df, plan) -> Section:
        intro = (
            "MAA: every AV altruistic (AV_S); SAA: only av_0 altruistic, the others egoistic. "
            f"Scenario {grid['scenario']}, {grid['eval_episodes']} evaluation episodes per cell."
        )
        sec = self.section(plan, df, ctx, intro)
        paper = paper_results()["coordination"]
        if not df.empty:
            d = pct(df, "crash_rate")
            tab = d.pivot(index="agents", columns="behavior", values="crash_rate")
            cols = [b for b in grid["behaviors"] if b in tab.columns]
            show = pd.DataFrame(
                {
                    b: [
                        ci_text(d[(d.agents == a) & (d.behavior == b)].iloc[0], "crash_rate")
                        if not d[(d.agents == a) & (d.behavior == b)].empty
                        else "–"
                        for a in tab.index
                    ]
                    for b in cols
                },
                index=tab.index,
            )
            show.index.name = "agents"
            for b in cols:
                show[f"{b} (paper)"] = [paper.get(a, {}).get(b, float("nan")) for a in show.index]
            sec.tables.append(
                ctx.table(show, "coordination", "C % [95 % CI] per HV behaviour, ours beside the paper's")
            )
            missions = d.sort_values(["agents", "behavior"])
            missions = missions[["agents", "behavior", "episodes"]].assign(**mission_cells(missions))
            if len(missions.columns) > 3:
                sec.tables.append(
                    ctx.table(
                        missions,
                        "coordination_missions",
                        "the merger's mission per HV behaviour: MF % (authors' rule) and missions completed [95 % CI]",
                        index=False,
                    )
                )
            sec.figures.append(
                Figure(
                    "C % of MAA and SAA per HV behaviour (95 % CI)",
                    str(
                        figures.bars(
                            d,
                            "behavior",
                            "agents",
                            "crash_rate",
                            ctx.figures_dir / "coordination.png",
                            "SAA vs MAA",
                            "C [%]",
                            lo="crash_rate_lo",
                            hi="crash_rate_hi",
                            categories=cols,
                        )
                    ),
                )
            )
        ptab = pd.DataFrame({b: [paper[a][b] for a in paper] for b in HV_BEHAVIORS}, index=list(paper))
        ptab.index.name = "agents"
        sec.paper.append(Table("paper, table 'Importance of Social Coordination': C %", ptab))
        sec.notes += speed_floor_note(df)
        return sec
