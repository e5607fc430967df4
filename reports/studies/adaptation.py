"""Domain adaptation (H2): AV_S trained in each domain, tested in each; C, DT and A_error matrices."""

from __future__ import annotations

from .. import figures, stats
from ..html import Figure, Section
from .common import Plan, Study, checkpoint_or_train, ci_column, domain, evaluation, mission_cells, speed_floor_note

#: the section's introduction (the grid's weights and episode count filled in)
INTRO = (
    "AV_S trained in each domain (rows) and tested in each domain (columns). "
    "A_error = w_s C + w_e 100 (1 - DT/DT_max), w_s = {w_s:.3g}, w_e = {w_e:.3g}, "
    "DT_max = the largest DT in the test domain's column; {episodes} episodes per cell."
)


class Adaptation(Study, name="adaptation", title="Domain adaptation (H2)"):
    def domains(self, grid):
        return [(s, b) for s in grid["scenarios"] for b in grid["behaviors"]]

    def plan(self, grid, ctx) -> Plan:
        plan = Plan()
        for ts, tb in self.domains(grid):
            spec = checkpoint_or_train(grid, domain(ts, tb), scenario=ts, behavior=tb, mode="AV_S")
            plan.trainings.append(spec)
            for es, eb in self.domains(grid):
                plan.evaluations.append(
                    evaluation(
                        grid,
                        self.name,
                        f"{domain(ts, tb)} -> {domain(es, eb)}",
                        spec,
                        es,
                        eb,
                        train_domain=domain(ts, tb),
                        test_domain=domain(es, eb),
                    )
                )
        return plan

    def analyze(self, grid, ctx, df, plan) -> Section:
        sec = self.section(
            plan, df, ctx, INTRO.format(w_s=grid["w_s"], w_e=grid["w_e"], episodes=grid["eval_episodes"])
        )
        if df.empty:
            return sec
        mats = stats.adaptation_matrices(df, grid["w_s"], grid["w_e"])
        for key, label, unit in (
            ("C", "crash rate C", "%"),
            ("DT", "distance travelled DT", "m"),
            ("A_error", "adaptation error A_error", "%"),
        ):
            m = mats[key]
            sec.tables.append(ctx.table(m, f"adaptation_{key}", f"{label} [{unit}]: train (rows) x test (columns)"))
            sec.figures.append(
                Figure(
                    f"Adaptation matrix: {label} [{unit}], log colour scale",
                    str(
                        figures.heatmap(
                            m, ctx.figures_dir / f"adaptation_{key}.png", f"{label} [{unit}]", f"{key} [{unit}]"
                        )
                    ),
                )
            )
        ci = df.assign(C=ci_column(df, "crash_rate", scale=100), DT=ci_column(df, "distance_travelled_av", 4))
        ci = ci[["train_domain", "test_domain", "episodes", "C", "DT"]].assign(**mission_cells(df))
        sec.tables.append(
            ctx.table(
                ci,
                "adaptation_cells",
                "every cell with its 95 % CI (C, MF (authors' rule), missions completed: Wilson; DT: bootstrap)",
                index=False,
            )
        )
        sec.hypotheses.append(stats.h2(mats["A_error"]))
        sec.notes += speed_floor_note(df)
        sec.notes.append(
            "The paper shows these matrices as figures only (no numbers); it reports the best A_error on "
            "the diagonal and the worst for conservative-trained AVs tested on aggressive HVs."
        )
        return sec
