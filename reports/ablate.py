"""Scripted ablations: a user-written grid of settings -> trainings, evaluations, tidy results, figures, page.

A grid file (TOML) declares::

    title = "C against the SVO angle phi and the safety threshold"
    description = "..."                      # optional, shown on the page
    metrics = ["C", "DT", "PG"]              # METRICS and DERIVED (before the first [table])

    [base]                                   # every training: any `socialdrive train --set` key
    profile = "smoke"                        # smoke | standard | paper (--profile overrides it)
    scenario = "merge"
    behavior = "aggressive"
    [base.eval]                              # every evaluation (default: the training's own)
    behavior = "aggressive"                  # any key of EVAL_SETTINGS

    [axes]
    combine = "product"                      # or "zip": the i-th values of every axis together
    [axes.train]                             # each value trains its own network(s)
    phi = [0.0, "pi/4", "pi/2"]
    [axes.eval]                              # the trained networks are evaluated on each value
    safe_th = [0.0, 1.5]

    [seeds]
    train = [0, 1]                           # a network per training seed (default [0])
    episodes = 100                           # evaluation episodes per network (default: the profile's)
    eval_seed = 10000                        # (default: the profile's)

    [[plots]]                                # default: a line and a heatmap per metric, a table
    kind = "line"                            # line | heatmap | table
    x = "phi"
    group = "safe_th"                        # optional: a line per value
    metrics = ["C"]                          # optional: default all of the grid's metrics

The profile's shared settings (``reports/grids/profiles.toml``: the marl training profile, its
``--set`` overrides, the evaluation episodes) come first, then ``base``, then the axes' values, so a
cell whose resolved training configuration equals a study's trains nothing new: trainings are
keyed by that configuration's hash (``reports.runner``), and ``--reuse-runs`` (by default the
profile's shipped networks) or the same ``--out`` share them.

Evaluation axes: the test ``scenario`` and HV ``behavior``, ``safe_th`` [s], ``n_avs``, ``n_hvs``,
a ``presets`` file, and ``hv_level`` in [0, 1]: every HV drives the preset ``hv_from`` (default
conservative) interpolated towards ``hv_to`` (default aggressive) in the fields ``hv_fields``
(all, lateral = MOBIL, longitudinal = IDM, or a list of driver parameters such as
["politeness"]): ``traffic.presets.interpolate``.

Cells pool their training seeds: a rate (C, MF, completed) is k / n over every episode of every
seed with Wilson's 95 % interval; a mean (DT, speeds) is the episode-weighted mean of the seeds'
means with the normal interval of the pooled standard error (each seed's from its bootstrap
interval), so it measures the evaluation noise, not the spread between seeds (``seed_sd`` has
that). Every mistake in the grid is a ``ValueError`` naming the file, the key and what is accepted,
raised by ``load_grid`` before anything runs.
"""
from __future__ import annotations

import itertools
import json
import math
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pandas as pd

from . import figures, stats
from .html import Figure, Section, write_report
from .profiles import check_profile, profile_settings
from .runner import REPO_ROOT, EvalSpec, Runner, TrainSpec, relative_paths, write_table
from .studies import Context

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib


@dataclass(frozen=True)
class Metric:
    """A metric of the evaluation results: its column, label, unit, and whether it is a share of
    episodes (pooled as counts, Wilson interval, shown in %)."""

    column: str
    label: str
    unit: str
    rate: bool = False


#: metrics read from ``socialdrive evaluate --json``; the grid names them by the key
METRICS: dict[str, Metric] = {
    "C": Metric("crash_rate", "crash rate C", "%", rate=True),
    "MF": Metric("mission_failure_rate", "mission failure rate MF", "%", rate=True),
    "completed": Metric("mission_completed_rate", "missions completed", "%", rate=True),
    "DT": Metric("distance_travelled_av", "distance travelled by the AVs DT", "m"),
    "DT_all": Metric("distance_travelled_all", "distance travelled by every vehicle", "m"),
    "interventions": Metric("interventions_per_episode", "safety interventions", "per episode"),
    "mean_speed_av": Metric("mean_speed_av", "mean speed of the AVs", "m/s"),
    "mean_speed_hv": Metric("mean_speed_hv", "mean speed of the HVs", "m/s"),
    "mean_speed_all": Metric("mean_speed_all", "mean speed of every vehicle", "m/s"),
    "lane_changes": Metric("lane_changes_per_vehicle_minute", "lane changes", "per vehicle-minute"),
}
#: metrics computed from the cells: PG (of AV_S over AV_E; needs a training axis ``mode`` with
#: both) and A_error (DT_max = the largest DT among the cells with the same evaluation settings)
DERIVED: dict[str, tuple[Metric, ...]] = {
    "PG": (Metric("PG_safety", "PG_safety = C(AV_E) - C(AV_S)", "pp"),
           Metric("PG_efficiency", "PG_efficiency = (DT(AV_S) - DT(AV_E)) / DT(AV_E)", "%")),
    "A_error": (Metric("A_error", "A_error = w_s C + w_e 100 (1 - DT / DT_max)", "%"),),
}
EVAL_AXES = ("scenario", "behavior", "safe_th", "n_avs", "n_hvs", "presets", "hv_level")
EVAL_SETTINGS = EVAL_AXES + ("hv_fields", "hv_from", "hv_to")
PLOT_KINDS = {"line": ("x",), "heatmap": ("x", "y"), "table": ()}
PLOT_KEYS = ("kind", "x", "y", "group", "metrics")
TOP_KEYS = ("title", "description", "base", "axes", "seeds", "metrics", "plots")
#: axis columns that would clash with a results column get another name in the tables
COLUMN = {"episodes": "train_episodes", "presets": "presets_file"}


#: units of the axes that have one, for the figures
AXIS_UNITS = {"phi": "rad", "theta": "rad", "safe_th": "s", "hv_level": "0 = hv_from, 1 = hv_to", "duration": "s",
              "urgent_merge_distance": "m", "plan_dt": "s"}


def column(axis: str) -> str:
    return COLUMN.get(axis, axis)


def axis_label(axis: str) -> str:
    unit = AXIS_UNITS.get(axis)
    return f"{axis} [{unit}]" if unit else axis


@dataclass
class AblationGrid:
    """A validated grid file (``load_grid``)."""

    path: Path
    name: str
    title: str
    description: str
    profile: str
    settings: dict[str, Any]                    # the profile's shared settings (profiles.toml)
    train_base: dict[str, Any]
    eval_base: dict[str, Any]
    train_axes: dict[str, list]
    eval_axes: dict[str, list]
    combine: str
    train_seeds: list[int]
    episodes: int
    eval_seed: int
    metrics: list[str]
    plots: list[dict[str, Any]]
    values: dict[str, list] = field(default_factory=dict)  # axis -> its values as the config reads them
    files: dict[str, str] = field(default_factory=dict)    # a presets file as the grid names it -> its path

    @property
    def axes(self) -> list[str]:
        return [*self.train_axes, *self.eval_axes]

    def points(self) -> list[dict[str, Any]]:
        """The cells: one {axis: value} per combination (``product``) or position (``zip``)."""
        names = self.axes
        lists = [self.values[a] for a in names]
        combos = zip(*lists) if self.combine == "zip" else itertools.product(*lists)
        return [dict(zip(names, c)) for c in combos]

    def training(self, point: dict[str, Any], seed: int) -> TrainSpec:
        overrides = {**self.settings.get("train", {}), **self.train_base,
                     **{k: point[k] for k in self.train_axes}, "seed": int(seed)}
        return TrainSpec.make(self.settings["train_profile"], overrides)


# -- reading and checking the grid ----------------------------------------------------------------
def _fail(path: Path, key: str, message: str) -> ValueError:
    return ValueError(f"{path}: {key}: {message}")


def _accepted(names) -> str:
    return "accepted: " + ", ".join(names)


def _train_keys() -> list[str]:
    from marl.config import FIELDS
    return [k for k in FIELDS if k != "seed"]


def _resolve_training(path: Path, key: str, train_profile: str, overrides: dict[str, Any]):
    """marl's config for ``overrides`` (its own checks plus the reward's ranges), or the error
    naming ``key``."""
    from marl.config import load_config
    try:
        cfg = load_config(profile=train_profile, overrides=dict(overrides))
    except (ValueError, TypeError) as exc:
        raise _fail(path, key, str(exc).splitlines()[0]) from None
    return cfg


def _number(path, key, v, lo=None, hi=None, integer=False):
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and (not integer or float(v) == int(v))
    if not ok or (lo is not None and v < lo) or (hi is not None and v > hi):
        kind = "an integer" if integer else "a number"
        rng = (f" in [{lo:g}, {hi:g}]" if hi is not None else f" >= {lo:g}") if lo is not None else ""
        raise _fail(path, key, f"{v!r} is not accepted; accepted: {kind}{rng}")
    return int(v) if integer else float(v)


def _presets_file(path: Path, value: Any) -> str:
    """A presets file named in the grid: relative to the grid file, else to the repository."""
    if not isinstance(value, str) or not value:
        raise ValueError(f"{value!r} is not a presets file name")
    p = Path(value)
    for cand in ([p] if p.is_absolute() else [path.parent / p, REPO_ROOT / p]):
        if cand.is_file():
            from traffic import presets as tp
            tp.load(cand)  # a ValueError naming what is wrong in it
            return str(cand.resolve())
    raise ValueError(f"presets file {value!r} does not exist (looked beside the grid file and in the repository)")


def _check_eval_value(path: Path, key: str, name: str, v: Any) -> Any:
    from traffic import presets as tp
    from traffic.params import FIELD_RANGES
    from traffic.scenarios import BEHAVIORS, SCENARIOS
    if name in ("scenario", "behavior", "hv_from", "hv_to"):
        choices = {"scenario": SCENARIOS, "behavior": BEHAVIORS}.get(name, tp.NAMES)
        if v not in choices:
            raise _fail(path, key, f"{v!r} is not accepted; {_accepted(choices)}")
        return v
    if name == "safe_th":
        return _number(path, key, v, lo=0.0)
    if name == "n_avs":
        return _number(path, key, v, lo=1, integer=True)
    if name == "n_hvs":
        return _number(path, key, v, lo=0, integer=True)
    if name == "hv_level":
        return _number(path, key, v, lo=0.0, hi=1.0)
    if name == "presets":
        try:
            return _presets_file(path, v)
        except ValueError as exc:
            raise _fail(path, key, str(exc).splitlines()[0]) from None
    if name == "hv_fields":
        if v in ("all", "lateral", "longitudinal"):
            return v
        if isinstance(v, list) and v and all(f in FIELD_RANGES for f in v):
            return list(v)
        raise _fail(path, key, f"{v!r} is not accepted; accepted: all, lateral, longitudinal, or a list of "
                               f"{', '.join(FIELD_RANGES)}")
    raise _fail(path, key, f"unknown evaluation setting; {_accepted(EVAL_SETTINGS)}")  # pragma: no cover


def _table(path: Path, doc: dict, key: str) -> dict:
    v = doc.get(key, {})
    if not isinstance(v, dict):
        raise _fail(path, key, f"must be a table ([{key}]), not {v!r}")
    return v


def load_grid(grid_file: str | Path, profile: str | None = None) -> AblationGrid:
    """Read and check a grid file (see the module docstring); ``profile`` overrides base.profile.
    Every mistake is a ``ValueError`` "FILE: KEY: what is wrong; accepted: ..." raised here,
    before anything is trained."""
    path = Path(grid_file)
    try:
        doc = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"grid file {str(path)!r} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML ({exc})") from None
    for k in doc:
        if k not in TOP_KEYS:
            raise _fail(path, k, f"unknown key; {_accepted(TOP_KEYS)}")
    base = dict(_table(path, doc, "base"))
    eval_base = base.pop("eval", {})
    if not isinstance(eval_base, dict):
        raise _fail(path, "base.eval", f"must be a table ([base.eval]), not {eval_base!r}")
    prof = profile or base.pop("profile", "smoke")
    base.pop("profile", None)
    try:
        check_profile(prof)
    except ValueError as exc:
        raise _fail(path, "base.profile" if profile is None else "--profile", str(exc)) from None
    settings = profile_settings(prof)
    train_profile = settings["train_profile"]
    train_keys = _train_keys()
    files: dict[str, str] = {}

    # base: training keys, checked by marl together
    for k in base:
        if k == "seed":
            raise _fail(path, "base.seed", "training seeds are [seeds] train = [...]")
        if k not in train_keys:
            raise _fail(path, f"base.{k}", f"unknown key; accepted: profile, eval, {', '.join(train_keys)}")
    shared = {**settings.get("train", {}), **base}
    _resolve_training(path, "base", train_profile, shared)
    for k, v in list(eval_base.items()):
        if k not in EVAL_SETTINGS:
            raise _fail(path, f"base.eval.{k}", f"unknown evaluation setting; {_accepted(EVAL_SETTINGS)}")
        eval_base[k] = _check_eval_value(path, f"base.eval.{k}", k, v)
        if k == "presets":  # shown as named, opened where found
            files[v], eval_base[k] = eval_base[k], v

    # axes
    axes_doc = dict(_table(path, doc, "axes"))
    combine = axes_doc.pop("combine", "product")
    if combine not in ("product", "zip"):
        raise _fail(path, "axes.combine", f"{combine!r} is not accepted; accepted: product, zip")
    train_axes = axes_doc.pop("train", {})
    eval_axes = axes_doc.pop("eval", {})
    for k in axes_doc:
        raise _fail(path, f"axes.{k}", "unknown key; accepted: combine, train, eval")
    if not isinstance(train_axes, dict) or not isinstance(eval_axes, dict):
        raise _fail(path, "axes", "axes.train and axes.eval must be tables")
    if not train_axes and not eval_axes:
        raise _fail(path, "axes", "no axis; give [axes.train] and/or [axes.eval] with a list of values each")
    values: dict[str, list] = {}
    for group, axes in (("train", train_axes), ("eval", eval_axes)):
        for k, vals in axes.items():
            key = f"axes.{group}.{k}"
            if group == "train" and k in eval_axes:
                raise _fail(path, key, f"{k!r} is both a training axis and an evaluation axis; keep it in one")
            accepted = train_keys if group == "train" else EVAL_AXES
            if k == "seed":
                raise _fail(path, key, "training seeds are [seeds] train = [...], not an axis")
            if k not in accepted:
                raise _fail(path, key, f"unknown {'training key' if group == 'train' else 'evaluation axis'}; "
                                       f"{_accepted(accepted)}")
            if not isinstance(vals, list) or len(vals) < 2:
                raise _fail(path, key, f"an axis needs a list of at least 2 values, got {vals!r} "
                                       f"(a single value belongs in [base{'' if group == 'train' else '.eval'}])")
            if group == "train":
                coerced = [getattr(_resolve_training(path, f"{key} = {v!r}", train_profile, {**shared, k: v}), k)
                           for v in vals]
                coerced = [list(v) if isinstance(v, tuple) else v for v in coerced]
            else:
                coerced = [_check_eval_value(path, f"{key} = {v!r}", k, v) for v in vals]
                if k == "presets":
                    files.update(zip(vals, coerced))
                    coerced = list(vals)
            if len({json.dumps(v, default=str) for v in coerced}) < len(coerced):
                raise _fail(path, key, f"values {vals!r} repeat one value")
            values[k] = coerced
    if "presets" in eval_axes and ("hv_level" in eval_axes or "hv_level" in eval_base):
        raise _fail(path, "axes.eval.presets", "presets and hv_level both set the HVs' drivers; keep one")
    if combine == "zip" and len({len(v) for v in values.values()}) > 1:
        raise _fail(path, "axes.combine", "zip needs axes of one length; got "
                    + ", ".join(f"{k}: {len(v)}" for k, v in values.items()))

    # seeds
    seeds = dict(_table(path, doc, "seeds"))
    for k in seeds:
        if k not in ("train", "episodes", "eval_seed"):
            raise _fail(path, f"seeds.{k}", "unknown key; accepted: train, episodes, eval_seed")
    train_seeds = seeds.get("train", [0])
    if (not isinstance(train_seeds, list) or not train_seeds
            or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in train_seeds)
            or len(set(train_seeds)) < len(train_seeds)):
        raise _fail(path, "seeds.train", f"{train_seeds!r} is not accepted; accepted: a list of distinct integers >= 0")
    episodes = _number(path, "seeds.episodes", seeds.get("episodes", settings["eval_episodes"]), lo=1, integer=True)
    eval_seed = _number(path, "seeds.eval_seed", seeds.get("eval_seed", settings["eval_seed"]), lo=0, integer=True)

    # every training of the grid resolves (combinations of axis values included)
    grid = AblationGrid(path=path, name=path.stem, title=str(doc.get("title", path.stem)),
                        description=str(doc.get("description", "")), profile=prof, settings=settings,
                        train_base=base, eval_base=eval_base, train_axes={k: values[k] for k in train_axes},
                        eval_axes={k: values[k] for k in eval_axes}, combine=combine, train_seeds=train_seeds,
                        episodes=episodes, eval_seed=eval_seed, metrics=[], plots=[], values=values, files=files)
    if len(train_axes) > 1:
        for point in grid.points():
            over = {**shared, **{k: point[k] for k in train_axes}}
            _resolve_training(path, "axes.train (" + ", ".join(f"{k} = {point[k]!r}" for k in train_axes) + ")",
                              train_profile, over)

    # metrics
    metrics = doc.get("metrics", ["C", "DT"])
    known = [*METRICS, *DERIVED]
    if not isinstance(metrics, list) or not metrics:
        raise _fail(path, "metrics", f"{metrics!r} is not accepted; a list of {', '.join(known)}")
    for m in metrics:
        if m not in known:
            raise _fail(path, "metrics", f"unknown metric {m!r}; {_accepted(known)}")
    if "PG" in metrics:
        modes = values.get("mode", []) if "mode" in train_axes else []
        if not {"AV_S", "AV_E"} <= set(modes):
            raise _fail(path, "metrics", "PG (of AV_S over AV_E) needs a training axis mode = [\"AV_S\", \"AV_E\", ...]")
    grid.metrics = list(dict.fromkeys(metrics))

    # plots
    plots = doc.get("plots")
    if plots is None:
        plots = _default_plots(grid)
    if not isinstance(plots, list) or not all(isinstance(p, dict) for p in plots):
        raise _fail(path, "plots", "must be an array of tables ([[plots]])")
    for i, p in enumerate(plots):
        key = f"plots[{i}]"
        for k in p:
            if k not in PLOT_KEYS:
                raise _fail(path, f"{key}.{k}", f"unknown key; {_accepted(PLOT_KEYS)}")
        kind = p.get("kind")
        if kind not in PLOT_KINDS:
            raise _fail(path, f"{key}.kind", f"{kind!r} is not accepted; {_accepted(PLOT_KINDS)}")
        for req in PLOT_KINDS[kind]:
            if req not in p:
                raise _fail(path, f"{key}.{req}", f"a {kind} plot needs {req} (an axis: {', '.join(grid.axes)})")
        named = [p[k] for k in ("x", "y", "group") if k in p]
        for k in ("x", "y", "group"):
            if k in p and p[k] not in grid.axes:
                raise _fail(path, f"{key}.{k}", f"{p[k]!r} is not an axis; accepted: {', '.join(grid.axes)}")
        if len(set(named)) < len(named):
            raise _fail(path, key, f"names one axis twice ({', '.join(named)})")
        if kind == "table" and ("x" in p) != ("y" in p):
            raise _fail(path, key, "a table takes both x (columns) and y (rows), or neither (every cell)")
        pm = p.get("metrics", grid.metrics)
        if not isinstance(pm, list) or not pm:
            raise _fail(path, f"{key}.metrics", f"{pm!r} is not accepted; a list of the grid's metrics")
        for m in pm:
            if m not in grid.metrics:
                raise _fail(path, f"{key}.metrics", f"{m!r} is not among the grid's metrics; "
                                                    f"{_accepted(grid.metrics)}")
            if m == "PG" and "mode" in named:
                raise _fail(path, key, "PG compares the modes, so its plots cannot have mode as an axis")
    grid.plots = [dict(p, metrics=list(p.get("metrics", grid.metrics))) for p in plots]
    return grid


def _default_plots(grid: AblationGrid) -> list[dict]:
    axes = [a for a in grid.axes if not ("PG" in grid.metrics and a == "mode")] or grid.axes
    plots: list[dict] = [{"kind": "line", "x": axes[0], **({"group": axes[1]} if len(axes) > 1 else {})}]
    if len(axes) > 1:
        plots.append({"kind": "heatmap", "x": axes[0], "y": axes[1]})
    return plots + [{"kind": "table"}]


# -- plan -----------------------------------------------------------------------------------------
def hv_presets(grid: AblationGrid, level: float, out_dir: Path) -> str:
    """A presets file whose three names all map to ``hv_from`` interpolated towards ``hv_to`` by
    ``level`` in ``hv_fields`` (``traffic.presets.interpolate``), so every HV drives that driver."""
    from traffic import presets as tp
    from traffic.params import LATERAL_FIELDS, LONGITUDINAL_FIELDS
    src = grid.files.get(grid.eval_base.get("presets")) or grid.train_base.get("presets") or None
    table = tp.load(src) if src else tp.paper()
    a, b = grid.eval_base.get("hv_from", "conservative"), grid.eval_base.get("hv_to", "aggressive")
    spec = grid.eval_base.get("hv_fields", "all")
    fields = {"all": None, "lateral": LATERAL_FIELDS, "longitudinal": LONGITUDINAL_FIELDS}.get(spec) \
        if isinstance(spec, str) else tuple(spec)
    driver = tp.interpolate(table[a], table[b], float(level), fields)
    name = "hv_level_" + re.sub(r"[^0-9a-zA-Z_.-]", "_", f"{level:g}_{a}_{b}_{spec if isinstance(spec, str) else '-'.join(spec)}")
    path = out_dir / "presets" / f"{name}.json"
    if not path.exists():  # the content (and so the evaluation's key) depends on the settings only
        tp.save({k: driver for k in tp.NAMES}, path,
                provenance={"made_by": "socialdrive ablate", "hv_level": float(level), "from": a, "to": b,
                            "fields": spec, "base": str(src) if src else "paper Table 3"})
    return str(path)


@dataclass
class Cell:
    point: dict[str, Any]
    seed: int
    train: TrainSpec
    evaluation: EvalSpec


def _show(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else (Path(v).stem if isinstance(v, str) and v.endswith(".json") else str(v))


def plan(grid: AblationGrid, out_dir: Path) -> list[Cell]:
    """One ``Cell`` (a training and its evaluation) per point of the grid and training seed."""
    cells = []
    for point in grid.points():
        ev = {**grid.eval_base, **{k: point[k] for k in grid.eval_axes}}
        for seed in grid.train_seeds:
            spec = grid.training(point, seed)
            cfg = spec.resolved().get("resolved", {})
            presets = grid.files.get(ev.get("presets"))
            if "hv_level" in ev:
                presets = hv_presets(grid, ev["hv_level"], out_dir)
            label = ", ".join(f"{a}={_show(point[a])}" for a in grid.axes)
            labels = {a: (json.dumps(point[a]) if isinstance(point[a], list) else point[a]) for a in grid.axes}
            e = EvalSpec.make(f"ablation {grid.name}", f"{label}, seed={seed}", spec,
                              ev.get("scenario", cfg.get("scenario", grid.train_base.get("scenario", "merge"))),
                              ev.get("behavior", cfg.get("behavior", grid.train_base.get("behavior", "aggressive"))),
                              grid.episodes, seed=grid.eval_seed, safe_th=ev.get("safe_th"), presets=presets,
                              labels={**labels, "train_seed": seed},
                              options={k: ev[k] for k in ("n_avs", "n_hvs") if k in ev})
            cells.append(Cell(point, seed, spec, e))
    return cells


# -- results: pooled cells, derived metrics -------------------------------------------------------
def pool(df: pd.DataFrame, grid: AblationGrid) -> pd.DataFrame:
    """One row per point of the grid: the training seeds' evaluations pooled (module docstring)."""
    need = {METRICS[m].column for m in ("C", "MF", "DT")} | {METRICS[m].column for m in grid.metrics if m in METRICS}
    rows = []
    for point in grid.points():
        mask = np.ones(len(df), bool)
        for a in grid.axes:
            mask &= (df[column(a)] == (json.dumps(point[a]) if isinstance(point[a], list) else point[a])).to_numpy()
        g = df[mask]
        if g.empty:
            continue
        n_i = g["episodes"].to_numpy(float)
        n = float(n_i.sum())
        row: dict[str, Any] = {column(a): point[a] for a in grid.axes}
        row.update(seeds=len(g), episodes=int(n))
        for col in sorted(need):
            if col not in g:
                continue
            v = g[col].to_numpy(float)
            if col in {m.column for m in METRICS.values() if m.rate}:
                k = float(np.round(v * n_i).sum())
                lo, hi = stats.wilson(int(k), int(n))
                row.update({col: k / n, f"{col}_lo": lo, f"{col}_hi": hi, col.replace("_rate", "_count"): int(k)})
            else:
                ok = np.isfinite(v)
                w = n_i[ok] / n_i[ok].sum() if ok.any() else n_i[ok]
                mean = float((w * v[ok]).sum()) if ok.any() else float("nan")
                if f"{col}_lo" in g:
                    se_i = (g[f"{col}_hi"].to_numpy(float) - g[f"{col}_lo"].to_numpy(float))[ok] / (2 * stats.Z95)
                    se = float(np.sqrt((w ** 2 * se_i ** 2).sum())) if ok.any() else float("nan")
                    if len(g) == 1:  # one seed: the evaluator's own (bootstrap) interval
                        lo, hi = float(g[f"{col}_lo"].iloc[0]), float(g[f"{col}_hi"].iloc[0])
                    else:
                        lo, hi = mean - stats.Z95 * se, mean + stats.Z95 * se
                else:
                    lo = hi = float("nan")
                row.update({col: mean, f"{col}_lo": lo, f"{col}_hi": hi})
                if len(g) > 1:
                    row[f"{col}_seed_sd"] = float(np.std(v[ok], ddof=1)) if ok.sum() > 1 else float("nan")
        rows.append(row)
    cells = pd.DataFrame(rows)
    if "A_error" in grid.metrics and not cells.empty:
        cells = _with_a_error(cells, grid)
    return cells


def _with_a_error(cells: pd.DataFrame, grid: AblationGrid) -> pd.DataFrame:
    """A_error per cell; DT_max over the cells with the same evaluation settings (the test domain)."""
    by = [column(a) for a in grid.eval_axes]
    dt = cells["distance_travelled_av"]
    dt_max = cells.groupby(by, sort=False)["distance_travelled_av"].transform("max") if by else dt.max()
    out = cells.assign(DT_max=dt_max)
    out["A_error"] = stats.a_error(100 * out["crash_rate"], dt, out["DT_max"])
    return out


def gains(cells: pd.DataFrame, grid: AblationGrid) -> pd.DataFrame:
    """PG_safety and PG_efficiency of AV_S over AV_E for every combination of the other axes."""
    by = [column(a) for a in grid.axes if a != "mode"]
    if not by:
        return stats.performance_gains(cells.assign(_all="all"), ["_all"]).drop(columns="_all")
    return stats.performance_gains(cells, by)


# -- the page -------------------------------------------------------------------------------------
def _ci(v: float, lo: float, hi: float, rate: bool) -> str:
    s = 100.0 if rate else 1.0
    if not np.isfinite(v):
        return "–"
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return f"{s * v:.3g}"
    return f"{s * v:.3g} [{s * lo:.3g}, {s * hi:.3g}]"


def _frame_of(metric: Metric, cells: pd.DataFrame, pg: pd.DataFrame | None) -> pd.DataFrame | None:
    if metric.column.startswith("PG_"):
        return pg
    return cells if metric.column in cells else None


def _facets(d: pd.DataFrame, fixed: Sequence[str], grid: AblationGrid, skip: Sequence[str] = ()):
    """(title suffix, file suffix, rows) per combination of the axes a plot does not show."""
    rest = [column(a) for a in grid.axes if column(a) not in fixed and a not in skip]
    if not rest:
        yield "", "", d
        return
    for keys, g in d.groupby(rest, sort=False):
        keys = keys if isinstance(keys, tuple) else (keys,)
        title = ", ".join(f"{c} = {_show(v)}" for c, v in zip(rest, keys))
        yield f" ({title})", "_" + re.sub(r"[^0-9a-zA-Z.]+", "_", title), g


def _numeric(values) -> bool:
    return all(isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) for v in values)


def _scaled(d: pd.DataFrame, m: Metric) -> pd.DataFrame:
    if not m.rate:
        return d
    d = d.copy()
    for c in (m.column, f"{m.column}_lo", f"{m.column}_hi"):
        if c in d:
            d[c] = 100.0 * d[c]
    return d


def _plot_figures(grid: AblationGrid, p: dict, cells: pd.DataFrame, pg, figdir: Path, i: int) -> tuple[list, list]:
    figs, tables = [], []
    for mname in p["metrics"]:
        for m in DERIVED[mname] if mname in DERIVED else (METRICS[mname],):
            d = _frame_of(m, cells, pg)
            if d is None or d.empty or m.column not in d:
                continue
            d = _scaled(d, m)
            has_ci = f"{m.column}_lo" in d and np.isfinite(d[f"{m.column}_lo"].to_numpy(float)).any()
            lo, hi = (f"{m.column}_lo", f"{m.column}_hi") if has_ci else (None, None)
            skip = ("mode",) if m.column.startswith("PG_") else ()
            fixed = [column(p[k]) for k in ("x", "y", "group") if k in p]
            for title_sfx, file_sfx, g in _facets(d, fixed, grid, skip):
                stem = f"{i:02d}_{p['kind']}_{m.column}{file_sfx}"
                ylabel = f"{mname if mname in METRICS else m.column} [{m.unit}]"
                if p["kind"] == "line":
                    x, grp = column(p["x"]), (column(p["group"]) if "group" in p else None)
                    if _numeric(g[x]):
                        png = figures.curves(g, x, m.column, figdir / f"{stem}.png", f"{m.label}{title_sfx}", axis_label(p["x"]),
                                             ylabel, group=grp, lo=lo, hi=hi,
                                             hline=0.0 if m.column.startswith("PG_") else None)
                    else:  # a categorical axis (behaviour, scenario, mode): bars with their intervals
                        g = g if grp else g.assign(_all="all")
                        png = figures.bars(g, x, grp or "_all", m.column, figdir / f"{stem}.png",
                                           f"{m.label}{title_sfx}", ylabel, lo=lo, hi=hi,
                                           categories=list(dict.fromkeys(g[x])))
                    figs.append(Figure(f"{m.label} [{m.unit}] against {p['x']}"
                                       + (f", a line per {p['group']}" if "group" in p else "")
                                       + (", band = 95 % CI" if lo else "") + title_sfx, str(png)))
                elif p["kind"] == "heatmap":
                    x, y = column(p["x"]), column(p["y"])
                    piv = g.pivot_table(index=y, columns=x, values=m.column, aggfunc="mean", sort=False)
                    piv.index = [_show(v) for v in piv.index]
                    piv.columns = [_show(v) for v in piv.columns]
                    piv.index.name, piv.columns.name = axis_label(p["y"]), axis_label(p["x"])
                    # a log colour scale (figures.heatmap's, with legible numbers) unless a value is negative
                    log = bool((piv.to_numpy(float)[np.isfinite(piv.to_numpy(float))] >= 0).all())
                    png = figures.heatmap(piv, figdir / f"{stem}.png", f"{m.label}{title_sfx}", ylabel, log=log)
                    figs.append(Figure(f"{m.label} [{m.unit}]: {p['y']} (rows) x {p['x']} (columns){title_sfx}"
                                       f"{', log colour scale' if log else ''}; the table of cells has each one's "
                                       "interval", str(png)))
                elif p["kind"] == "table" and "x" in p:
                    x, y = column(p["x"]), column(p["y"])
                    eps = "episodes" if "episodes" in g else ("episodes_S" if "episodes_S" in g else None)
                    txt = g.assign(_v=[_ci(r[m.column], r[lo] if lo else np.nan, r[hi] if hi else np.nan, False)
                                       + (f" (n={int(r[eps])})" if eps else "") for _, r in g.iterrows()])
                    piv = txt.pivot(index=y, columns=x, values="_v")
                    piv.index.name, piv.columns.name = p["y"], p["x"]
                    tables.append((f"{m.label} [{m.unit}] [95 % CI] (episodes): {p['y']} (rows) x {p['x']} "
                                   f"(columns){title_sfx}", piv, stem))
    return figs, tables


def cells_table(cells: pd.DataFrame, grid: AblationGrid) -> pd.DataFrame:
    """Every cell with its training seeds, episodes and each metric's value [95 % CI]."""
    cols = {column(a): cells[column(a)].map(_show) for a in grid.axes}
    out = pd.DataFrame({**cols, "seeds": cells["seeds"], "episodes": cells["episodes"]})
    for mname in grid.metrics:
        for m in DERIVED[mname] if mname in DERIVED else (METRICS[mname],):
            if m.column not in cells:
                continue
            lo, hi = cells.get(f"{m.column}_lo"), cells.get(f"{m.column}_hi")
            out[f"{mname if mname in METRICS else m.column} [{m.unit}]"] = [
                _ci(v, lo.iloc[j] if lo is not None else np.nan, hi.iloc[j] if hi is not None else np.nan, m.rate)
                for j, v in enumerate(cells[m.column])]
    return out


def analyze(grid: AblationGrid, ctx: Context, df: pd.DataFrame, cells: pd.DataFrame, n_points: int,
            failures: list[str]) -> Section:
    """The page's section: the figures and tables the grid's plots ask for, the table of every
    cell, the gains, and notes on what is missing."""
    axes_txt = "; ".join(f"{'training' if a in grid.train_axes else 'evaluation'} axis {a} = "
                         f"{', '.join(_show(v) for v in grid.values[a])}" for a in grid.axes)
    base_txt = json.dumps({**grid.train_base, **({"eval": grid.eval_base} if grid.eval_base else {})}, default=str)
    intro = (f"{grid.description} " if grid.description else "") + (
        f"{axes_txt} ({grid.combine}); base {base_txt}; profile {grid.profile} (marl profile "
        f"{grid.settings['train_profile']} with {json.dumps(grid.settings.get('train', {}))}); "
        f"{len(grid.train_seeds)} training seed(s) {grid.train_seeds}, {grid.episodes} evaluation episodes per network "
        f"(seed {grid.eval_seed}). C, MF, completed: pooled over the seeds' episodes, Wilson 95 % CI; means: "
        "episode-weighted over the seeds, 95 % CI of the pooled evaluation standard error.")
    sec = Section("ablation", grid.title, intro)
    got = len(cells)
    if got < n_points:
        sec.notes.append(f"{n_points - got} of {n_points} cells have no result yet (failed or not run); rerun the same "
                         f"command to resume (failures: failures.json)")
    for f in failures[:10]:
        sec.notes.append(f"failed: {f}")
    for mname in grid.metrics:
        if mname in METRICS and (df.empty or METRICS[mname].column not in df):
            sec.notes.append(f"metric {mname!r} ({METRICS[mname].column}): the evaluation results have no such column"
                             + ("" if df.empty else " (this version of `socialdrive evaluate` does not report it)")
                             + "; not shown")
    if cells.empty:
        return sec
    pg = gains(cells, grid) if "PG" in grid.metrics else None

    def add_table(caption, frame, name, index=True):
        sec.tables.append(ctx.table(frame, name, caption, index=index))

    for i, p in enumerate(grid.plots):
        if p["kind"] == "table" and "x" not in p:
            add_table("every cell: training seeds, evaluation episodes and each metric [95 % CI]",
                      cells_table(cells, grid), f"{i:02d}_cells", index=False)
            continue
        figs, tabs = _plot_figures(grid, p, cells, pg, ctx.figures_dir, i)
        sec.figures += figs
        for caption, frame, stem in tabs:
            add_table(caption, frame, stem)
    if pg is not None and not pg.empty:
        add_table("performance gains of AV_S over AV_E (95 % CI: Newcombe for PG_safety, delta method for "
                  "PG_efficiency)", pg, "gains", index=False)
    if pg is not None and pg.empty:
        sec.notes.append("PG: no pair of AV_S and AV_E cells with results yet")
    return sec


# -- run ------------------------------------------------------------------------------------------
def _shown(path: Path) -> str:
    """A path as the log shows it: relative to the repository when inside it."""
    try:
        return Path(path).resolve().relative_to(REPO_ROOT).as_posix()
    except ValueError:
        return str(path)


def _log(out_dir: Path, line: str, progress: bool) -> None:
    stamp = time.strftime("%Y-%m-%dT%H:%M:%S")
    with open(out_dir / "ablate.log", "a") as fh:
        fh.write(f"{stamp} {line}\n")
    if progress:
        print(f"socialdrive ablate: {line}", file=sys.stderr)


def run_ablation(grid_file: str | Path, out: str | Path, profile: str | None = None, workers: int | None = None,
                 executor: str = "local", ray_address: str | None = None, reuse_runs: str | Path | None = None,
                 progress: bool = True, backend: Any = None, run_cells: bool = True) -> dict[str, Any]:
    """Check the grid, run (or resume) its cells under ``out`` and write ``out/index.html``,
    ``out/report.md``, ``out/results.parquet|csv`` (one row per evaluation), ``out/cells.parquet|csv``
    (one row per cell, seeds pooled), ``out/tables/*.csv`` and ``out/figures/*.png``.
    ``backend`` replaces the CLI subprocesses (tests). Returns paths and counts."""
    from .cmd_report import _Timings
    from .runner import write_json_atomic

    t0 = time.time()
    grid = load_grid(grid_file, profile)  # every grid mistake surfaces here, before anything runs
    if executor not in ("local", "ray"):
        raise ValueError(f"unknown executor {executor!r}; accepted: local, ray")
    if workers is not None and int(workers) < 1:
        raise ValueError(f"--workers {workers} must be >= 1")
    workers = int(workers or grid.settings.get("workers", 1))
    if reuse_runs is None and grid.settings.get("reuse_runs"):
        default = Path(grid.settings["reuse_runs"])
        default = default if default.is_absolute() else REPO_ROOT / default
        reuse_runs = default if default.is_dir() else None
    shown_out = str(out)
    out = Path(out).resolve()
    runner = Runner(out, grid.profile, backend=backend, workers=workers, executor=executor, ray_address=ray_address,
                    progress=progress, reuse_runs=reuse_runs)
    (out / "grid.toml").write_text(grid.path.read_text())  # what was asked, beside what came of it
    cells = plan(grid, out)
    trainings = list(dict.fromkeys(c.train for c in cells))
    evaluations = [c.evaluation for c in cells]
    command = (f"socialdrive ablate {grid_file} --out {shown_out} --profile {grid.profile} --workers {workers}"
               + (f" --executor {executor}" if executor != "local" else ""))
    n_trained = sum(runner.is_trained(t) for t in trainings)
    n_evaluated = sum(runner.is_evaluated(e) for e in evaluations)
    n_reusable = sum(1 for t in trainings if not runner.is_trained(t) and runner.reuse_runs is not None
                     and (runner.reuse_runs / t.key / "model.pt").exists())
    _log(out, f"{len(grid.points())} cells x {len(grid.train_seeds)} seed(s): {len(trainings)} trainings "
              f"({n_trained} finished before" + (f", {n_reusable} to copy from {_shown(runner.reuse_runs)}" if n_reusable else "")
              + f"), {len(evaluations)} evaluations ({n_evaluated} finished before)", progress)
    clock = _Timings(out / "timings.json", {"command": command, "workers": workers, "executor": executor,
                                            "run_cells": run_cells}, t0)
    failures: list[str] = []
    counts = {"trained": 0, "evaluated": 0, "skipped": 0, "finished_before": {"trainings": n_trained,
                                                                               "evaluations": n_evaluated}}
    if run_cells:
        rep = runner.run(trainings, evaluations)
        counts.update(trained=rep.trained, evaluated=rep.evaluated, skipped=rep.skipped)
        failures = [f"{task}: {msg}" for task, msg in rep.failures]
        write_json_atomic(failures, out / "failures.json")
        _log(out, f"ran {rep.trained} trainings and {rep.evaluated} evaluations, skipped {rep.skipped} finished, "
                  f"{len(failures)} failed, in {rep.wall_s:.0f} s", progress)

    df = runner.results(evaluations)
    if not df.empty:
        by_key = {e.key: dict(e.labels) for e in evaluations}
        for a in [*grid.axes, "train_seed"]:  # the axes' values, over the runner's own columns of one name
            df[column(a)] = [by_key[k][a] for k in df["eval_key"]]
    write_table(relative_paths(df, out), out / "results")
    pooled = pool(df, grid) if not df.empty else pd.DataFrame()
    write_table(pooled, out / "cells")
    sec = analyze(grid, Context(out_dir=out, profile=grid.profile, runner=runner, workers=workers, progress=progress),
                  df, pooled, len(grid.points()), failures)
    timings = clock.finish(counts)
    meta = {"grid": str(grid_file), "profile": grid.profile, "cells with results": len(pooled),
            "evaluation episodes": int(df["episodes"].sum()) if not df.empty else 0,
            "trainings": len(trainings), "workers": workers,
            "wall time (all invocations)": f"{timings['total_wall_s']:.0f} s", "command": command}
    if failures:
        meta["failures"] = f"{len(failures)} (see failures.json)"
    index, md = write_report([sec], out, title=f"socialdrive ablation — {grid.title}", meta=meta)
    return {"index": str(index), "report_md": str(md), "results": str(out / "results.parquet"),
            "failures": failures, "cells": len(pooled), "points": len(grid.points()), "wall_s": time.time() - t0,
            **counts}
