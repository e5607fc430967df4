"""IDM parameters of one recorded driver from one car-following episode.

The standard method (Treiber and Kesting, "Traffic Flow Dynamics", ch. 16; Kesting and Treiber
2008): put the IDM follower behind the *recorded* leader, start it from the recorded position and
speed, simulate, and minimise the spacing error between simulated and recorded gap,

    RMSPE = sqrt( sum_t (s_sim(t) - s_data(t))^2 / sum_t s_data(t)^2 ),

over ``FIT_FIELDS`` (desired_speed v0, time_headway T0, min_gap d0, max_accel a_max, comfort_decel
a_des; the exponent delta stays 4). The acceleration is ``traffic.drivers.idm_acceleration``, the
one definition every backend uses; the update is ballistic (``v' = max(v + a dt, 0)``,
``x' = x + (v + v') dt / 2``) at ``FitConfig.fit_dt`` (frames of the recording, decimated).

Optimiser: ``scipy.optimize.differential_evolution`` (a global method) on log-parameters within
``FitConfig.bounds``, the whole population simulated at once (``vectorized=True``), then
``scipy.optimize.least_squares`` (trust-region reflective, same bounds) from its best point.

Identifiability. The error surface may be flat along a parameter: a desired speed the driver never
came near, a comfortable deceleration when the leader never braked, a minimum gap when nobody
stopped. At the optimum the Gauss-Newton Hessian H = 2 A^T A of J = RMSPE^2 in log-parameters
(A: the Jacobian of the scaled gap residuals, central differences in one vectorised call) gives, in the quadratic approximation, how much J rises when parameter k is
moved by a factor ``1 +- FitConfig.profile_step`` *while all others re-adapt* (the profile):
``dJ_k = h^2 / (2 (H^-1)_kk)`` with ``h = log(1 + profile_step)``. ``sensitivity_k`` is the
resulting relative rise of the RMSPE, ``sqrt(1 + dJ_k / J) - 1``; parameter k is identified when it
is at least ``FitConfig.min_sensitivity`` and the estimate is not at a bound. Desired speed is
also refused when the follower never exceeded ``v0_reach`` times the estimate ("desired speed never
approached").

>>> import numpy as np
>>> from traffic import DriverParams
>>> t = np.arange(0, 40, 0.1)
>>> v_l = 20 + 5 * np.sin(t / 4)                                 # a leader speeding up and slowing down
>>> x_l = 40 + np.cumsum(v_l) * 0.1
>>> truth = DriverParams(time_headway=1.2, min_gap=2.0, max_accel=1.5, comfort_decel=2.0)
>>> gap = simulate_gap(truth, x_l, v_l, x0=0.0, v0=20.0, dt=0.1, length=5.0)
>>> fit = fit_episode(x_l, v_l, x_l - gap - 5.0, dt=0.1, length=5.0, v0=20.0)  # doctest: +SKIP
>>> round(fit["time_headway"], 1)                                          # doctest: +SKIP
1.2
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Mapping

import numpy as np

from traffic.drivers import idm_acceleration
from traffic.params import FIELD_RANGES, DriverParamArrays, DriverParams

FIT_FIELDS = ("desired_speed", "time_headway", "min_gap", "max_accel", "comfort_decel")
DEFAULT_BOUNDS = {"desired_speed": (10.0, 50.0), "time_headway": (0.1, 5.0), "min_gap": (0.1, 12.0),
                  "max_accel": (0.2, 12.0), "comfort_decel": (0.2, 15.0)}


@dataclass(frozen=True)
class FitConfig:
    """Hyper-parameters of the per-episode fit (module docstring)."""

    bounds: Mapping[str, tuple[float, float]] = field(default_factory=lambda: dict(DEFAULT_BOUNDS))
    fit_dt: float = 0.1           # [s] simulation step: frames are decimated to about this
    popsize: int = 10             # differential evolution: population = popsize * 5
    maxiter: int = 40             # generations (then a local least-squares polish)
    tol: float = 1e-4             # relative convergence tolerance of differential evolution
    seed: int = 0
    profile_step: float = 0.25    # a parameter moved by a factor 1 +- this ...
    min_sensitivity: float = 0.05  # ... must raise the RMSPE by at least this share to be identified
    v0_reach: float = 0.8         # desired speed needs the driver once above this share of it
    accel_exponent: float = 4.0   # delta, not fitted

    def __post_init__(self):
        unknown = set(self.bounds) - set(FIT_FIELDS)
        missing = set(FIT_FIELDS) - set(self.bounds)
        if unknown or missing:
            raise ValueError(f"bounds must give exactly {', '.join(FIT_FIELDS)}"
                             + (f"; unknown {', '.join(sorted(unknown))}" if unknown else "")
                             + (f"; missing {', '.join(sorted(missing))}" if missing else ""))
        for name, (lo, hi) in self.bounds.items():
            low, high, _ = FIELD_RANGES[name]
            if not (low < lo < hi <= high):
                raise ValueError(f"bounds[{name!r}] = ({lo}, {hi}) must satisfy {low} < low < high <= {high}")
        if not self.fit_dt > 0:
            raise ValueError(f"fit_dt={self.fit_dt!r} must be > 0 s")
        for name in ("popsize", "maxiter"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name}={getattr(self, name)!r} must be >= 1")

    def replace(self, **changes) -> "FitConfig":
        return replace(self, **changes)


def _population(values: np.ndarray, accel_exponent: float) -> DriverParamArrays:
    """DriverParamArrays of S candidates from a (len(FIT_FIELDS), S) array (MOBIL fields unused)."""
    s = values.shape[1]
    fixed = {name: np.zeros(s) for name in ("politeness", "lane_change_threshold", "safe_braking")}
    return DriverParamArrays(**fixed, **{name: values[i] for i, name in enumerate(FIT_FIELDS)},
                             accel_exponent=np.full(s, accel_exponent))


def simulate_gaps(params, leader_x, leader_v, x0: float, v0: float, dt: float, length: float) -> np.ndarray:
    """Gaps [m] of IDM followers (one per candidate of ``params``) behind a recorded leader.

    ``leader_x``, ``leader_v``: (K,) the leader's centre [m] and speed [m/s] every ``dt`` s;
    ``x0``, ``v0``: the follower's centre and speed at step 0; ``length``: half the sum of both
    vehicles' lengths [m], so gap = leader_x - x - length. Returns (K, S): step 0 is the recorded
    start. Ballistic update with speeds clipped at 0 (no reversing).
    """
    leader_x = np.asarray(leader_x, dtype=float)
    leader_v = np.asarray(leader_v, dtype=float)
    s = len(np.atleast_1d(params.time_headway))
    x = np.full(s, float(x0))
    v = np.full(s, float(v0))
    gaps = np.empty((len(leader_x), s))
    gaps[0] = leader_x[0] - x - length
    for k in range(1, len(leader_x)):
        a = idm_acceleration(params, v, gaps[k - 1], v - leader_v[k - 1])
        v_new = np.maximum(v + a * dt, 0.0)
        x = x + 0.5 * (v + v_new) * dt
        v = v_new
        gaps[k] = leader_x[k] - x - length
    return gaps


def simulate_gap(params: DriverParams, leader_x, leader_v, x0: float, v0: float, dt: float,
                 length: float) -> np.ndarray:
    """:func:`simulate_gaps` of one driver: (K,) gaps [m]."""
    return simulate_gaps(params, leader_x, leader_v, x0, v0, dt, length)[:, 0]


def rmspe(simulated: np.ndarray, observed: np.ndarray) -> np.ndarray:
    """sqrt(sum (s_sim - s_obs)^2 / sum s_obs^2) over axis 0 (per candidate column)."""
    observed = np.asarray(observed, dtype=float).reshape(len(observed), *([1] * (np.ndim(simulated) - 1)))
    return np.sqrt(np.sum((simulated - observed) ** 2, axis=0) / np.sum(observed ** 2, axis=0))


def _residuals(leader_x, leader_v, gap, x0, v0, dt, length, accel_exponent):
    """r(log theta) = (s_sim - s_data) / sqrt(sum s_data^2), (K, S) for (D, S) candidates: J = sum r^2."""
    scale = math.sqrt(float(np.sum(np.asarray(gap) ** 2)))

    def r(log_theta: np.ndarray) -> np.ndarray:
        sim = simulate_gaps(_population(np.exp(log_theta), accel_exponent), leader_x, leader_v, x0, v0, dt, length)
        return (sim - np.asarray(gap)[:, None]) / scale
    return r


def _objective(residuals):
    def j(log_theta: np.ndarray) -> np.ndarray:
        with np.errstate(over="ignore", invalid="ignore"):
            err = np.sum(residuals(log_theta) ** 2, axis=0)
        return np.where(np.isfinite(err), err, 1e6)
    return j


def _profile_sensitivity(residuals, best: np.ndarray, j_best: float, cfg: FitConfig) -> np.ndarray:
    """Relative RMSPE rise when each log-parameter moves by log(1 + profile_step) with the others
    re-adapting, in the quadratic (Gauss-Newton) approximation of J at ``best``: H = 2 A^T A with A
    the Jacobian of the residuals (central differences, one vectorised call). Unlike the Hessian
    of J itself it needs no exact minimum and is never indefinite; a direction without
    information has an eigenvalue near 0 and so a near-infinite variance."""
    jac = _jacobian(residuals, best)
    if not np.all(np.isfinite(jac)):
        return np.zeros(d)
    h = 2.0 * jac.T @ jac
    lam, vec = np.linalg.eigh(h)
    lam = np.maximum(lam, 1e-12 * max(float(lam.max()), 1e-300))
    var = (vec ** 2) @ (1.0 / lam)  # diagonal of H^-1
    rise = math.log1p(cfg.profile_step) ** 2 / (2.0 * var)
    return np.sqrt(1.0 + rise / max(j_best, 1e-12)) - 1.0


def _jacobian(residuals, theta: np.ndarray, eps: float = 0.02) -> np.ndarray:
    """(K, D) central-difference Jacobian of the residuals in log-parameters (one vectorised call)."""
    d = len(theta)
    points = np.repeat(theta[:, None], 2 * d, axis=1)
    for i in range(d):
        points[i, 2 * i] += eps
        points[i, 2 * i + 1] -= eps
    with np.errstate(over="ignore", invalid="ignore"):
        r = residuals(points)
    return (r[:, 0::2] - r[:, 1::2]) / (2 * eps)


def _polish(residuals, j, best: np.ndarray, j_best: float, bounds) -> tuple[np.ndarray, float]:
    """Local least-squares refinement (``scipy.optimize.least_squares``, trust-region reflective,
    within the bounds) from the global optimiser's best point; kept only if it lowers J."""
    from scipy.optimize import least_squares

    lo, hi = np.array([b[0] for b in bounds]), np.array([b[1] for b in bounds])
    start = np.clip(best, lo + 1e-9, hi - 1e-9)
    try:
        res = least_squares(lambda th: residuals(th[:, None])[:, 0], start,
                            jac=lambda th: _jacobian(residuals, th, 1e-3), bounds=(lo, hi), method="trf",
                            max_nfev=30, x_scale="jac")
    except ValueError:  # non-finite residuals at the start: keep the global optimum
        return best, j_best
    j_new = float(j(res.x[:, None])[0])
    return (np.asarray(res.x, dtype=float), j_new) if j_new < j_best else (best, j_best)


def fit_episode(leader_x, leader_v, follower_x, dt: float, length: float, v0: float | None = None,
                follower_v=None, config: FitConfig | None = None) -> dict[str, Any]:
    """Fit ``FIT_FIELDS`` to one car-following episode (module docstring).

    ``leader_x``, ``leader_v``, ``follower_x`` (and optionally ``follower_v``): (K,) centres [m] and
    speeds [m/s] at the recording's frame interval ``dt`` [s]; ``length``: half the sum of the two
    vehicles' lengths [m]; ``v0``: the follower's starting speed (default ``follower_v[0]``).

    Returns a dict: each fitted field's value, ``rmspe``, per field ``<field>_sensitivity``,
    ``<field>_identified`` (bool) and ``<field>_status`` ("identified", "flat", "at bound" or
    "never approached"), ``not_identified`` (reasons, "; "-joined), ``duration`` [s],
    ``steps``, ``generations``.
    """
    cfg = config or FitConfig()
    leader_x, leader_v, follower_x = (np.asarray(a, dtype=float) for a in (leader_x, leader_v, follower_x))
    if not (len(leader_x) == len(leader_v) == len(follower_x)) or len(leader_x) < 3:
        raise ValueError("leader_x, leader_v and follower_x must have the same length >= 3, got "
                         f"{len(leader_x)}, {len(leader_v)}, {len(follower_x)}")
    if v0 is None:
        if follower_v is None:
            raise ValueError("give v0 or follower_v")
        v0 = float(np.asarray(follower_v, dtype=float)[0])
    from scipy.optimize import differential_evolution

    stride = max(1, int(round(cfg.fit_dt / dt)))
    lx, lv, fx = leader_x[::stride], leader_v[::stride], follower_x[::stride]
    step_dt = dt * stride
    gap = lx - fx - length
    residuals = _residuals(lx, lv, gap, fx[0], v0, step_dt, length, cfg.accel_exponent)
    j = _objective(residuals)
    bounds = [tuple(math.log(b) for b in cfg.bounds[name]) for name in FIT_FIELDS]
    result = differential_evolution(j, bounds, popsize=cfg.popsize, maxiter=cfg.maxiter, tol=cfg.tol,
                                    seed=cfg.seed, vectorized=True, updating="deferred", polish=False,
                                    init="sobol")
    best = np.asarray(result.x, dtype=float)
    j_best = float(j(best[:, None])[0])
    best, j_best = _polish(residuals, j, best, j_best, bounds)
    sensitivity = _profile_sensitivity(residuals, best, j_best, cfg)
    values = np.exp(best)
    out: dict[str, Any] = {name: float(v) for name, v in zip(FIT_FIELDS, values)}
    out["rmspe"] = math.sqrt(j_best)
    reasons = []
    follower_speed = np.gradient(follower_x, dt) if follower_v is None else np.asarray(follower_v, dtype=float)
    for i, name in enumerate(FIT_FIELDS):
        lo, hi = cfg.bounds[name]
        status, why = "identified", None
        if sensitivity[i] < cfg.min_sensitivity:
            status = "flat"
            why = f"{name}: flat error (a +-{cfg.profile_step:.0%} change moves the RMSPE by {sensitivity[i]:.1%})"
        if values[i] <= lo * 1.02 or values[i] >= hi / 1.02:
            status, why = "at bound", f"{name}: estimate {values[i]:.3g} at its bound [{lo:g}, {hi:g}]"
        if name == "desired_speed" and np.nanmax(follower_speed) < cfg.v0_reach * values[i]:
            status, why = "never approached", (f"desired_speed: never approached (top speed "
                                               f"{np.nanmax(follower_speed):.1f} m/s < {cfg.v0_reach:.0%} of {values[i]:.1f})")
        out[f"{name}_sensitivity"] = float(sensitivity[i])
        out[f"{name}_identified"] = status == "identified"
        out[f"{name}_status"] = status
        if why:
            reasons.append(why)
    out["not_identified"] = "; ".join(reasons)
    out["duration"] = float((len(leader_x) - 1) * dt)
    out["steps"] = int(len(lx))
    out["generations"] = int(result.nit)
    return out
