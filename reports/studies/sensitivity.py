"""Sensitivity of the altruistic gain to HV aggressiveness (H1): 1-D curves and the lateral x
longitudinal 2-D map of PG_safety and PG_efficiency (AV_S over AV_E)."""

from __future__ import annotations

import pandas as pd

from .. import figures, stats
from ..html import Figure, Section
from .common import Plan, Study, check_file, train, write_level_presets


class Sensitivity(Study, name="sensitivity", title="Sensitivity of the altruistic gain to aggressiveness (H1)"):
    def _train(self, grid, ctx, n_avs, mode, presets=None):
        if grid.get("train_behavior", "mixed") == "level" and presets is not None:
            return train(grid, scenario=grid["scenario"], behavior="moderate", presets=presets, n_avs=n_avs, mode=mode)
        return train(grid, scenario=grid["scenario"], behavior="mixed", n_avs=n_avs, mode=mode)

    def plan(self, grid, ctx) -> Plan:
        plan = Plan()
        base = check_file(grid, "presets", "presets file")
        scen = grid["scenario"]

        def cells(n, name, lat, lon, cell, **labels):
            """AV_S and AV_E against HVs that all drive at one (lateral, longitudinal) level."""
            pfile = write_level_presets(ctx, name, lat, lon, base)
            for mode in ("AV_S", "AV_E"):
                spec = self._train(grid, ctx, n, mode, pfile)
                cell_labels = {"n_avs": int(n), **labels, "mode": mode}
                self.add_cell(plan, grid, f"{cell} {mode}", spec, scen, "moderate", presets=pfile, **cell_labels)

        for n in grid["n_avs"]:
            for level in grid["levels"]:
                cells(
                    n, f"level_{level:g}", level, level, f"1d n_avs={n} level={level:g}", kind="1d", level=float(level)
                )
        n = grid.get("map_n_avs", grid["n_avs"][-1])
        for lat in grid.get("map_levels", []):
            for lon in grid["map_levels"]:
                cells(
                    n,
                    f"lat_{lat:g}_lon_{lon:g}",
                    lat,
                    lon,
                    f"2d lat={lat:g} lon={lon:g}",
                    kind="2d",
                    lateral=float(lat),
                    longitudinal=float(lon),
                )
        return plan

    @staticmethod
    def _figure(kind: str, pg, m: str, unit: str, ctx) -> Figure:
        """``m`` against the level (1-D, a curve per number of AVs) or over lateral x longitudinal (2-D)."""
        if kind == "1d":
            return Figure(
                f"{m} against aggressiveness, band = 95 % CI",
                str(
                    figures.curves(
                        pg,
                        "level",
                        m,
                        ctx.figures_dir / f"sensitivity_{m}.png",
                        f"{m} of AV_S over AV_E",
                        "HV aggressiveness (0 conservative, 1 aggressive)",
                        f"{m} [{unit}]",
                        group="n_avs",
                        lo=f"{m}_lo",
                        hi=f"{m}_hi",
                    )
                ),
            )
        piv = pg.pivot(index="lateral", columns="longitudinal", values=m)
        piv.index.name, piv.columns.name = "lateral (MOBIL)", "longitudinal (IDM)"
        return Figure(
            f"{m}: lateral (MOBIL, rows) x longitudinal (IDM, columns) aggressiveness",
            str(figures.map2d(piv, ctx.figures_dir / f"sensitivity_2d_{m}.png", f"{m} [{unit}]", f"{m} [{unit}]")),
        )

    def analyze(self, grid, ctx, df, plan) -> Section:
        intro = (
            "Aggressiveness level 0 = the conservative preset, 1 = the aggressive one, every field linear in "
            "between (the 2-D map varies the MOBIL and IDM fields separately). PG_safety = C(AV_E) - C(AV_S) "
            "in percentage points; PG_efficiency = (DT(AV_S) - DT(AV_E)) / DT(AV_E) in %. "
            f"Training: {'at each level' if grid.get('train_behavior') == 'level' else 'once on mixed HVs'}; "
            f"{grid['eval_episodes']} evaluation episodes per cell. (The paper's PG_safety also divides by "
            "N_episodes; with C already a share of episodes we keep the plain difference.)"
        )
        sec = self.section(plan, df, ctx, intro)
        if df.empty:
            return sec
        for kind, by, table, caption in (
            ("1d", ["n_avs", "level"], "sensitivity_pg", "performance gains against aggressiveness (95 % CI)"),
            ("2d", ["lateral", "longitudinal"], "sensitivity_pg_2d", "performance gains, lateral x longitudinal"),
        ):
            part = df[df["kind"] == kind]
            pg = stats.performance_gains(part, by) if not part.empty else part
            if pg.empty:
                continue
            nets = ctx.networks[ctx.networks["kind"] == kind] if ctx.networks is not None else None
            seed_pg = stats.seed_level_gains(nets, by)
            if not seed_pg.empty:  # the spread over training seeds beside the episode-level intervals
                pg = pg.merge(seed_pg, on=list(by), how="left")
            sec.tables.append(ctx.table(pg, table, caption, index=False))
            for m, unit in (("PG_safety", "pp"), ("PG_efficiency", "%")):
                sec.figures.append(self._figure(kind, pg, m, unit, ctx))
            if kind == "1d":
                sec.hypotheses.append(h1_over_networks(nets, pg))
        sec.notes.append(
            "The paper shows the sensitivity curves and the 2-D map as figures without numbers; it reports "
            "that the gain rises with aggressiveness for 2 and 4 AVs, more so longitudinally."
        )
        return sec


def paired_seed_gains(networks, by) -> pd.DataFrame:
    """One row per group of ``by`` and training seed: the gains of that seed's AV_S network over
    its AV_E network, PG_safety = 100 (C_E - C_S) [pp] and PG_efficiency = 100 (DT_S - DT_E) / DT_E
    [%]; a seed missing either arm is left out."""
    if networks is None or networks.empty or "train_seed" not in networks:
        return pd.DataFrame()
    cols = list(by) + ["train_seed"]
    s = networks[networks["mode"] == "AV_S"].set_index(cols)
    e = networks[networks["mode"] == "AV_E"].set_index(cols)
    both = s[["crash_rate", "distance_travelled_av"]].join(
        e[["crash_rate", "distance_travelled_av"]], lsuffix="_S", rsuffix="_E", how="inner"
    )
    out = pd.DataFrame(
        {
            "PG_safety": 100 * (both["crash_rate_E"] - both["crash_rate_S"]),
            "PG_efficiency": 100
            * (both["distance_travelled_av_S"] - both["distance_travelled_av_E"])
            / both["distance_travelled_av_E"],
        }
    )
    return out.reset_index()


def h1_over_networks(networks, pooled):
    """H1 on the training seeds' gains (``paired_seed_gains``: each network pair is one point of
    the Spearman series, so the spread over seeds enters the test), where every level has at
    least two seeds; else on the pooled per-level gains, and the summary says which."""
    per_seed = paired_seed_gains(networks, ["n_avs", "level"])
    if not per_seed.empty and per_seed.groupby(["n_avs", "level"]).size().min() >= 2:
        h = stats.h1(per_seed)
        seeds = per_seed["train_seed"].nunique()
        h.summary = f"{h.summary} (seed level: one point per training seed and level, {seeds} seeds)"
        h.statistics["unit"] = "network pair (training seed)"
        return h
    h = stats.h1(pooled)
    h.summary = f"{h.summary} (pooled per level: fewer than two training seeds per level)"
    h.statistics["unit"] = "level (pooled)"
    return h
