"""The public API: the functions a researcher calls from a script, each a thin, documented name
over what a command already calls, with the commands' defaults (``socialdrive.traffic.defaults``:
backend ``fast``, layout ``paper``, run seed 0, evaluation seed 10000).

    import socialdrive as sd
    summary = sd.simulate("merge", "aggressive", episodes=20)          # socialdrive simulate
    sd.classify_driver({"time_headway": 0.5}, "merge")["behavior"]      # socialdrive classify
    net = sd.reference_network("comparison", "ours aggressive")         # a shipped network
    net.evaluate()                                                      # socialdrive evaluate

Every name is exported by ``socialdrive`` itself (lazily: ``import socialdrive`` loads none of
the heavier packages; torch loads on the first ``train`` / ``evaluate``). ``docs/api.md`` shows
each in a few lines. Units: distances in m, speeds in m/s, times in s, rates in [0, 1].
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

from socialdrive.traffic.defaults import DEFAULT_BACKEND, DEFAULT_LAYOUT, EVAL_SEED, RUN_SEED
from socialdrive.traffic.params import DriverParams

from . import _API_FUNCTIONS
from .reference import ReferenceNetwork, reference_network, reference_networks

# the functions below (one list with the package's exports), then the names re-exported here
__all__ = [
    *_API_FUNCTIONS,
    "reference_networks",
    "reference_network",
    "ReferenceNetwork",
    "DEFAULT_BACKEND",
    "DEFAULT_LAYOUT",
    "RUN_SEED",
    "EVAL_SEED",
]


# -- scripted episodes ------------------------------------------------------------------------


def simulate(
    scenario: str,
    behavior: str,
    episodes: int = 20,
    seed: int = RUN_SEED,
    *,
    n_avs: int = 4,
    n_hvs: int | str | None = None,
    layout: str = DEFAULT_LAYOUT,
    av_policy: str = "idm",
    backend: str = DEFAULT_BACKEND,
    presets: str | None = None,
    progress: bool = False,
    **options,
) -> dict[str, Any]:
    """Run episodes 0..episodes-1 of ``seed`` with scripted AVs and summarise them: the object
    ``socialdrive simulate --json`` prints (``crash_rate``, ``mission_failure_rate``,
    ``mission_completed_rate`` in [0, 1]; ``distance_travelled_av`` / ``_all`` in m;
    ``mean_speed_*`` in m/s; each with its 95 % ``_ci``), then the settings.

    ``behavior``: aggressive | moderate | conservative | mixed (or a preset of ``presets``);
    ``av_policy``: idle | faster | slower | idm | guide; ``presets``: a presets JSON file or
    ``"paper"`` / ``"authors"`` (default: the paper's Table 3); ``options``: the other scenario
    options (``traffic``, ``speed_floor``, ``driver_spread``, ``mission``, ``record``,
    ``episodes_out`` ...; ``reports.simulate.simulate``); ``progress``: a bar on stderr.

    >>> s = simulate("merge", "aggressive", episodes=2, n_avs=2)
    >>> s["episodes"], s["layout"], s["backend"], 0 <= s["crash_rate"] <= 1
    (2, 'paper', 'fast', True)
    """
    from socialdrive.reports.simulate import simulate as _simulate

    return _simulate(
        scenario,
        behavior,
        episodes=episodes,
        seed=seed,
        n_avs=n_avs,
        n_hvs=n_hvs,
        layout=layout,
        av_policy=av_policy,
        backend=backend,
        presets=presets,
        progress=progress,
        **options,
    )


def run_episodes(
    scenario: str,
    behavior: str,
    episodes: int = 20,
    seed: int = RUN_SEED,
    *,
    av_policy: str = "idm",
    n_avs: int = 4,
    n_hvs: int | str | None = None,
    layout: str = DEFAULT_LAYOUT,
    backend: str = DEFAULT_BACKEND,
    presets: str | None = None,
    **options,
) -> list[dict[str, Any]]:
    """The per-episode metrics of the episodes ``simulate`` runs (same arguments, same episodes):
    one dict per episode, in episode order (``crashed``, ``mission_status``,
    ``distance_travelled_av`` [m] ...). ``summarize`` of them gives ``simulate``'s numbers.

    >>> ms = run_episodes("merge", "moderate", episodes=2, n_avs=1)
    >>> len(ms), sorted(summarize(ms))[:2]
    (2, ['crash_rate', 'crash_rate_ci'])
    """
    from socialdrive.reports.simulate import load_presets_file, simulated_metrics

    table, spread = load_presets_file(presets)
    options = dict(presets=table, preset_spread=spread, layout=layout, **options)
    return simulated_metrics(scenario, behavior, episodes, seed, backend, n_avs, n_hvs, av_policy, **options)


def summarize(metrics: Iterable[Mapping[str, Any]]) -> dict[str, Any]:
    """Summary of per-episode metrics (``run_episodes``; ``info.episode_metrics`` of a simulator):
    rates in [0, 1] with Wilson 95 % ``_ci``, means with bootstrap 95 % ``_ci``; NaN where there
    is nothing to average (``traffic.metrics.summarize``).

    >>> s = summarize(run_episodes("merge", "moderate", episodes=2, n_avs=1))
    >>> s["episodes"], len(s["crash_rate_ci"])
    (2, 2)
    """
    from socialdrive.traffic.metrics import summarize as _summarize

    return _summarize(metrics)


# -- envs and simulators ----------------------------------------------------------------------


def _presets_table(presets) -> tuple[Mapping[str, DriverParams] | None, dict | None]:
    """(name -> DriverParams, spread) of a presets argument: None, a name, a file or a dict."""
    if presets is None or isinstance(presets, Mapping):
        return presets, None
    from socialdrive.reports.simulate import load_presets_file

    return load_presets_file(str(presets))


def _drivers(presets, layout: str, n_hvs: int | str | None, options: dict):
    """(presets table, HV count) of ``make_simulator`` / ``make_env``: a file's ``spread`` becomes
    the ``preset_spread`` option unless one is given; no ``n_hvs``: the layout's default."""
    from socialdrive.traffic.scenarios import default_hv_count

    table, spread = _presets_table(presets)
    if spread:
        options.setdefault("preset_spread", spread)
    return table, default_hv_count(layout, options.get("traffic")) if n_hvs is None else n_hvs


def make_simulator(
    scenario: str,
    behavior="moderate",
    num_envs: int = 1,
    *,
    n_avs: int = 4,
    n_hvs: int | str | None = None,
    layout: str = DEFAULT_LAYOUT,
    backend: str = DEFAULT_BACKEND,
    seed: int | None = RUN_SEED,
    presets=None,
    record: bool = False,
    **options,
):
    """A batched simulator of ``num_envs`` episode slots (``traffic.state.BatchedSimulator``):
    ``reset()`` -> ``TrafficState`` (arrays (num_envs, vehicles): ``x`` [m], ``speed`` [m/s] ...),
    ``step(actions (num_envs, n_avs) or None)`` -> (state, info). Slot k starts episode k of
    ``seed``; a slot that ends takes the next unused episode.

    ``n_hvs`` defaults to the layout's (paper 12, dense 18); ``presets``: a name (``"paper"``,
    ``"authors"``), a presets file or a dict name -> DriverParams; ``options``: other scenario
    options (``duration`` [s], ``speed_floor`` [m/s], ``traffic`` ...).

    >>> sim = make_simulator("merge", "aggressive", num_envs=2, n_avs=1, duration=2)
    >>> sim.reset().x.shape
    (2, 13)
    """
    from socialdrive.traffic.backends import make_simulator as _make

    table, n_hvs = _drivers(presets, layout, n_hvs, options)
    return _make(
        scenario,
        behavior,
        num_envs=num_envs,
        n_avs=n_avs,
        n_hvs=n_hvs,
        backend=backend,
        seed=seed,
        presets=table,
        record=record,
        layout=layout,
        **options,
    )


def make_env(
    scenario: str,
    behavior="moderate",
    *,
    n_avs: int = 4,
    n_hvs: int | str | None = None,
    layout: str = DEFAULT_LAYOUT,
    backend: str | None = None,
    seed: int | None = None,
    render_mode: str | None = None,
    presets=None,
    **options,
):
    """A single-episode gymnasium env of ``scenario`` (merge | exit | highway): observations are
    the AVs' kinematics, the action one of 5 meta-actions per AV (a tuple), the reward the mean of the AVs'.

    ``backend``: default ``DEFAULT_BACKEND`` (fast), or highway when ``render_mode`` is given
    (only highway-env draws frames). ``gym.make("socialdrive/merge-v0", n_avs=2)`` gives the
    highway-env class with the same defaults.

    >>> env = make_env("merge", "moderate", n_avs=2, duration=2)
    >>> obs, info = env.reset(seed=0); env.action_space
    Tuple(Discrete(5), Discrete(5))
    """
    from socialdrive.traffic.backends import make_env as _make

    if backend is None:
        backend = "highway" if render_mode is not None else DEFAULT_BACKEND
    table, n_hvs = _drivers(presets, layout, n_hvs, options)
    if table is not None:
        options["presets"] = table
    return _make(
        scenario,
        behavior,
        n_avs=n_avs,
        n_hvs=n_hvs,
        backend=backend,
        seed=seed,
        render_mode=render_mode,
        layout=layout,
        **options,
    )


# -- drivers ----------------------------------------------------------------------------------


def load_presets(name: str = "paper") -> dict[str, DriverParams]:
    """Driver presets, name -> DriverParams (IDM: ``time_headway`` [s], ``min_gap`` [m],
    ``max_accel`` / ``comfort_decel`` [m/s²], ``desired_speed`` [m/s]; MOBIL: ``politeness``,
    ``lane_change_threshold`` [m/s²], ``safe_braking`` [m/s²]). ``name``: ``"paper"`` (Table 3),
    ``"authors"`` (the authors' public presets) or a presets JSON file (``socialdrive calibrate``).

    >>> load_presets("paper")["aggressive"].time_headway
    0.5
    """
    from socialdrive.traffic import presets as _presets

    return _presets.load(name)


def classify_driver(
    params: DriverParams | Mapping[str, float] | str,
    scenario: str = "merge",
    *,
    presets: str | None = None,
    seeds: int | None = None,
    backend: str | None = None,
) -> dict[str, Any]:
    """Classify one driver as ``socialdrive classify`` does: simulate the probe protocol stored
    with a calibrated presets file (default: the shipped one of ``scenario``) and apply its
    classifier. ``params``: a DriverParams, a dict of its fields or a JSON object string (fields
    not given take the moderate preset's). Returns ``behavior`` (the single label), ``lateral``,
    ``longitudinal`` (aggressive | moderate | conservative), the scores and the figures
    (``sle_l``, ``sle_o``, ``lane_changes_per_vehicle_minute`` ...).

    >>> classify_driver({"time_headway": 0.5, "max_accel": 6.0}, "merge", seeds=1)["longitudinal"]
    'aggressive'
    """
    from socialdrive.calibration.classify import classify_params, parse_params

    if isinstance(params, str):
        params = parse_params(params)
    return classify_params(params, scenario, presets_path=presets, seeds=seeds, backend=backend)


def calibrate(
    scenario: str,
    out: str | Path,
    *,
    samples: int = 1000,
    seeds: int = 3,
    sampler: str = "lhs",
    seed: int = 0,
    workers: int = 1,
    ranges: Mapping[str, tuple[float, float]] | None = None,
    fixed: Mapping[str, float] | None = None,
    space: str | Path | None = None,
    executor: str = "local",
    progress: bool = False,
    **protocol,
) -> dict[str, Any]:
    """Run (or resume) a calibration sweep into ``out``, as ``socialdrive calibrate``: sample
    ``samples`` parameter sets, simulate ``seeds`` episodes of each, classify by SLE, write
    ``out/presets.json`` (with its classifier), ``sweep.parquet``, ``figures/``, ``summary.md``.

    ``ranges``: field -> (low, high) to vary, ``fixed``: field -> value (over ``space``, a TOML
    file, else the default space); ``protocol``: ``calibration.protocol.Protocol`` fields
    (``n_hvs``, ``duration`` [s], ``radius`` [m], ``backend`` ...). Returns the command's result
    (``class_counts``, ``validation`` of the paper presets, ``seconds`` ...).

    >>> calibrate("merge", "runs/cal", samples=4, seeds=1, duration=5)["class_counts"]  # doctest: +SKIP
    """
    from socialdrive.calibration.protocol import Protocol
    from socialdrive.calibration.space import ParameterSpace
    from socialdrive.calibration.sweep import SweepConfig, run_sweep

    base = ParameterSpace.from_toml(space) if space else ParameterSpace.default()
    base = base.with_flags(
        ranges=[f"{k}={lo}:{hi}" for k, (lo, hi) in (ranges or {}).items()],
        fixed=[f"{k}={v}" for k, v in (fixed or {}).items()],
    )
    config = SweepConfig(
        space=base,
        protocol=Protocol(scenario=scenario, **protocol),
        samples=samples,
        seeds=seeds,
        sampler=sampler,
        seed=seed,
    )
    return run_sweep(config, out, workers=workers, executor=executor, progress=progress)


# -- training and evaluation ------------------------------------------------------------------


def train(
    out: str | Path,
    profile: str | None = None,
    *,
    config: str | Path | None = None,
    overrides: Mapping[str, Any] | Iterable[str] | None = None,
    init_from: str | Path | None = None,
    progress: bool = False,
    device: str = "auto",
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Train social AVs into the run folder ``out`` (created, or resumed after any interruption),
    as ``socialdrive train``: multi-agent double DQN, or A2C when the config says so.

    ``profile``: smoke | standard | paper (default smoke when no ``config`` TOML is given);
    ``overrides``: config keys, ``{"episodes": 4}`` or ``["episodes=4"]``; ``init_from``: a run
    whose network starts this one (transfer). Returns ``{"episodes", "grad_steps",
    "interventions", ...}``. ``out`` holds config.json, model.pt, metrics.csv, tb/.

    >>> train("runs/smoke", "smoke", overrides={"episodes": 4})["episodes"]  # doctest: +SKIP
    4
    """
    from socialdrive.marl.config import load_config
    from socialdrive.marl.training import trainer

    if profile is None and config is None:
        profile = "smoke"
    cfg = load_config(
        profile=profile,
        path=config,
        overrides=dict(overrides) if isinstance(overrides, Mapping) else list(overrides or ()),
    )
    return trainer(cfg)(cfg, out, init_from=init_from, progress=progress, log=log or (lambda m: None), device=device)


def evaluate(
    run: str | Path | None = None,
    scenario: str | None = None,
    behavior: str | None = None,
    episodes: int = 100,
    seed: int = EVAL_SEED,
    *,
    av_policy: str | None = None,
    safe_th: float | None = None,
    backend: str | None = None,
    num_envs: int = 8,
    presets: str | None = None,
    n_avs: int | None = None,
    n_hvs: int | str | None = None,
    layout: str | None = None,
    device: str = "auto",
    **scenario_changes,
) -> dict[str, Any]:
    """Evaluate a trained run's greedy policy (with its safety prioritizer, ``safe_th`` [s], 0:
    off) on episodes 0..episodes-1 of ``seed``, as ``socialdrive evaluate --checkpoint RUN``; or,
    with ``av_policy`` (idle | faster | slower | idm | guide), scripted AVs in the run's
    configuration (or in ``scenario`` / ``behavior`` without a run). Settings left at None take
    the run's. Returns ``simulate``'s keys plus ``interventions_per_episode``.

    >>> evaluate(av_policy="idm", scenario="merge", behavior="aggressive", episodes=2)["episodes"]
    2
    """
    if av_policy is not None:
        from socialdrive.reports.simulate import evaluate_scripted

        return evaluate_scripted(
            av_policy,
            checkpoint=None if run is None else str(run),
            scenario=scenario,
            behavior=behavior,
            presets=presets,
            layout=layout,
            episodes=episodes,
            seed=seed,
            backend=backend,
            num_envs=num_envs,
            n_avs=n_avs,
            n_hvs=n_hvs,
            **scenario_changes,
        )
    if run is None:
        raise ValueError(
            "evaluate needs a run folder (a trained network) or av_policy (idle, faster, slower, idm, guide)"
        )
    from socialdrive.marl.evaluate import evaluate as _evaluate

    return _evaluate(
        run,
        scenario=scenario,
        behavior=behavior,
        episodes=episodes,
        safe_th=safe_th,
        backend=backend,
        seed=seed,
        num_envs=num_envs,
        presets=presets,
        n_avs=n_avs,
        n_hvs=n_hvs,
        layout=layout,
        device=device,
        scenario_changes=scenario_changes,
    )


# -- ablations --------------------------------------------------------------------------------


def run_ablation(
    grid: str | Path,
    out: str | Path,
    *,
    profile: str | None = None,
    workers: int | None = None,
    executor: str = "local",
    reuse_runs: str | Path | None = None,
    progress: bool = False,
    run_cells: bool = True,
) -> dict[str, Any]:
    """Run (or resume) a grid of settings and report it, as ``socialdrive ablate GRID --out DIR``:
    the grid file (``examples/ablations/*.toml``) names the training and evaluation axes, seeds
    and metrics. Writes ``out/index.html``, ``report.md``, ``results.parquet|csv``,
    ``cells.parquet|csv``, ``figures/``; returns their paths and ``failures`` (cells that failed).
    ``run_cells=False``: the report from the cells already finished.

    >>> run_ablation("examples/ablations/phi_safe_th.toml", "runs/abl", profile="smoke")  # doctest: +SKIP
    """
    from socialdrive.reports.ablate import run_ablation as _run

    return _run(
        grid,
        out,
        profile=profile,
        workers=workers,
        executor=executor,
        reuse_runs=reuse_runs,
        progress=progress,
        run_cells=run_cells,
    )
