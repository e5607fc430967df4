"""IDM parameters of one recorded driver from one car-following episode, with 95 % intervals.

The standard method (Treiber and Kesting, "Traffic Flow Dynamics", ch. 16; Kesting and Treiber
2008): put the IDM follower behind the *recorded* leader, start it from the recorded position and
speed, simulate, and minimise the spacing error between simulated and recorded gap,

    J(theta) = RMSPE^2 = sum_t (s_sim(t) - s_data(t))^2 / sum_t s_data(t)^2,

over ``FIT_FIELDS`` (desired_speed v0, time_headway T0, min_gap d0, max_accel a_max, comfort_decel
a_des; the exponent delta stays 4), in log-parameters theta within ``FitConfig.bounds``. The
acceleration is ``traffic.drivers.idm_acceleration``, the one definition every backend uses; the
update is ballistic (``v' = max(v + a dt, 0)``, ``x' = x + (v + v') dt / 2``) at ``FitConfig.fit_dt``.

Error model. Gaussian spacing errors of unknown variance: -2 log-likelihood is, up to a constant,
``n_eff log J``, with ``n_eff`` the number of independent residuals: ``n / (1 + 2 sum_k rho_k)``,
``rho_k`` the autocorrelations of the residuals at the optimum summed while they exceed 0.05
(model error makes residuals persist for seconds; counting every frame as independent would
make the intervals far too narrow). A prior (``calibration.idm_prior``) adds
``P(theta) = sum_f ((theta_f - mu_f) / tau_f)^2``. The objective is ``F(theta) = n_eff log J(theta) + P(theta)``.

Point estimate: ``scipy.optimize.differential_evolution`` on J (global), a Levenberg-Marquardt
descent from its best distinct members and a bounded least-squares polish of the best, then, with
a prior, a Levenberg-Marquardt descent of F from there and from the prior centre (the lower F
wins). The follower's initial position and speed offsets are fitted too (nuisance parameters: a
start off by a measurement error persists as a systematic spacing error for seconds).

Intervals: profile likelihood. For field f, F is minimised over the other fields with theta_f held
at values either side of the estimate (0.5, 1 and 2 Wald half-widths; all profiles of all fields
solved at once by a vectorised Levenberg-Marquardt), and the 95 % interval is where the profile
deviance ``D = F_profile - F_min`` reaches ``chi2_1(0.95) = 3.84`` (linear interpolation of
``sign * sqrt(D)``, which is close to linear in theta). An interval that reaches a bound is open
there. This interval is conditional on the recorded leader; the leader's own measurement error
(its positions, and the speed derived from them, drive the simulated follower) is then propagated
by a linearised parametric bootstrap over the leader's trajectory and added in quadrature to each
side (``calibration.idm_intervals``: the formula, the leader's noise estimated from its third
differences; ``FitConfig.leader_noise`` / ``leader_speed_window`` / ``leader_draws``; with
``leader_speed_filter`` "savgol2" / "savgol4" the leader's speed is re-derived from its positions
and its noise propagated through that same filter). The
correlation between fields is that of the Gauss-Newton covariance at the estimate plus the
leader term.

Identified: the interval does not reach a bound, its log-width is at most
``FitConfig.max_interval_share`` of the bounds' log-width, and, where the field has a prior, at
most half the prior's own 95 % log-width (the data, not the prior, narrowed it). The
desired speed also needs a free-flow stretch, at least ``free_flow_min`` seconds where the leader's
IDM term ``(d*/d)^2`` is below ``free_flow_share`` for the fitted driver and for a cautious
reference driver (``FREE_FLOW_REFERENCE``, its d* at least its steady-state gap): a gap the driver
ignores; and the driver once above ``v0_reach`` times the estimate. Congested episodes say "not identified" ("congested").

>>> import numpy as np
>>> from socialdrive.traffic import DriverParams
>>> t = np.arange(0, 40, 0.1)
>>> v_l = 20 + 5 * np.sin(t / 4)                                 # a leader speeding up and slowing down
>>> x_l = 40 + np.cumsum(v_l) * 0.1
>>> truth = DriverParams(time_headway=1.2, min_gap=2.0, max_accel=1.5, comfort_decel=2.0)
>>> gap = simulate_gap(truth, x_l, v_l, x0=0.0, v0=20.0, dt=0.1, length=5.0)
>>> fit = fit_episode(x_l, v_l, x_l - gap - 5.0, dt=0.1, length=5.0, v0=20.0)  # doctest: +SKIP
>>> round(fit["time_headway"], 1), fit["time_headway_lo"] < 1.2 < fit["time_headway_hi"]  # doctest: +SKIP
(1.2, True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Mapping

import numpy as np

from socialdrive.traffic.drivers import desired_gap
from socialdrive.traffic.params import FIELD_RANGES

from .idm_intervals import (  # noqa: F401
    CHI2_95,
    _profile,
    derivative_filter,
    estimate_leader_noise,
    leader_covariance,
    widen_interval,
)
from .idm_prior import FIT_FIELDS, LITERATURE_RANGES, PRIORS, Prior, literature_prior, population_prior  # noqa: F401
from .idm_problem import _jacobian, _lm, _polish, _population, _Problem, _Search, simulate_gap, simulate_gaps  # noqa: F401

DEFAULT_BOUNDS = {
    "desired_speed": (10.0, 50.0),
    "time_headway": (0.1, 5.0),
    "min_gap": (0.1, 12.0),
    "max_accel": (0.2, 12.0),
    "comfort_decel": (0.2, 15.0),
}
__all__ = [
    "CHI2_95",
    "DEFAULT_BOUNDS",
    "FIT_FIELDS",
    "FREE_FLOW_REFERENCE",
    "FitConfig",
    "LEADER_SPEED_FILTERS",
    "LITERATURE_RANGES",
    "PRIORS",
    "Prior",
    "STATUSES",
    "correlation_columns",
    "effective_samples",
    "fit_episode",
    "gap_speed_fit",
    "literature_prior",
    "population_prior",
    "rmspe",
    "simulate_gap",
    "simulate_gaps",
]
#: FitConfig.leader_speed_filter: the recorded leader speed, or a Savitzky-Golay derivative of the
#: leader's positions of polynomial order 2 or 4
LEADER_SPEED_FILTERS = ("recorded", "savgol2", "savgol4")
STATUSES = ("identified", "wide", "at bound", "never approached", "congested")
#: the cautious driver whose reaction a free-flow gap must also be too far for: the top of the
#: published T0 and d0 ranges, the bottom of the accelerations'
FREE_FLOW_REFERENCE = {"time_headway": 1.8, "min_gap": 3.0, "max_accel": 0.5, "comfort_decel": 0.7}


@dataclass(frozen=True)
class FitConfig:
    """Hyper-parameters of the per-episode fit (module docstring)."""

    bounds: Mapping[str, tuple[float, float]] = field(default_factory=lambda: dict(DEFAULT_BOUNDS))
    fit_dt: float = 0.1  # [s] simulation step: frames are decimated to about this
    popsize: int = 10  # differential evolution: population = popsize * 5
    maxiter: int = 40  # generations (then a local least-squares polish)
    tol: float = 1e-4  # relative convergence tolerance of differential evolution
    seed: int = 0
    max_interval_share: float = 0.25  # identified: interval log-width <= this share of the bounds'
    free_flow_share: float = 0.1  # free flow: the leader's IDM term (d*/d)^2 below this ...
    free_flow_min: float = 5.0  # ... for at least this many seconds [s]
    v0_reach: float = 0.8  # desired speed needs the driver once above this share of it
    lm_iterations: int = 12  # Levenberg-Marquardt steps of the profiles and the prior
    initial_state: bool = True  # fit the follower's initial position / speed offsets (nuisance)
    initial_x: float = 2.0  # [m] their bounds: +- this ...
    initial_v: float = 2.0  # [m/s] ... and +- this
    accel_exponent: float = 4.0  # delta, not fitted
    leader_noise: float | None = None  # [m] the leader's position noise; None: estimated from its positions
    leader_speed_window: float = 1.0  # [s] the leader's speed: Savitzky-Golay derivative of this window; 0: not derived
    # the leader's speed in the fit: "recorded" as given (its noise propagated as an order-2 derivative
    # of leader_speed_window), or re-derived from the leader's positions by a Savitzky-Golay
    # derivative of this polynomial order over leader_speed_window (order 4: less smoothing bias)
    leader_speed_filter: str = "recorded"
    leader_draws: int = 200  # perturbations of the leader propagated into the intervals (0: none)

    def __post_init__(self):
        unknown = set(self.bounds) - set(FIT_FIELDS)
        missing = set(FIT_FIELDS) - set(self.bounds)
        if unknown or missing:
            raise ValueError(
                f"bounds must give exactly {', '.join(FIT_FIELDS)}"
                + (f"; unknown {', '.join(sorted(unknown))}" if unknown else "")
                + (f"; missing {', '.join(sorted(missing))}" if missing else "")
            )
        for name, (lo, hi) in self.bounds.items():
            low, high, _ = FIELD_RANGES[name]
            if not (low < lo < hi <= high):
                raise ValueError(f"bounds[{name!r}] = ({lo}, {hi}) must satisfy {low} < low < high <= {high}")
        if not self.fit_dt > 0:
            raise ValueError(f"fit_dt={self.fit_dt!r} must be > 0 s")
        for name in ("popsize", "maxiter", "lm_iterations"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name}={getattr(self, name)!r} must be >= 1")
        if self.leader_noise is not None and not self.leader_noise >= 0:
            raise ValueError(f"leader_noise={self.leader_noise!r} must be >= 0 m (or None: estimated)")
        if not self.leader_speed_window >= 0 or int(self.leader_draws) < 0:
            raise ValueError(
                f"leader_speed_window={self.leader_speed_window!r} s and leader_draws={self.leader_draws!r} must be >= 0"
            )
        if self.leader_speed_filter not in LEADER_SPEED_FILTERS:
            raise ValueError(
                f"leader_speed_filter={self.leader_speed_filter!r} must be one of {', '.join(LEADER_SPEED_FILTERS)}"
            )
        if self.leader_speed_filter != "recorded" and not self.leader_speed_window > 0:
            raise ValueError(
                f"leader_speed_window={self.leader_speed_window!r} s must be > 0 to re-derive the leader's speed "
                f"(leader_speed_filter={self.leader_speed_filter!r})"
            )
        if not 0 < self.max_interval_share <= 1:
            raise ValueError(f"max_interval_share={self.max_interval_share!r} must be in (0, 1]")

    def replace(self, **changes) -> "FitConfig":
        return replace(self, **changes)

    def log_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of theta: the log bounds of FIT_FIELDS, then the initial-state offsets."""
        lo = [math.log(self.bounds[f][0]) for f in FIT_FIELDS]
        hi = [math.log(self.bounds[f][1]) for f in FIT_FIELDS]
        if self.initial_state:
            lo, hi = lo + [-self.initial_x, -self.initial_v], hi + [self.initial_x, self.initial_v]
        return np.array(lo), np.array(hi)


def rmspe(simulated: np.ndarray, observed: np.ndarray) -> np.ndarray:
    """Root mean square percentage error of the spacing, ``sqrt(sum (s_sim - s_obs)^2 / sum s_obs^2)``
    over axis 0 (per candidate column); dimensionless (gaps in any one unit).

    >>> rmspe(np.array([[10.0, 11.0], [20.0, 20.0]]), np.array([10.0, 20.0])).round(4).tolist()
    [0.0, 0.0447]
    """
    observed = np.asarray(observed, dtype=float).reshape(len(observed), *([1] * (np.ndim(simulated) - 1)))
    return np.sqrt(np.sum((simulated - observed) ** 2, axis=0) / np.sum(observed**2, axis=0))


def effective_samples(residuals: np.ndarray, threshold: float = 0.05) -> float:
    """Independent residuals in a series: ``n / (1 + 2 sum_k rho_k)``, the autocorrelations
    ``rho_k`` (k >= 1) summed while they exceed ``threshold``; between 2 and n.

    >>> round(effective_samples(np.random.default_rng(0).normal(size=2000)))   # white noise: ~n
    2000
    >>> ar = np.zeros(2000); e = np.random.default_rng(1).normal(size=2000)
    >>> for t in range(1, 2000): ar[t] = 0.9 * ar[t - 1] + e[t]
    >>> 60 < effective_samples(ar) < 140            # AR(1), rho 0.9: about n (1 - rho) / (1 + rho) = 105
    True
    """
    r = np.asarray(residuals, dtype=float)
    r = r[np.isfinite(r)]
    n = len(r)
    if n < 3:
        return float(max(n, 1))
    r = r - r.mean()
    var = float(np.dot(r, r))
    if var <= 0:
        return float(n)
    # autocorrelations by FFT (all lags at once)
    size = 1 << (2 * n - 1).bit_length()
    spec = np.fft.rfft(r, size)
    acf = np.fft.irfft(spec * np.conj(spec), size)[:n] / var
    total = 0.0
    for k in range(1, n // 2):
        if acf[k] <= threshold:
            break
        total += acf[k]
    return float(min(max(n / (1.0 + 2.0 * total), 2.0), n))


def gap_speed_fit(gap, speed) -> dict[str, float]:
    """Direct least squares of ``gap = s0 + v T`` [m] on recorded gaps and follower speeds [m/s]:
    the steady-state relation, as a check on the IDM's T0 and d0 (no dynamics, no leader speed).

    >>> gap_speed_fit([6.0, 11.0, 16.0], [2.0, 6.0, 10.0])
    {'s0': 3.5, 'T': 1.25, 'r2': 1.0, 'n': 3}
    """
    g, v = np.asarray(gap, dtype=float), np.asarray(speed, dtype=float)
    ok = np.isfinite(g) & np.isfinite(v)
    g, v = g[ok], v[ok]
    if len(g) < 3 or np.ptp(v) <= 0:
        return {"s0": float("nan"), "T": float("nan"), "r2": float("nan"), "n": int(len(g))}
    design = np.column_stack([np.ones(len(v)), v])
    (s0, t), *_ = np.linalg.lstsq(design, g, rcond=None)
    pred = s0 + t * v
    r2 = 1.0 - float(np.sum((g - pred) ** 2)) / float(np.sum((g - g.mean()) ** 2))
    return {"s0": round(float(s0), 12), "T": round(float(t), 12), "r2": round(r2, 12), "n": int(len(g))}


def _free_flow_seconds(params_values: np.ndarray, gap, speed, leader_speed, dt: float, cfg: FitConfig) -> float:
    """Seconds of the episode where the gap is one the driver ignores: the leader's IDM term
    ``(d*/d)^2`` below ``free_flow_share`` both for the fitted driver and for the cautious
    reference driver ``FREE_FLOW_REFERENCE`` (the fit alone cannot say so: a corner solution with a
    tiny T0 would call every gap free). The reference driver's ``d*`` never drops below its
    steady-state gap ``s0 + v T`` (approach rate ``max(dv, 0)``): a leader pulling away shrinks the
    IDM's ``d*`` to ``s0`` at any gap, and congested stop-and-go would read as free flow.

    >>> v = np.full(60, 11.0); gap = np.full(60, 26.0)                 # 26 m at 11 m/s, 6 s at 10 Hz
    >>> fitted = np.array([11.4, 0.8, 2.0, 0.9, 1.5])                 # v0, T0, d0, a_max, a_des
    >>> _free_flow_seconds(fitted, gap, v, v + 2.0, 0.1, FitConfig())  # the leader pulls away: not free
    0.0
    >>> _free_flow_seconds(fitted, np.full(60, 120.0), v, v, 0.1, FitConfig())  # 120 m: free
    6.0
    """
    ref = np.array([params_values[0], *[FREE_FLOW_REFERENCE[f] for f in FIT_FIELDS[1:]]])
    p = _population(np.column_stack([params_values, ref]), cfg.accel_exponent)
    v = np.asarray(speed, dtype=float)[:, None]
    dv = v - np.asarray(leader_speed, dtype=float)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        d_star = desired_gap(p, v, np.column_stack([dv[:, 0], np.maximum(dv[:, 0], 0.0)]))
        term = np.square(d_star / np.maximum(np.asarray(gap, dtype=float), 1e-3)[:, None])
    return float(np.sum(term.max(axis=1) < cfg.free_flow_share) * dt)


def _best_start(problem, starts, weight, search, n_eff, cfg):
    """Levenberg-Marquardt from each row of ``starts``; the solution with the smallest penalised
    objective n_eff log J + sum(((p - mu) / tau)^2) (``_Search.objective``): (parameters, J, objective)."""
    sol = _lm(problem, starts, np.ones(starts.shape, dtype=bool), weight, search, cfg.lm_iterations)
    jv = problem.j(sol.T)
    f = search.objective(n_eff, jv, sol)
    i = int(np.argmin(f))
    return sol[i], float(jv[i]), float(f[i])


def fit_episode(
    leader_x,
    leader_v,
    follower_x,
    dt: float,
    length: float,
    v0: float | None = None,
    follower_v=None,
    config: FitConfig | None = None,
    prior: Prior | None = None,
    start: Mapping[str, float] | None = None,
) -> dict[str, Any]:
    """Fit ``FIT_FIELDS`` to one car-following episode with 95 % intervals (module docstring).

    ``leader_x``, ``leader_v``, ``follower_x`` (and optionally ``follower_v``): (K,) centres [m] and
    speeds [m/s] at the recording's frame interval ``dt`` [s]; ``length``: half the sum of the two
    vehicles' lengths [m]; ``v0``: the follower's starting speed (default ``follower_v[0]``);
    ``prior``: a :class:`Prior` (None: no prior); ``start``: a previous fit of this episode (its
    no-prior optimum ``<field>_noprior`` and ``n_eff``): the global search is skipped.

    Returns a dict: per field the estimate (``<field>``, with the prior if any), ``<field>_lo`` /
    ``<field>_hi`` (95 % interval with the leader's error; a bound where open), ``<field>_lo_given_leader``
    / ``<field>_hi_given_leader`` (the profile interval alone, conditional on the recorded leader), ``<field>_identified``, ``<field>_status``
    (one of ``STATUSES``), ``<field>_noprior`` (the estimate without prior); ``corr_<a>__<b>`` (the
    10 correlations); ``rmspe``, ``rmspe_noprior``, ``n_eff``, ``free_flow_seconds``, ``leader_noise`` [m] (the leader's
    position noise used),
    ``gap_speed_T`` / ``gap_speed_s0`` (:func:`gap_speed_fit` on the episode), ``prior``,
    ``not_identified`` (reasons, "; "-joined), ``duration`` [s], ``steps``, ``generations``.
    """
    cfg = config or FitConfig()
    prior = prior or Prior()
    leader_x, leader_v, follower_x = (np.asarray(a, dtype=float) for a in (leader_x, leader_v, follower_x))
    if not (len(leader_x) == len(leader_v) == len(follower_x)) or len(leader_x) < 3:
        raise ValueError(
            "leader_x, leader_v and follower_x must have the same length >= 3, got "
            f"{len(leader_x)}, {len(leader_v)}, {len(follower_x)}"
        )
    if v0 is None:
        if follower_v is None:
            raise ValueError("give v0 or follower_v")
        v0 = float(np.asarray(follower_v, dtype=float)[0])
    from scipy.optimize import differential_evolution

    order = 2 if cfg.leader_speed_filter == "recorded" else int(cfg.leader_speed_filter[-1])
    if cfg.leader_speed_filter != "recorded":
        # re-derived from the leader's positions: the recorded speed's filter is unknown or too smooth
        leader_v = derivative_filter(leader_x, dt, cfg.leader_speed_window, order)
    stride = max(1, int(round(cfg.fit_dt / dt)))
    lx, lv, fx = leader_x[::stride], leader_v[::stride], follower_x[::stride]
    step_dt = dt * stride
    gap = lx - fx - length
    problem = _Problem(lx, lv, gap, fx[0], v0, step_dt, length, cfg.accel_exponent, cfg.initial_state)
    lo, hi = cfg.log_bounds()
    nf, d = len(FIT_FIELDS), len(lo)
    generations = 0
    if start is not None:
        best = np.array(
            [math.log(float(start[f"{f}_noprior"])) for f in FIT_FIELDS]
            + (
                [float(start.get("initial_dx_noprior", 0.0)), float(start.get("initial_dv_noprior", 0.0))]
                if cfg.initial_state
                else []
            )
        )
        j_best = float(problem.j(best[:, None])[0])
    else:

        def objective(th):
            err = problem.j(th)
            return np.where(np.isfinite(err), err, 1e6)

        result = differential_evolution(
            objective,
            list(zip(lo, hi)),
            popsize=cfg.popsize,
            maxiter=cfg.maxiter,
            tol=cfg.tol,
            seed=cfg.seed,
            vectorized=True,
            updating="deferred",
            polish=False,
            init="sobol",
        )
        generations = int(result.nit)
        best = np.asarray(result.x, dtype=float)
        # Several starts for the local descent: the best distinct members of the final population
        # (a trade-off valley can hold the population's best in a corner while another member sits
        # near the true minimum).
        pop = np.asarray(getattr(result, "population", best[None, :]), dtype=float)
        energies = np.asarray(getattr(result, "population_energies", np.zeros(len(pop))), dtype=float)
        picks = [best]
        for i in np.argsort(energies):
            if all(np.max(np.abs(pop[i] - q)) > 0.1 for q in picks):
                picks.append(pop[i])
            if len(picks) >= 6:
                break
        sol = _lm(
            problem,
            np.array(picks),
            np.ones((len(picks), len(lo)), dtype=bool),
            1.0 / max(float(result.fun), 1e-300),
            _Search(np.zeros(len(lo)), np.zeros(len(lo)), lo, hi),  # the data alone: no prior
            cfg.lm_iterations,
        )
        jv = problem.j(sol.T)
        best = sol[int(np.argmin(jv))]
        j_best = float(jv.min())
        j_de = float(problem.j(np.asarray(result.x, dtype=float)[:, None])[0])
        if j_de < j_best:
            best, j_best = np.asarray(result.x, dtype=float), j_de
    best, j_best = _polish(problem, best, j_best, lo, hi)
    mu5, inv5 = prior.arrays()
    mu, inv_tau = np.zeros(d), np.zeros(d)
    mu[:nf], inv_tau[:nf] = mu5, inv5
    search = _Search(mu, inv_tau, lo, hi)
    has_prior = bool(np.any(inv_tau > 0))
    noprior, j_noprior = best.copy(), j_best
    f_best = cov = None
    for attempt in range(4):
        n_eff = effective_samples(_jacobian(problem, noprior)[0])
        weight = n_eff / max(j_noprior, 1e-300)
        if has_prior and attempt == 0:
            # MAP: descend F from the data optimum and from the prior centre; keep the lower
            centre = noprior.copy()
            centre[:nf] = np.where(inv5 > 0, mu5, noprior[:nf])
            best, j_best, _ = _best_start(
                problem, np.clip(np.array([noprior, centre]), lo, hi), weight, search, n_eff, cfg
            )
        f_best = n_eff * math.log(max(j_best, 1e-300)) + float(search.penalty(best))
        _, jac = _jacobian(problem, best)
        info_data = weight * (jac.T @ jac)
        cov = np.linalg.pinv(info_data + np.diag(inv_tau**2))
        lo_k, hi_k, open_lo, open_hi, better = _profile(problem, best, cov, n_eff, j_noprior, f_best, search, cfg)
        if better is None:
            break
        # A profile point beat the estimate: the optimiser stopped short. Restart from there.
        cand, _ = _polish(problem, better, float(problem.j(better[:, None])[0]), lo, hi)
        cand_best, cand_j, cand_f = _best_start(problem, np.array([cand, better]), weight, search, n_eff, cfg)
        if cand_f >= f_best:
            break
        best, j_best = cand_best, cand_j
        if not has_prior:
            noprior, j_noprior = best.copy(), j_best
        elif j_best < j_noprior:
            noprior, j_noprior = best.copy(), j_best
    # the leader's measurement error, propagated (calibration.idm_intervals)
    sigma_l = estimate_leader_noise(leader_x) if cfg.leader_noise is None else float(cfg.leader_noise)
    lo_given, hi_given = lo_k.copy(), hi_k.copy()
    if sigma_l > 0 and cfg.leader_draws > 0:
        cov_l = leader_covariance(
            problem,
            best,
            weight,
            inv_tau,
            sigma_l,
            dt,
            stride,
            len(leader_x),
            cfg.leader_speed_window,
            int(cfg.leader_draws),
            cfg.seed,
            order,
        )
        sd_l = np.sqrt(np.maximum(np.diag(cov_l)[:nf], 0.0))
        lo_k, hi_k, open_lo, open_hi = widen_interval(best[:nf], lo_k, hi_k, open_lo, open_hi, sd_l, lo[:nf], hi[:nf])
        cov = cov + cov_l
    values = np.exp(best[:nf])
    follower_speed = np.gradient(follower_x, dt) if follower_v is None else np.asarray(follower_v, dtype=float)
    fv = follower_speed[::stride][: len(lx)]
    free_flow = _free_flow_seconds(values, gap, fv, lv, step_dt, cfg)
    out: dict[str, Any] = {name: float(v) for name, v in zip(FIT_FIELDS, values)}
    out["rmspe"] = math.sqrt(j_best)
    out["rmspe_noprior"] = math.sqrt(j_noprior)
    out["n_eff"] = n_eff
    out["prior"] = prior.name
    out["free_flow_seconds"] = free_flow
    out["leader_noise"] = sigma_l
    if cfg.initial_state:
        out["initial_dx"], out["initial_dv"] = float(best[nf]), float(best[nf + 1])
        out["initial_dx_noprior"], out["initial_dv_noprior"] = float(noprior[nf]), float(noprior[nf + 1])
    reasons = []
    for i, name in enumerate(FIT_FIELDS):
        width = hi_k[i] - lo_k[i]
        share = width / (hi[i] - lo[i])
        # with a prior on this field, the data must narrow its 95 % width to at most half the prior's
        prior_width = 2 * 1.96 / inv5[i] if inv5[i] > 0 else float("inf")
        status, why = "identified", None
        if open_lo[i] or open_hi[i] or best[i] <= lo[i] + 0.02 or best[i] >= hi[i] - 0.02:
            status = "at bound"
            why = (
                f"{name}: interval {math.exp(lo_k[i]):.3g}-{math.exp(hi_k[i]):.3g} reaches a bound "
                f"[{cfg.bounds[name][0]:g}, {cfg.bounds[name][1]:g}]"
            )
        elif share > cfg.max_interval_share:
            status = "wide"
            why = (
                f"{name}: interval {math.exp(lo_k[i]):.3g}-{math.exp(hi_k[i]):.3g} spans {share:.0%} of the "
                f"range (needs <= {cfg.max_interval_share:.0%})"
            )
        elif width > 0.5 * prior_width:
            status = "wide"
            why = (
                f"{name}: interval {math.exp(lo_k[i]):.3g}-{math.exp(hi_k[i]):.3g} is the prior's more than the "
                f"data's (wider than half the prior's 95 % range)"
            )
        if name == "desired_speed" and status == "identified":
            if free_flow < cfg.free_flow_min:
                status = "congested"
                why = (
                    f"desired_speed: not identified, congested (free flow {free_flow:.1f} s < "
                    f"{cfg.free_flow_min:g} s: the leader constrained the driver throughout)"
                )
            elif np.nanmax(follower_speed) < cfg.v0_reach * values[i]:
                status = "never approached"
                why = (
                    f"desired_speed: never approached (top speed {np.nanmax(follower_speed):.1f} m/s < "
                    f"{cfg.v0_reach:.0%} of {values[i]:.1f})"
                )
        out[f"{name}_lo"] = float(math.exp(lo_k[i]))
        out[f"{name}_hi"] = float(math.exp(hi_k[i]))
        out[f"{name}_lo_given_leader"] = float(math.exp(lo_given[i]))
        out[f"{name}_hi_given_leader"] = float(math.exp(hi_given[i]))
        out[f"{name}_identified"] = status == "identified"
        out[f"{name}_status"] = status
        out[f"{name}_noprior"] = float(math.exp(noprior[i]))
        if why:
            reasons.append(why)
    sd = np.sqrt(np.maximum(np.diag(cov), 1e-300))
    corr = (cov / np.outer(sd, sd))[:nf, :nf]
    for a in range(len(FIT_FIELDS)):
        for b in range(a + 1, len(FIT_FIELDS)):
            out[f"corr_{FIT_FIELDS[a]}__{FIT_FIELDS[b]}"] = float(np.clip(corr[a, b], -1, 1))
    direct = gap_speed_fit(gap, fv)
    out["gap_speed_T"], out["gap_speed_s0"], out["gap_speed_r2"] = direct["T"], direct["s0"], direct["r2"]
    out["not_identified"] = "; ".join(reasons)
    out["duration"] = float((len(leader_x) - 1) * dt)
    out["steps"] = int(len(lx))
    out["generations"] = generations
    return out


def correlation_columns() -> list[str]:
    """The ``corr_<a>__<b>`` keys of :func:`fit_episode`, in order."""
    return [
        f"corr_{FIT_FIELDS[a]}__{FIT_FIELDS[b]}" for a in range(len(FIT_FIELDS)) for b in range(a + 1, len(FIT_FIELDS))
    ]
