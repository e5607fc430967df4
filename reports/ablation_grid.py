"""The grid file of an ablation (``socialdrive ablate``, ``reports.ablate``), read and checked.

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
keyed by that configuration's hash (``reports.specs``), and ``--reuse-runs`` (by default the
profile's shipped networks) or the same ``--out`` share them.

Evaluation axes: the test ``scenario`` and HV ``behavior``, ``safe_th`` [s], ``n_avs``, ``n_hvs``,
a ``presets`` file, and ``hv_level`` in [0, 1]: every HV drives the preset ``hv_from`` (default
conservative) interpolated towards ``hv_to`` (default aggressive) in the fields ``hv_fields``
(all, lateral = MOBIL, longitudinal = IDM, or a list of driver parameters such as
["politeness"]): ``traffic.presets.interpolate``; and the test traffic's scenario options
``traffic`` (start rule), ``speed_floor`` [m/s], ``driver_spread`` and ``exit_rule``, so that one
network is tested under several (e.g. ``speed_floor = [0, 10]``: does its gain depend on the
failure physics?).

Every mistake in the grid is a ``ValueError`` naming the file, the key and what is accepted,
raised by ``load_grid`` before anything runs.
"""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .profiles import check_profile, profile_settings, read_toml
from .specs import REPO_ROOT, TrainSpec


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
    "PG": (
        Metric("PG_safety", "PG_safety = C(AV_E) - C(AV_S)", "pp"),
        Metric("PG_efficiency", "PG_efficiency = (DT(AV_S) - DT(AV_E)) / DT(AV_E)", "%"),
    ),
    "A_error": (Metric("A_error", "A_error = w_s C + w_e 100 (1 - DT / DT_max)", "%"),),
}
EVAL_AXES = (
    "scenario",
    "behavior",
    "safe_th",
    "n_avs",
    "n_hvs",
    "presets",
    "hv_level",
    "traffic",
    "speed_floor",
    "driver_spread",
    "exit_rule",
)
EVAL_SETTINGS = EVAL_AXES + ("hv_fields", "hv_from", "hv_to")
PLOT_KINDS = {"line": ("x",), "heatmap": ("x", "y"), "table": ()}
PLOT_KEYS = ("kind", "x", "y", "group", "metrics")
TOP_KEYS = ("title", "description", "base", "axes", "seeds", "metrics", "plots")
#: axis columns that would clash with a results column get another name in the tables
COLUMN = {"episodes": "train_episodes", "presets": "presets_file"}


#: units of the axes that have one, for the figures
AXIS_UNITS = {
    "phi": "rad",
    "theta": "rad",
    "safe_th": "s",
    "hv_level": "0 = hv_from, 1 = hv_to",
    "duration": "s",
    "urgent_merge_distance": "m",
    "plan_dt": "s",
}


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
    settings: dict[str, Any]  # the profile's shared settings (profiles.toml)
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
    files: dict[str, str] = field(default_factory=dict)  # a presets file as the grid names it -> its path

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
        overrides = {
            **self.settings.get("train", {}),
            **self.train_base,
            **{k: point[k] for k in self.train_axes},
            "seed": int(seed),
        }
        return TrainSpec.make(self.settings["train_profile"], overrides)


# -- reading and checking the grid ----------------------------------------------------------------
def _fail(path: Path, key: str, message: str) -> ValueError:
    return ValueError(f"{path}: {key}: {message}")


def _accepted(names) -> str:
    return "accepted: " + ", ".join(names)


def _train_keys() -> list[str]:
    from socialdrive.marl.config import FIELDS

    return [k for k in FIELDS if k != "seed"]


def _resolve_training(path: Path, key: str, train_profile: str, overrides: dict[str, Any]):
    """marl's config for ``overrides`` (its own checks plus the reward's ranges), or the error
    naming ``key``."""
    from socialdrive.marl.config import load_config

    try:  # load_config builds and checks every section (the reward's phi, theta, ... included)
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
    for cand in [p] if p.is_absolute() else [path.parent / p, REPO_ROOT / p]:
        if cand.is_file():
            from socialdrive.traffic import presets as tp

            tp.load(cand)  # a ValueError naming what is wrong in it
            return str(cand.resolve())
    raise ValueError(f"presets file {value!r} does not exist (looked beside the grid file and in the repository)")


def _choice(path: Path, key: str, v: Any, choices) -> Any:
    """``v`` when it is one of ``choices``; else the grid error naming the accepted ones."""
    if v not in choices:
        raise _fail(path, key, f"{v!r} is not accepted; {_accepted(choices)}")
    return v


def _check_eval_value(path: Path, key: str, name: str, v: Any) -> Any:
    from socialdrive.traffic import presets as tp
    from socialdrive.traffic.params import FIELD_RANGES
    from socialdrive.traffic.scenarios import BEHAVIORS, SCENARIOS

    if name in ("scenario", "behavior", "hv_from", "hv_to"):
        return _choice(path, key, v, {"scenario": SCENARIOS, "behavior": BEHAVIORS}.get(name, tp.NAMES))
    if name == "safe_th":
        return _number(path, key, v, lo=0.0)
    if name == "n_avs":
        return _number(path, key, v, lo=1, integer=True)
    if name == "n_hvs":
        if isinstance(v, str):  # a range drawn per episode (traffic = "mixed")
            from socialdrive.traffic.option_checks import check_hv_count

            try:
                return check_hv_count(v)
            except ValueError as exc:
                raise _fail(path, key, str(exc)) from None
        return _number(path, key, v, lo=0, integer=True)
    if name in ("traffic", "exit_rule"):
        from socialdrive.traffic.option_checks import EXIT_RULES
        from socialdrive.traffic.starts import TRAFFIC_RULES

        return _choice(path, key, v, tuple(TRAFFIC_RULES) if name == "traffic" else EXIT_RULES)
    if name == "speed_floor":
        return _number(path, key, v, lo=0.0, hi=20.0)
    if name == "driver_spread":
        return _number(path, key, v, lo=0.0, hi=1.0)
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
        raise _fail(
            path,
            key,
            f"{v!r} is not accepted; accepted: all, lateral, longitudinal, or a list of {', '.join(FIELD_RANGES)}",
        )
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
    doc = read_toml(path)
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
                raise _fail(
                    path,
                    key,
                    f"unknown {'training key' if group == 'train' else 'evaluation axis'}; {_accepted(accepted)}",
                )
            if not isinstance(vals, list) or len(vals) < 2:
                raise _fail(
                    path,
                    key,
                    f"an axis needs a list of at least 2 values, got {vals!r} "
                    f"(a single value belongs in [base{'' if group == 'train' else '.eval'}])",
                )
            if group == "train":
                coerced = [
                    _resolve_training(path, f"{key} = {v!r}", train_profile, {**shared, k: v}).to_dict()[k]
                    for v in vals
                ]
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
        raise _fail(
            path,
            "axes.combine",
            "zip needs axes of one length; got " + ", ".join(f"{k}: {len(v)}" for k, v in values.items()),
        )

    # seeds
    seeds = dict(_table(path, doc, "seeds"))
    for k in seeds:
        if k not in ("train", "episodes", "eval_seed"):
            raise _fail(path, f"seeds.{k}", "unknown key; accepted: train, episodes, eval_seed")
    train_seeds = seeds.get("train", [0])
    if (
        not isinstance(train_seeds, list)
        or not train_seeds
        or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in train_seeds)
        or len(set(train_seeds)) < len(train_seeds)
    ):
        raise _fail(path, "seeds.train", f"{train_seeds!r} is not accepted; accepted: a list of distinct integers >= 0")
    episodes = _number(path, "seeds.episodes", seeds.get("episodes", settings["eval_episodes"]), lo=1, integer=True)
    eval_seed = _number(path, "seeds.eval_seed", seeds.get("eval_seed", settings["eval_seed"]), lo=0, integer=True)

    # every training of the grid resolves (combinations of axis values included)
    grid = AblationGrid(
        path=path,
        name=path.stem,
        title=str(doc.get("title", path.stem)),
        description=str(doc.get("description", "")),
        profile=prof,
        settings=settings,
        train_base=base,
        eval_base=eval_base,
        train_axes={k: values[k] for k in train_axes},
        eval_axes={k: values[k] for k in eval_axes},
        combine=combine,
        train_seeds=train_seeds,
        episodes=episodes,
        eval_seed=eval_seed,
        metrics=[],
        plots=[],
        values=values,
        files=files,
    )
    if len(train_axes) > 1:
        for point in grid.points():
            over = {**shared, **{k: point[k] for k in train_axes}}
            _resolve_training(
                path, "axes.train (" + ", ".join(f"{k} = {point[k]!r}" for k in train_axes) + ")", train_profile, over
            )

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
            raise _fail(path, "metrics", 'PG (of AV_S over AV_E) needs a training axis mode = ["AV_S", "AV_E", ...]')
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
                raise _fail(path, f"{key}.metrics", f"{m!r} is not among the grid's metrics; {_accepted(grid.metrics)}")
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
