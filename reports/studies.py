"""The studies of the paper's "Experiments and Results": grid -> cells -> tables, figures, verdicts.

Each study has ``plan(grid, ctx) -> Plan`` (the trainings and evaluations its grid asks for) and
``analyze(grid, ctx, results) -> Section``. Trainings are keyed by their resolved config, so the
AV_S run trained on (merge, aggressive) for the adaptation matrix is the one the coordination,
safety and comparison studies evaluate as well ("ours").

Conventions: a domain is labelled ``"scenario, behavior"``; AV_S is marl's ``mode = "AV_S"``
(phi = phi* of the training profile), AV_E is ``mode = "AV_E"`` (phi = 0), SAA ``mode = "SAA"``.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pandas as pd

from . import figures, stats
from .html import Figure, Section, Table
from .profiles import fingerprint
from traffic.scenarios import AV_TARGET_SPEEDS
from calibration.classify import shipped_presets
from traffic.atomic import atomic_write

from .runner import CLIBackend, EvalSpec, Runner, TrainSpec, write_table, REPO_ROOT

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib

PAPER_RESULTS = Path(__file__).resolve().parent / "paper_results.toml"
HV_BEHAVIORS = ("aggressive", "moderate", "conservative")


def paper_results() -> dict[str, Any]:
    with open(PAPER_RESULTS, "rb") as fh:
        return tomllib.load(fh)


@dataclass
class Plan:
    trainings: list[TrainSpec] = field(default_factory=list)
    evaluations: list[EvalSpec] = field(default_factory=list)


@dataclass
class Context:
    out_dir: Path
    profile: str
    runner: Runner
    workers: int = 1
    progress: bool = True

    @property
    def figures_dir(self) -> Path:
        return self.out_dir / "figures"

    @property
    def tables_dir(self) -> Path:
        return self.out_dir / "tables"

    def table(self, df: pd.DataFrame, name: str, caption: str, note: str = "", index: bool = True) -> Table:
        """Write ``tables/NAME.csv`` and return the report table."""
        self.tables_dir.mkdir(parents=True, exist_ok=True)
        path = self.tables_dir / f"{name}.csv"
        atomic_write(path, lambda tmp: df.to_csv(tmp, index=index))
        return Table(caption, df, note, csv=f"tables/{name}.csv")


# -- helpers shared by the studies ----------------------------------------------------------------
def domain(scenario: str, behavior: str) -> str:
    return f"{scenario}, {behavior}"


def check_file(grid: dict, key: str, what: str) -> str | None:
    """The grid's ``key`` as a path relative to the repository, checked to exist."""
    value = grid.get(key)
    if not value:
        return None
    path = Path(value)
    path = path if path.is_absolute() else REPO_ROOT / path
    if not path.exists():
        raise ValueError(f"grid {grid['grid_file']} [{grid['profile']}] refers to {what} {value!r} ({key}), "
                         f"which does not exist")
    return str(path)


def train(grid: dict, **settings) -> TrainSpec:
    """The TrainSpec of this grid's profile with the grid's common overrides plus ``settings``."""
    presets = check_file(grid, "presets", "presets file")
    overrides = {**grid.get("train", {}), **({"presets": presets} if presets else {}), **settings}
    spec = TrainSpec.make(grid["train_profile"], overrides)
    spec.key  # resolves now: an unknown or invalid key is a ValueError naming it, before any run
    return spec


def checkpoint_or_train(grid: dict, label: str, **settings) -> TrainSpec:
    """A shipped/existing run if the grid names one for ``label`` in its ``checkpoints`` table,
    else a training."""
    ckpts = grid.get("checkpoints", {})
    if label in ckpts:
        path = Path(ckpts[label])
        path = path if path.is_absolute() else REPO_ROOT / path
        if not (path / "config.json").exists():
            raise ValueError(f"grid {grid['grid_file']} [{grid['profile']}] refers to checkpoint {ckpts[label]!r} "
                             f"for {label!r}, which does not exist (no config.json there)")
        return TrainSpec.checkpoint(path)
    return train(grid, **settings)


def evaluation(grid: dict, study: str, cell: str, spec: TrainSpec, scenario: str, behavior: str,
               presets: str | None = None, safe_th: float | None = None, **labels) -> EvalSpec:
    if presets is None:
        presets = check_file(grid, "presets", "presets file")
    return EvalSpec.make(study, cell, spec, scenario, behavior, int(grid.get("eval_episodes", 10)),
                         seed=int(grid.get("eval_seed", 0)), safe_th=safe_th, presets=presets, labels=labels)


def pct(df: pd.DataFrame, col: str) -> pd.DataFrame:
    """Rates in [0, 1] -> % (value, lo, hi)."""
    out = df.copy()
    for c in (col, f"{col}_lo", f"{col}_hi"):
        if c in out:
            out[c] = 100.0 * out[c]
    return out


def with_ci(v: float, lo: float, hi: float, digits: int = 3) -> str:
    if not np.isfinite(v):
        return "–"
    return f"{v:.{digits}g} [{lo:.{digits}g}, {hi:.{digits}g}]"


def missing_note(plan: Plan, results: pd.DataFrame, ctx: Context) -> list[str]:
    got = len(results)
    want = len({e.cell for e in plan.evaluations})
    if got < want:
        return [f"{want - got} of {want} cells have no result yet (failed or not run); "
                f"rerun the same command to resume (failures are listed in {ctx.out_dir / 'failures.json'})"]
    return []


def speed_floor_note(results: pd.DataFrame) -> list[str]:
    """A note when the cells with conservative HVs crash in most episodes and the AVs under test
    could not drive slower than 20 m/s (``av_target_speeds``): conservative traffic slows below
    that, so those crash rates say more about the action grid than about the policy."""
    if results.empty or "behavior" not in results or "checkpoint" not in results:
        return []
    cons = results[results["behavior"] == "conservative"]
    if cons.empty or cons["crash_rate"].mean() < 0.5:
        return []
    floors = set()
    for ckpt in cons["checkpoint"].dropna().unique():
        try:
            cfg = json.loads((Path(ckpt) / "config.json").read_text())
        except (OSError, ValueError):
            continue
        floors.add(min(cfg.get("av_target_speeds") or AV_TARGET_SPEEDS))
    if not floors or min(floors) < 20.0:
        return []
    return [f"With conservative HVs the mean C is {100 * cons['crash_rate'].mean():.0f} % over {len(cons)} cells: the "
            f"AVs' slowest target speed is {min(floors):g} m/s (av_target_speeds), moved 5 m/s per policy step, and "
            "conservative traffic slows below it; the README's section on av_target_speeds has the measurements."]


def write_level_presets(ctx: Context, name: str, lateral: float, longitudinal: float,
                        base: str | None = None) -> str:
    """A presets file whose three names all map to one driver at the given lateral (MOBIL) and
    longitudinal (IDM) aggressiveness levels, so ``--behavior moderate --presets FILE`` puts that
    driver in every HV (train/evaluate accept only the preset names)."""
    from traffic import presets as tp
    table = tp.load(base) if base else tp.paper()
    driver = tp.aggressiveness(lateral, lateral=lateral, longitudinal=longitudinal, presets=table)
    path = ctx.out_dir / "presets" / f"{name}.json"
    if not path.exists():
        tp.save({k: driver for k in HV_BEHAVIORS}, path,
                provenance={"made_by": "socialdrive report (sensitivity)", "lateral_level": lateral,
                            "longitudinal_level": longitudinal, "base": base or "paper Table 3"})
    return str(path)


# -- adaptation -----------------------------------------------------------------------------------
class Adaptation:
    name = "adaptation"
    title = "Domain adaptation (H2)"

    def domains(self, grid):
        return [(s, b) for s in grid["scenarios"] for b in grid["behaviors"]]

    def plan(self, grid, ctx) -> Plan:
        plan = Plan()
        for ts, tb in self.domains(grid):
            spec = checkpoint_or_train(grid, domain(ts, tb), scenario=ts, behavior=tb, mode="AV_S")
            plan.trainings.append(spec)
            for es, eb in self.domains(grid):
                plan.evaluations.append(evaluation(grid, self.name, f"{domain(ts, tb)} -> {domain(es, eb)}", spec, es, eb,
                                                   train_domain=domain(ts, tb), test_domain=domain(es, eb)))
        return plan

    def analyze(self, grid, ctx, df, plan) -> Section:
        sec = Section(self.name, self.title,
                      "AV_S trained in each domain (rows) and tested in each domain (columns). "
                      f"A_error = w_s C + w_e 100 (1 - DT/DT_max), w_s = {grid['w_s']:.3g}, w_e = {grid['w_e']:.3g}, "
                      f"DT_max = the largest DT in the test domain's column; {grid['eval_episodes']} episodes per cell.")
        sec.notes += missing_note(plan, df, ctx)
        if df.empty:
            return sec
        mats = stats.adaptation_matrices(df, grid["w_s"], grid["w_e"])
        for key, label, unit in (("C", "crash rate C", "%"), ("DT", "distance travelled DT", "m"),
                                 ("A_error", "adaptation error A_error", "%")):
            m = mats[key]
            sec.tables.append(ctx.table(m, f"adaptation_{key}", f"{label} [{unit}]: train (rows) x test (columns)"))
            sec.figures.append(Figure(f"Adaptation matrix: {label} [{unit}], log colour scale",
                                      str(figures.heatmap(m, ctx.figures_dir / f"adaptation_{key}.png",
                                                          f"{label} [{unit}]", f"{key} [{unit}]"))))
        ci = df.assign(C=[with_ci(100 * r.crash_rate, 100 * r.crash_rate_lo, 100 * r.crash_rate_hi) for r in df.itertuples()],
                       DT=[with_ci(r.distance_travelled_av, r.distance_travelled_av_lo, r.distance_travelled_av_hi, 4)
                           for r in df.itertuples()])
        sec.tables.append(ctx.table(ci[["train_domain", "test_domain", "episodes", "C", "DT"]],
                                    "adaptation_cells", "every cell with its 95 % CI (C: Wilson, DT: bootstrap)",
                                    index=False))
        sec.hypotheses.append(stats.h2(mats["A_error"]))
        sec.notes += speed_floor_note(df)
        sec.notes.append("The paper shows these matrices as figures only (no numbers); it reports the best A_error on "
                         "the diagonal and the worst for conservative-trained AVs tested on aggressive HVs.")
        return sec


# -- sensitivity ----------------------------------------------------------------------------------
class Sensitivity:
    name = "sensitivity"
    title = "Sensitivity of the altruistic gain to aggressiveness (H1)"

    def _train(self, grid, ctx, n_avs, mode, presets=None):
        if grid.get("train_behavior", "mixed") == "level" and presets is not None:
            return train(grid, scenario=grid["scenario"], behavior="moderate", presets=presets, n_avs=n_avs, mode=mode)
        return train(grid, scenario=grid["scenario"], behavior="mixed", n_avs=n_avs, mode=mode)

    def plan(self, grid, ctx) -> Plan:
        plan = Plan()
        base = check_file(grid, "presets", "presets file")
        scen = grid["scenario"]
        for n in grid["n_avs"]:
            for level in grid["levels"]:
                pfile = write_level_presets(ctx, f"level_{level:g}", level, level, base)
                for mode in ("AV_S", "AV_E"):
                    spec = self._train(grid, ctx, n, mode, pfile)
                    plan.trainings.append(spec)
                    plan.evaluations.append(evaluation(grid, self.name, f"1d n_avs={n} level={level:g} {mode}", spec, scen,
                                                       "moderate", presets=pfile, kind="1d", n_avs=int(n),
                                                       level=float(level), mode=mode))
        n = grid.get("map_n_avs", grid["n_avs"][-1])
        for lat in grid.get("map_levels", []):
            for lon in grid["map_levels"]:
                pfile = write_level_presets(ctx, f"lat_{lat:g}_lon_{lon:g}", lat, lon, base)
                for mode in ("AV_S", "AV_E"):
                    spec = self._train(grid, ctx, n, mode, pfile)
                    plan.trainings.append(spec)
                    plan.evaluations.append(evaluation(grid, self.name, f"2d lat={lat:g} lon={lon:g} {mode}", spec, scen,
                                                       "moderate", presets=pfile, kind="2d", n_avs=int(n),
                                                       lateral=float(lat), longitudinal=float(lon), mode=mode))
        return plan

    def analyze(self, grid, ctx, df, plan) -> Section:
        sec = Section(self.name, self.title,
                      "Aggressiveness level 0 = the conservative preset, 1 = the aggressive one, every field linear in "
                      "between (the 2-D map varies the MOBIL and IDM fields separately). PG_safety = C(AV_E) - C(AV_S) "
                      "in percentage points; PG_efficiency = (DT(AV_S) - DT(AV_E)) / DT(AV_E) in %. "
                      f"Training: {'at each level' if grid.get('train_behavior') == 'level' else 'once on mixed HVs'}; "
                      f"{grid['eval_episodes']} evaluation episodes per cell. (The paper's PG_safety also divides by "
                      "N_episodes; with C already a share of episodes we keep the plain difference.)")
        sec.notes += missing_note(plan, df, ctx)
        if df.empty:
            return sec
        one = df[df["kind"] == "1d"]
        if not one.empty:
            pg = stats.performance_gains(one, ["n_avs", "level"])
            if not pg.empty:
                sec.tables.append(ctx.table(pg, "sensitivity_pg", "performance gains against aggressiveness (95 % CI)", index=False))
                for m, unit in (("PG_safety", "pp"), ("PG_efficiency", "%")):
                    sec.figures.append(Figure(f"{m} against aggressiveness, band = 95 % CI",
                                              str(figures.curves(pg, "level", m, ctx.figures_dir / f"sensitivity_{m}.png",
                                                                 f"{m} of AV_S over AV_E", "HV aggressiveness (0 conservative, 1 aggressive)",
                                                                 f"{m} [{unit}]", group="n_avs", lo=f"{m}_lo", hi=f"{m}_hi"))))
                sec.hypotheses.append(stats.h1(pg))
        two = df[df["kind"] == "2d"]
        if not two.empty:
            pg2 = stats.performance_gains(two, ["lateral", "longitudinal"])
            if not pg2.empty:
                sec.tables.append(ctx.table(pg2, "sensitivity_pg_2d", "performance gains, lateral x longitudinal", index=False))
                for m, unit in (("PG_safety", "pp"), ("PG_efficiency", "%")):
                    piv = pg2.pivot(index="lateral", columns="longitudinal", values=m)
                    piv.index.name, piv.columns.name = "lateral (MOBIL)", "longitudinal (IDM)"
                    sec.figures.append(Figure(f"{m}: lateral (MOBIL, rows) x longitudinal (IDM, columns) aggressiveness",
                                              str(figures.map2d(piv, ctx.figures_dir / f"sensitivity_2d_{m}.png",
                                                                f"{m} [{unit}]", f"{m} [{unit}]"))))
        sec.notes.append("The paper shows the sensitivity curves and the 2-D map as figures without numbers; it reports "
                         "that the gain rises with aggressiveness for 2 and 4 AVs, more so longitudinally.")
        return sec


# -- coordination ---------------------------------------------------------------------------------
class Coordination:
    name = "coordination"
    title = "Importance of social coordination: SAA vs MAA"

    def plan(self, grid, ctx) -> Plan:
        plan = Plan()
        scen = grid["scenario"]
        for b in grid["behaviors"]:
            tb = b if grid.get("train_behavior", "same") == "same" else "mixed"
            for label, mode in (("MAA", "AV_S"), ("SAA", "SAA")):
                spec = checkpoint_or_train(grid, f"{label} {tb}", scenario=scen, behavior=tb, mode=mode)
                plan.trainings.append(spec)
                plan.evaluations.append(evaluation(grid, self.name, f"{label} {b}", spec, scen, b, agents=label))
        return plan

    def analyze(self, grid, ctx, df, plan) -> Section:
        sec = Section(self.name, self.title,
                      "MAA: every AV altruistic (AV_S); SAA: only av_0 altruistic, the others egoistic. "
                      f"Scenario {grid['scenario']}, {grid['eval_episodes']} evaluation episodes per cell.")
        sec.notes += missing_note(plan, df, ctx)
        paper = paper_results()["coordination"]
        if not df.empty:
            d = pct(df, "crash_rate")
            tab = d.pivot(index="agents", columns="behavior", values="crash_rate")
            cols = [b for b in grid["behaviors"] if b in tab.columns]
            show = pd.DataFrame({b: [with_ci(*d[(d.agents == a) & (d.behavior == b)][["crash_rate", "crash_rate_lo", "crash_rate_hi"]].iloc[0])
                                     if not d[(d.agents == a) & (d.behavior == b)].empty else "–" for a in tab.index]
                                 for b in cols}, index=tab.index)
            show.index.name = "agents"
            for b in cols:
                show[f"{b} (paper)"] = [paper.get(a, {}).get(b, float("nan")) for a in show.index]
            sec.tables.append(ctx.table(show, "coordination", "C % [95 % CI] per HV behaviour, ours beside the paper's"))
            sec.figures.append(Figure("C % of MAA and SAA per HV behaviour (95 % CI)",
                                      str(figures.bars(d, "behavior", "agents", "crash_rate", ctx.figures_dir / "coordination.png",
                                                       "SAA vs MAA", "C [%]", lo="crash_rate_lo", hi="crash_rate_hi",
                                                       categories=cols))))
        ptab = pd.DataFrame({b: [paper[a][b] for a in paper] for b in HV_BEHAVIORS}, index=list(paper))
        ptab.index.name = "agents"
        sec.paper.append(Table("paper, table 'Importance of Social Coordination': C %", ptab))
        sec.notes += speed_floor_note(df)
        return sec


# -- transfer -------------------------------------------------------------------------------------
class Transfer:
    name = "transfer"
    title = "Transfer learning (T1–T6)"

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
            plan.trainings.append(spec)
            plan.evaluations.append(evaluation(grid, self.name, task["id"], spec, task["scenario"], grid.get("behavior", "mixed"),
                                               task=task["id"], label=task["label"]))
        return plan

    def analyze(self, grid, ctx, df, plan) -> Section:
        metric, thr, window = grid.get("curve_metric", "return"), grid.get("threshold"), int(grid.get("window", 10))
        sec = Section(self.name, self.title,
                      "T1 merging from scratch, T2 drive-to-merging, T3 exiting-to-merging, T4 exiting from scratch, "
                      "T5 drive-to-exiting, T6 merging-to-exiting. 'Drive' pre-training: "
                      f"{json.dumps(grid.get('drive_set', {}))} (no mission vehicle). Episodes to threshold: the first "
                      f"training episode whose trailing mean ({window} episodes) of '{metric}' reaches {thr}.")
        sec.notes += missing_note(plan, df, ctx)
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
            rows.append({"task": task["id"], "label": task["label"], "from": task.get("from") or "scratch",
                         "training_episodes": int(m["episode"].max()),
                         "episodes_to_threshold": stats.episodes_to_threshold(m["episode"], m[metric], float(thr), window, higher)
                         if thr is not None else float("nan"),
                         "final_" + metric: float(m[metric].tail(window).mean()),
                         "C_eval": with_ci(*(100 * r[["crash_rate", "crash_rate_lo", "crash_rate_hi"]].iloc[0])) if not r.empty else "–",
                         "DT_eval": with_ci(*r[["distance_travelled_av", "distance_travelled_av_lo", "distance_travelled_av_hi"]].iloc[0], 4)
                         if not r.empty else "–"})
        if rows:
            sec.tables.append(ctx.table(pd.DataFrame(rows), "transfer", "transfer tasks: episodes to threshold and evaluation", index=False))
        if curves:
            c = pd.concat(curves, ignore_index=True)
            write_table(c, ctx.tables_dir / "transfer_curves")
            for scen, ids in (("merging", ("T1", "T2", "T3")), ("exiting", ("T4", "T5", "T6"))):
                part = c[c["task"].str.split().str[0].isin(ids)]
                if not part.empty:
                    sec.figures.append(Figure(f"learning curves, {scen} tasks (trailing mean over {window}, band +- 1 sd)",
                                              str(figures.learning_curves(part, "episode", metric, "task",
                                                                          ctx.figures_dir / f"transfer_{scen}.png",
                                                                          f"transfer learning: {scen}", metric, window, thr))))
        sec.notes.append("The paper shows the transfer curves as a figure without numbers; it reports faster learning "
                         "with similar final performance.")
        return sec


# -- safety ---------------------------------------------------------------------------------------
class Safety:
    name = "safety"
    title = "Safety prioritizer: C % and DT against safe_th (H3)"

    def plan(self, grid, ctx) -> Plan:
        plan = Plan()
        for th in grid["safe_th"]:
            spec = train(grid, scenario=grid["scenario"], behavior=grid["behavior"], mode="AV_S", safe_th=float(th))
            plan.trainings.append(spec)
            plan.evaluations.append(evaluation(grid, self.name, f"safe_th={th:g}", spec, grid["scenario"], grid["behavior"],
                                               safe_th=float(th), threshold=float(th)))
        return plan

    def analyze(self, grid, ctx, df, plan) -> Section:
        sec = Section(self.name, self.title,
                      f"AV_S on ({grid['scenario']}, {grid['behavior']} HVs) trained and tested with each safe_th [s] "
                      f"(0 = no prioritizer); {grid['eval_episodes']} evaluation episodes per threshold.")
        sec.notes += missing_note(plan, df, ctx)
        if df.empty:
            return sec
        d = pct(pct(df, "crash_rate"), "mission_failure_rate").sort_values("threshold")
        show = pd.DataFrame({"safe_th [s]": d["threshold"], "episodes": d["episodes"],
                             "C % [CI]": [with_ci(*r) for r in d[["crash_rate", "crash_rate_lo", "crash_rate_hi"]].to_numpy()],
                             "MF % [CI]": [with_ci(*r) for r in d[["mission_failure_rate", "mission_failure_rate_lo", "mission_failure_rate_hi"]].to_numpy()],
                             "DT m [CI]": [with_ci(*r, 4) for r in d[["distance_travelled_av", "distance_travelled_av_lo", "distance_travelled_av_hi"]].to_numpy()]})
        if "mission_completed_rate_lo" in d:  # results from before the paper layout lack it
            d = pct(d, "mission_completed_rate")
            show.insert(4, "completed % [CI]", [with_ci(*r) for r in d[["mission_completed_rate", "mission_completed_rate_lo",
                                                                          "mission_completed_rate_hi"]].to_numpy()])
        sec.tables.append(ctx.table(show, "safety", "C %, MF % (authors' rule), missions completed and DT against "
                                    "safe_th (95 % CI)", index=False))
        sec.figures.append(Figure("C % and DT against safe_th (95 % CI)",
                                  str(figures.errorbars(d, "threshold", [("crash_rate", "crash_rate_lo", "crash_rate_hi", "C [%]"),
                                                                         ("distance_travelled_av", "distance_travelled_av_lo",
                                                                          "distance_travelled_av_hi", "DT [m]")],
                                                        ctx.figures_dir / "safety.png", "safety-threshold ablation", "safe_th [s]"))))
        none, prio = df[df["threshold"] == 0.0], df[df["threshold"] == float(grid["h3_threshold"])]
        if not none.empty and not prio.empty:
            a, b = none.iloc[0], prio.iloc[0]
            sec.hypotheses.append(stats.h3(int(a.crash_count), int(a.episodes), int(b.crash_count), int(b.episodes),
                                           float(a.distance_travelled_av), float(b.distance_travelled_av)))
        return sec


# -- comparison -----------------------------------------------------------------------------------
class Comparison:
    name = "comparison"
    title = "Comparison with related architectures"

    def plan(self, grid, ctx) -> Plan:
        plan = Plan()
        for ap in grid["approaches"]:
            for b in grid["behaviors"]:
                tb = b if grid.get("train_behavior", "same") == "same" else "mixed"
                spec = checkpoint_or_train(grid, f"{ap['key']} {tb}", scenario=grid["scenario"], behavior=tb,
                                           **ap.get("set", {}))
                plan.trainings.append(spec)
                plan.evaluations.append(evaluation(grid, self.name, f"{ap['key']} {b}", spec, grid["scenario"], b,
                                                   approach=ap["key"], approach_label=ap["label"]))
        return plan

    def analyze(self, grid, ctx, df, plan) -> Section:
        labels = {ap["key"]: ap["label"] for ap in grid["approaches"]}
        sec = Section(self.name, self.title,
                      "Each approach trained with the settings of its grid entry ("
                      + "; ".join(f"{ap['label']}: {json.dumps(ap.get('set', {}))}" for ap in grid["approaches"])
                      + f") and evaluated on {grid['eval_episodes']} episodes per HV behaviour, scenario {grid['scenario']}.")
        sec.notes += missing_note(plan, df, ctx)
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
                    row[f"{b} C %"] = with_ci(r.crash_rate, r.crash_rate_lo, r.crash_rate_hi)
                    row[f"{b} MF %"] = with_ci(r.mission_failure_rate, r.mission_failure_rate_lo, r.mission_failure_rate_hi)
                    if "mission_completed_rate_lo" in r:  # results from before the paper layout lack it
                        row[f"{b} completed %"] = with_ci(r.mission_completed_rate, r.mission_completed_rate_lo,
                                                          r.mission_completed_rate_hi)
                    row[f"{b} DT m"] = with_ci(r.distance_travelled_av, r.distance_travelled_av_lo, r.distance_travelled_av_hi, 4)
                    if key in paper and b in paper[key]:
                        c, mf, dt = paper[key][b]
                        row[f"{b} paper C/MF/DT"] = f"{c:g} / {mf:g} / {dt:g}"
                rows.append(row)
            sec.tables.append(ctx.table(pd.DataFrame(rows).set_index("approach"), "comparison",
                                        "C %, MF % (authors' rule), missions completed, DT [95 % CI] per HV behaviour; "
                                        "the paper's C / MF / DT beside ours"))
            sec.figures.append(Figure("C % per approach and HV behaviour (95 % CI)",
                                      str(figures.bars(d.assign(approach=d.approach.map(labels)), "behavior", "approach", "crash_rate",
                                                       ctx.figures_dir / "comparison_C.png", "comparison: crashes", "C [%]",
                                                       lo="crash_rate_lo", hi="crash_rate_hi",
                                                       categories=[b for b in grid["behaviors"]]))))
            sec.figures.append(Figure("DT per approach and HV behaviour (95 % CI)",
                                      str(figures.bars(d.assign(approach=d.approach.map(labels)), "behavior", "approach",
                                                       "distance_travelled_av", ctx.figures_dir / "comparison_DT.png",
                                                       "comparison: distance travelled", "DT [m]",
                                                       lo="distance_travelled_av_lo", hi="distance_travelled_av_hi",
                                                       categories=[b for b in grid["behaviors"]]))))
        prow = []
        for key, v in paper.items():
            prow.append({"approach": v["label"], **{f"{b} C/MF/DT": "{:g} / {:g} / {:g}".format(*v[b]) for b in HV_BEHAVIORS}})
        sec.paper.append(Table("paper, comparison table (C %, MF %, DT m)", pd.DataFrame(prow).set_index("approach")))
        sec.notes += speed_floor_note(df)
        return sec


# -- calibration ----------------------------------------------------------------------------------
class Calibration:
    name = "calibration"
    title = "Calibrated driver presets beside the paper's Table 3"

    def plan(self, grid, ctx) -> Plan:
        for s in grid["scenarios"]:
            if grid.get("source", "sweep") == "shipped":
                check_file({**grid, "presets": str(shipped_presets(s))}, "presets", "shipped presets file")
        return Plan()

    def run(self, grid, ctx) -> list[str]:
        """Run (or resume) ``socialdrive calibrate`` per scenario; the failures as messages."""
        failures = []
        if grid.get("source", "sweep") == "shipped":
            return failures
        for s in grid["scenarios"]:
            out = ctx.out_dir / "calibration" / s
            if (out / "presets.json").exists() and (out / "summary.md").exists():
                continue
            argv = ["calibrate", "--scenario", s, "--samples", str(grid["samples"]), "--seeds", str(grid["seeds"]),
                    "--sampler", grid.get("sampler", "lhs"), "--workers", str(ctx.workers), "--out", str(out),
                    "--no-progress", *[str(a) for a in grid.get("extra_args", [])]]
            try:
                CLIBackend()._run(argv, ctx.out_dir / "calibration" / f"{s}.log")
            except Exception as exc:  # the rest of the report still runs
                failures.append(f"calibrate {s}: {exc}")
        return failures

    def presets_path(self, grid, ctx, s) -> Path:
        if grid.get("source", "sweep") == "shipped":
            return shipped_presets(s)
        return ctx.out_dir / "calibration" / s / "presets.json"

    def analyze(self, grid, ctx, df, plan) -> Section:
        from traffic import presets as tp
        src = ("the shipped calibration/presets/SCENARIO.json" if grid.get("source") == "shipped" else
               f"`socialdrive calibrate --samples {grid.get('samples')} --seeds {grid.get('seeds')} --sampler {grid.get('sampler', 'lhs')}`")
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
            sec.tables.append(ctx.table(pd.DataFrame(rows).set_index("field"), f"calibration_{s}",
                                        f"{s}: calibrated presets beside the paper's Table 3",
                                        note=f"provenance: {json.dumps(doc.get('provenance', {}))[:400]}"))
            figdir = path.parent / "figures"
            for png in sorted(figdir.glob("*.png")) if figdir.is_dir() else []:
                dest = ctx.figures_dir / f"calibration_{s}_{png.name}"
                dest.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(png, dest)
                sec.figures.append(Figure(f"{s}: {png.stem.replace('_', ' ')} (from calibrate)", str(dest)))
        return sec


# -- qualitative ----------------------------------------------------------------------------------
class Qualitative:
    name = "qualitative"
    title = "Qualitative: trajectories and episodes per behaviour"

    def specs(self, grid):
        for s in grid["scenarios"]:
            for b in grid["behaviors"]:
                yield s, b, checkpoint_or_train(grid, domain(s, b), scenario=s, behavior=b, mode="AV_S")

    def plan(self, grid, ctx) -> Plan:
        return Plan(trainings=[spec for _, _, spec in self.specs(grid)])

    def run(self, grid, ctx) -> list[str]:
        """Render a GIF and record a trajectory per (scenario, behaviour) with ``socialdrive render``."""
        failures = []
        for s, b, spec in self.specs(grid):
            if not ctx.runner.is_trained(spec):
                failures.append(f"qualitative {domain(s, b)}: its training is not finished")
                continue
            stem = ctx.out_dir / "qualitative" / f"{s}_{b}"
            traj = stem.with_suffix(".parquet")
            if not traj.exists():
                try:
                    record_trajectory(ctx.runner.run_dir(spec), s, b, int(grid.get("eval_seed", 0)), traj)
                except Exception as exc:
                    failures.append(f"trajectory {domain(s, b)}: {exc}")
            gif = stem.with_suffix(".gif")
            if gif.exists() or not grid.get("gif", True):
                continue
            argv = ["render", "--checkpoint", str(ctx.runner.run_dir(spec)), "--out", str(gif),
                    "--scenario", s, "--behavior", b, "--seed", str(grid.get("eval_seed", 0)),
                    *[str(a) for a in grid.get("render_args", [])]]
            try:
                CLIBackend()._run(argv, stem.with_suffix(".log"))
            except Exception as exc:
                failures.append(f"render {domain(s, b)}: {exc}")
        return failures

    def analyze(self, grid, ctx, df, plan) -> Section:
        sec = Section(self.name, self.title, "One evaluation episode per scenario and HV behaviour with the AV_S "
                      "trained there: AVs green, HVs blue, the mission vehicle red; circle size = speed.")
        from traffic import Trajectory
        for s, b, spec in self.specs(grid):
            stem = ctx.out_dir / "qualitative" / f"{s}_{b}"
            traj = stem.with_suffix(".parquet") if stem.with_suffix(".parquet").exists() else None
            if traj is not None:
                try:
                    t = Trajectory.load(traj)
                    kind = np.where(t.is_mission, "M", t.kind.astype(str))
                    every = max(1, int(round(1.0 / t.dt)))  # one circle per second
                    png = figures.trajectories(t.x, t.y, t.speeds, kind, ctx.figures_dir / f"trajectory_{s}_{b}.png",
                                               f"{s}, {b} HVs", every=every)
                    sec.figures.append(Figure(f"trajectories, {s} with {b} HVs (circle size = speed)", str(png)))
                except Exception as exc:
                    sec.notes.append(f"{domain(s, b)}: trajectory {traj} unreadable ({exc})")
            gif = stem.with_suffix(".gif")
            if gif.exists():
                sec.figures.append(Figure(f"episode, {s} with {b} HVs (GIF)", str(gif)))
            elif traj is None:
                sec.notes.append(f"{domain(s, b)}: no rendered episode (see {stem.with_suffix('.log')})")
        return sec


def record_trajectory(run: Path, scenario: str, behavior: str, seed: int, path: Path) -> Path:
    """Play one greedy episode (episode 0 of ``seed``) of a trained run with marl's evaluation
    policy (prioritizer in test mode) and save its ``Trajectory``, one frame per policy step."""
    from marl.config import from_dict
    from marl.env import BatchedMARLEnv
    from marl.evaluate import GreedyPolicy
    from traffic.recording import Recorder

    policy = GreedyPolicy(run)
    cfg = from_dict({**policy.cfg.to_dict(), "scenario": scenario, "behavior": behavior, "seed": int(seed),
                     "safe_th": policy.safe_th, "num_envs": 1})
    env = BatchedMARLEnv(cfg, num_envs=1)
    try:
        obs = env.reset(seed=int(seed))
        t0 = float(np.asarray(env.state.time)[0])
        rec = None
        for _ in range(10_000):
            if rec is None:
                frames = [env.state]
            actions, _ = policy.act(obs, env.state)
            obs, _, _, info = env.step(actions)
            post = info["post_state"]
            if rec is None:  # the policy period is known after the first step
                dt = float(np.asarray(post.time)[0]) - t0
                rec = Recorder(dt=dt if dt > 0 else 1.0, meta={"scenario": scenario, "behavior": behavior, "seed": int(seed)})
                rec.add(frames[0])
            rec.add(post)
            if bool(info["ended"][0]):
                break
    finally:
        env.close()
    traj = rec.build(final=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    traj.save(path)
    return path


STUDY_CLASSES: dict[str, Callable[[], Any]] = {
    "calibration": Calibration, "adaptation": Adaptation, "sensitivity": Sensitivity, "coordination": Coordination,
    "transfer": Transfer, "safety": Safety, "comparison": Comparison, "qualitative": Qualitative,
}
