"""What the studies share: the plan and context of a study, and the helpers that turn a grid into
cells (``train``, ``evaluation``) and results into the report's cells (``pct``, ``with_ci``, ``ci_text``, notes).

Conventions: a domain is labelled ``"scenario, behavior"``; AV_S is marl's ``mode = "AV_S"``
(phi = phi* of the training profile), AV_E is ``mode = "AV_E"`` (phi = 0), SAA ``mode = "SAA"``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from socialdrive.traffic.atomic import atomic_write
from socialdrive.traffic.scenarios import AV_TARGET_SPEEDS

from ..html import Section, Table
from ..runner import Runner
from ..specs import EvalSpec, TrainSpec, repo_path

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib

PAPER_RESULTS = Path(__file__).resolve().parent.parent / "paper_results.toml"
HV_BEHAVIORS = ("aggressive", "moderate", "conservative")


def paper_results() -> dict[str, Any]:
    with open(PAPER_RESULTS, "rb") as fh:
        return tomllib.load(fh)


@dataclass
class Plan:
    trainings: list[TrainSpec] = field(default_factory=list)
    evaluations: list[EvalSpec] = field(default_factory=list)

    def add(self, spec: TrainSpec, *evaluations: EvalSpec) -> None:
        """One training and the evaluations of its network."""
        self.trainings.append(spec)
        self.evaluations.extend(evaluations)


@dataclass
class Context:
    out_dir: Path
    profile: str
    runner: Runner
    workers: int = 1
    progress: bool = True
    #: the study's results with one row per (cell, network), before ``reports.seeds.pool_seeds``
    networks: pd.DataFrame | None = None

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
    path = repo_path(value)
    if not path.exists():
        raise ValueError(
            f"grid {grid['grid_file']} [{grid['profile']}] refers to {what} {value!r} ({key}), which does not exist"
        )
    return str(path)


def train(grid: dict, **settings) -> TrainSpec:
    """The TrainSpec of this grid's profile with the grid's common overrides plus ``settings``."""
    presets = check_file(grid, "presets", "presets file")
    overrides = {**grid.get("train", {}), **({"presets": presets} if presets else {}), **settings}
    spec = TrainSpec.make(grid["train_profile"], overrides)
    spec.key  # resolves now: an unknown or invalid key is a ValueError naming it, before any run
    return spec


def training_behavior(grid: dict, behavior: str) -> str:
    """The HV behaviour the network tested on ``behavior`` trains on: the same (the grid's
    ``train_behavior = "same"``, the default) or mixed HVs."""
    return behavior if grid.get("train_behavior", "same") == "same" else "mixed"


def checkpoint_or_train(grid: dict, label: str, **settings) -> TrainSpec:
    """A shipped/existing run if the grid names one for ``label`` in its ``checkpoints`` table,
    else a training."""
    ckpts = grid.get("checkpoints", {})
    if label in ckpts:
        path = repo_path(ckpts[label])
        if not (path / "config.json").exists():
            raise ValueError(
                f"grid {grid['grid_file']} [{grid['profile']}] refers to checkpoint {ckpts[label]!r} "
                f"for {label!r}, which does not exist (no config.json there)"
            )
        return TrainSpec.checkpoint(path)
    return train(grid, **settings)


def evaluation(
    grid: dict,
    study: str,
    cell: str,
    spec: TrainSpec,
    scenario: str,
    behavior: str,
    presets: str | None = None,
    safe_th: float | None = None,
    **labels,
) -> EvalSpec:
    if presets is None:
        presets = check_file(grid, "presets", "presets file")
    return EvalSpec.make(
        study,
        cell,
        spec,
        scenario,
        behavior,
        int(grid.get("eval_episodes", 10)),
        seed=int(grid.get("eval_seed", 0)),
        safe_th=safe_th,
        presets=presets,
        labels=labels,
    )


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


def ci_text(row, col: str, digits: int = 3, scale: float = 1.0) -> str:
    """One result row's ``col`` with its 95 % interval (the ``col_lo``, ``col_hi`` columns) as the
    tables print it, ``value [lo, hi]`` (``with_ci``); ``scale`` 100: a rate in %."""
    return with_ci(scale * row[col], scale * row[f"{col}_lo"], scale * row[f"{col}_hi"], digits)


def ci_column(df: pd.DataFrame, col: str, digits: int = 3, scale: float = 1.0) -> list[str]:
    """``ci_text`` of every row of ``df``, in row order: a table column of figures with intervals."""
    return [
        with_ci(scale * v, scale * lo, scale * hi, digits)
        for v, lo, hi in df[[col, f"{col}_lo", f"{col}_hi"]].to_numpy(dtype=float)
    ]


#: the mission outcome columns of an evaluation, as the tables label them: MF by the authors' rule
#: (no merge / exit decision, or one in the last 3 s) and missions physically completed by the end
MISSION_COLUMNS = (("mission_failure_rate", "MF % [CI]"), ("mission_completed_rate", "completed % [CI]"))


def mission_cells(df: pd.DataFrame) -> dict[str, list[str]]:
    """Label -> one "value [lo, hi]" string in % per row of ``df``, for the mission columns
    ``df`` carries (results from before the paper layout have no completed rate)."""
    out = {}
    for col, label in MISSION_COLUMNS:
        if f"{col}_lo" in df:
            out[label] = ci_column(df, col, scale=100)
    return out


class Study:
    """A study of the report, declared as ``class Safety(Study, name="safety", title="...")``:
    ``name`` names its grid (``reports/grids/NAME.toml``), ``title`` its section."""

    name: str
    title: str

    def __init_subclass__(cls, name: str = "", title: str = "", **kwargs):
        super().__init_subclass__(**kwargs)
        cls.name, cls.title = name, title

    def section(self, plan: Plan, results: pd.DataFrame, ctx: Context, intro: str) -> Section:
        """The study's section of the report, noting the cells without a result yet."""
        sec = Section(self.name, self.title, intro)
        sec.notes += missing_note(plan, results, ctx)
        return sec

    def add_cell(
        self, plan: Plan, grid: dict, cell: str, spec: TrainSpec, scenario: str, behavior: str, **options
    ) -> None:
        """Add the training ``spec`` to ``plan`` with the evaluation of its network as this study's
        ``cell`` (``evaluation``: ``options`` are ``presets``, ``safe_th`` and the cell's labels)."""
        plan.add(spec, evaluation(grid, self.name, cell, spec, scenario, behavior, **options))

    def add_trained_cell(self, plan: Plan, grid: dict, network: str, behavior: str, settings: dict, **labels) -> None:
        """The cell ``"NETWORK BEHAVIOR"``: the network ``network`` trained with ``settings`` on the
        grid's scenario and the HVs ``training_behavior`` gives (or the checkpoint the grid names
        for it, ``checkpoint_or_train``), evaluated against ``behavior`` HVs."""
        scenario, trained_on = grid["scenario"], training_behavior(grid, behavior)
        spec = checkpoint_or_train(grid, f"{network} {trained_on}", scenario=scenario, behavior=trained_on, **settings)
        self.add_cell(plan, grid, f"{network} {behavior}", spec, scenario, behavior, **labels)


def missing_note(plan: Plan, results: pd.DataFrame, ctx: Context) -> list[str]:
    got = len(results)
    want = len({e.cell for e in plan.evaluations})
    if got < want:
        return [
            f"{want - got} of {want} cells have no result yet (failed or not run); "
            f"rerun the same command to resume (failures are listed in {ctx.out_dir / 'failures.json'})"
        ]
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
    return [
        f"With conservative HVs the mean C is {100 * cons['crash_rate'].mean():.0f} % over {len(cons)} cells: the "
        f"AVs' slowest target speed is {min(floors):g} m/s (av_target_speeds), moved 5 m/s per policy step, and "
        "conservative traffic slows below it; the README's section on av_target_speeds has the measurements."
    ]


def write_level_presets(ctx: Context, name: str, lateral: float, longitudinal: float, base: str | None = None) -> str:
    """A presets file whose three names all map to one driver at the given lateral (MOBIL) and
    longitudinal (IDM) aggressiveness levels, so ``--behavior moderate --presets FILE`` puts that
    driver in every HV (train/evaluate accept only the preset names)."""
    from socialdrive.traffic import presets as tp

    table = tp.load(base) if base else tp.paper()
    driver = tp.aggressiveness(lateral, lateral=lateral, longitudinal=longitudinal, presets=table)
    path = ctx.out_dir / "presets" / f"{name}.json"
    if not path.exists():
        tp.save(
            {k: driver for k in HV_BEHAVIORS},
            path,
            provenance={
                "made_by": "socialdrive report (sensitivity)",
                "lateral_level": lateral,
                "longitudinal_level": longitudinal,
                "base": base or "paper Table 3",
            },
        )
    return str(path)
