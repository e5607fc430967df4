"""Safety-threshold ablation (H3): AV_S trained and tested with each safe_th, C %, MF %, DT."""

from __future__ import annotations

import pandas as pd

from .. import figures, stats
from ..html import Figure, Section
from .common import Plan, Study, ci_column, pct, train


class Safety(Study, name="safety", title="Safety prioritizer: C % and DT against safe_th (H3)"):
    def plan(self, grid, ctx) -> Plan:
        plan = Plan()
        for th in map(float, grid["safe_th"]):
            spec = train(grid, scenario=grid["scenario"], behavior=grid["behavior"], mode="AV_S", safe_th=th)
            self.add_cell(
                plan, grid, f"safe_th={th:g}", spec, grid["scenario"], grid["behavior"], safe_th=th, threshold=th
            )
        return plan

    def analyze(self, grid, ctx, df, plan) -> Section:
        intro = (
            f"AV_S on ({grid['scenario']}, {grid['behavior']} HVs) trained and tested with each safe_th [s] "
            f"(0 = no prioritizer); {grid['eval_episodes']} evaluation episodes per threshold."
        )
        sec = self.section(plan, df, ctx, intro)
        if df.empty:
            return sec
        d = pct(pct(df, "crash_rate"), "mission_failure_rate").sort_values("threshold")
        show = pd.DataFrame(
            {
                "safe_th [s]": d["threshold"],
                "episodes": d["episodes"],
                "C % [CI]": ci_column(d, "crash_rate"),
                "MF % [CI]": ci_column(d, "mission_failure_rate"),
                "DT m [CI]": ci_column(d, "distance_travelled_av", 4),
            }
        )
        if "mission_completed_rate_lo" in d:  # results from before the paper layout lack it
            d = pct(d, "mission_completed_rate")
            show.insert(4, "completed % [CI]", ci_column(d, "mission_completed_rate"))
        sec.tables.append(
            ctx.table(
                show,
                "safety",
                "C %, MF % (authors' rule), missions completed and DT against safe_th (95 % CI)",
                index=False,
            )
        )
        sec.figures.append(
            Figure(
                "C % and DT against safe_th (95 % CI)",
                str(
                    figures.errorbars(
                        d,
                        "threshold",
                        [
                            ("crash_rate", "crash_rate_lo", "crash_rate_hi", "C [%]"),
                            ("distance_travelled_av", "distance_travelled_av_lo", "distance_travelled_av_hi", "DT [m]"),
                        ],
                        ctx.figures_dir / "safety.png",
                        "safety-threshold ablation",
                        "safe_th [s]",
                    )
                ),
            )
        )
        none, prio = df[df["threshold"] == 0.0], df[df["threshold"] == float(grid["h3_threshold"])]
        if not none.empty and not prio.empty:
            a, b = none.iloc[0], prio.iloc[0]
            sec.hypotheses.append(
                stats.h3(
                    int(a.crash_count),
                    int(a.episodes),
                    int(b.crash_count),
                    int(b.episodes),
                    float(a.distance_travelled_av),
                    float(b.distance_travelled_av),
                )
            )
        return sec
