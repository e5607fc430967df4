"""95 % intervals of the IDM fit: the profile likelihood (the follower's own measurement error) and
the propagated measurement error of the *leader*. Split out of :mod:`calibration.idm_fit`, which
re-exports the public names.

Why the leader. The follower is simulated behind the recorded leader, so the leader's measured
positions ``x~_l = x_l + e`` and the speed derived from them ``v~_l = v_l + D e`` (``D``: the
tracker's derivative filter) are *inputs* of the model. Their error moves the estimate without
leaving a trace in the residuals (the fit absorbs it), so the profile likelihood, conditional on
the recorded leader, misses it. (The leader's position error in the gap itself cancels: residual =
measured minus simulated *follower* position; it enters only through the driver's reaction.)

Leader noise. ``sigma_l`` [m] is estimated from the leader's own positions at the recording's
frame interval by the third differences, where a smooth trajectory leaves nothing and white noise
of variance ``sigma^2`` leaves variance ``(1 + 9 + 9 + 1) sigma^2 = 20 sigma^2``; robustly,

    sigma_l = 1.4826 * median_t |x_l(t+3) - 3 x_l(t+2) + 3 x_l(t+1) - x_l(t)| / sqrt(20)   [m]

(:func:`estimate_leader_noise`; a jerk j [m/s^3] adds about ``j dt^3``: 1e-3 m at 10 Hz).

Propagation (parametric bootstrap, linearised). ``B = FitConfig.leader_draws`` perturbations
``e_b ~ N(0, sigma_l^2)`` white over the frames, the speed perturbed as the code's recordings derive
it, ``D e_b`` with ``D`` a Savitzky-Golay first derivative (order 2, ``FitConfig.leader_speed_window``
s, odd, >= 5 frames; 0: the speed is not derived from the positions and keeps its value). With
``FitConfig.leader_speed_filter`` ``"savgol2"`` / ``"savgol4"`` the fit re-derives the leader's
speed from its positions with that filter (:func:`derivative_filter`, order 2 or 4), and ``D`` is
that same filter, so the intervals describe the speed the fit used. With the
residuals ``r_b = r(theta^; x~_l + e_b, v~_l + D e_b)`` at the estimate, each draw's estimate
moves by one Gauss-Newton step of the fit's objective,

    delta_b = -(w J'J + diag(1 / tau^2))^-1 w J' (r_b - r_0),   w = n_eff / J(theta^),

and ``Sigma_l = sum_b delta_b delta_b' / B`` (log-parameters). Each side of the profile interval
is widened in quadrature, ``h' = sqrt(h^2 + (1.96 sigma_l,f)^2)`` with ``h`` that side's profile
half-width and ``sigma_l,f = sqrt(Sigma_l[f, f])``; a side that reaches a bound is open. The
draws come from ``numpy.random.default_rng(FitConfig.seed)``: the same seed, the same interval.
"""

from __future__ import annotations

import math

import numpy as np

from .idm_prior import FIT_FIELDS
from .idm_problem import _jacobian, _lm, _population, _Problem, _Search, simulate_gaps

CHI2_95 = 3.841458820694124  # chi-square quantile, 1 degree of freedom, 0.95


def estimate_leader_noise(x) -> float:
    """White position noise [m] of a recorded trajectory ``x`` [m] (one value per frame), from its
    third differences (module docstring); 0 for fewer than 4 finite frames.

    >>> t = np.arange(0, 60, 0.04)                                   # 60 s at 25 Hz
    >>> x = 50 + 20 * t + 3 * np.sin(t / 5)                          # a smooth drive
    >>> noisy = x + np.random.default_rng(0).normal(0, 0.1, len(t))  # 0.1 m measurement noise
    >>> round(estimate_leader_noise(noisy), 2), round(estimate_leader_noise(x), 4)
    (0.1, 0.0)
    """
    x = np.asarray(x, dtype=float)
    d3 = np.diff(x[np.isfinite(x)], n=3)
    if not len(d3):
        return 0.0
    return float(1.4826 * np.median(np.abs(d3)) / math.sqrt(20.0))


def speed_filter_frames(window: float, dt: float, frames: int) -> int:
    """Savitzky-Golay window in frames for a ``window`` [s] derivative at ``dt`` [s]: odd, >= 5 (as
    ``calibration.synthetic`` derives its speeds), at most ``frames``; 0 when ``window`` is 0.

    >>> speed_filter_frames(1.0, 0.1, 400), speed_filter_frames(1.0, 0.04, 1500), speed_filter_frames(0, 0.1, 400)
    (11, 25, 0)
    """
    if not window > 0:
        return 0
    w = max(5, int(round(window / dt)) | 1)
    if w > frames:
        w = frames if frames % 2 else frames - 1
    return w if w >= 3 else 0


def derivative_filter(x, dt: float, window: float, order: int = 2) -> np.ndarray:
    """Savitzky-Golay first derivative [m/s] of positions ``x`` [m] (along axis 0) at frame interval
    ``dt`` [s], polynomial ``order`` over a ``window`` [s] (:func:`speed_filter_frames`; the order
    is lowered below the window's frames for very short series); zeros when ``window`` is 0.

    An order-2 filter (the tracker's usual choice) is exact where the acceleration is constant but
    rounds off its changes: where the leader stops braking at 2 m/s^2, a 1.1 s window misses the
    speed by 0.20 m/s. Order 4 over the same window misses it by 0.08 m/s, for about 2.6 times the
    noise (which the intervals propagate; the bias they cannot).

    >>> t = np.arange(0, 20, 0.1)
    >>> v = np.where(t < 10, 10 + 2 * (t - 10), 10.0)              # braking at 2 m/s^2, then steady
    >>> x = np.where(t < 10, 10 * t + (t - 10) ** 2, 10 * t)        # its positions
    >>> [round(float(np.abs(derivative_filter(x, 0.1, 1.1, k) - v)[25:-25].max()), 2) for k in (2, 4)]
    [0.2, 0.08]
    """
    from scipy.signal import savgol_filter

    x = np.asarray(x, dtype=float)
    w = speed_filter_frames(window, dt, len(x))
    if not w:
        return np.zeros_like(x)
    return savgol_filter(x, w, min(int(order), w - 1), deriv=1, delta=dt, axis=0)


def leader_covariance(
    problem: _Problem,
    theta: np.ndarray,
    weight: float,
    inv_tau: np.ndarray,
    sigma: float,
    dt: float,
    stride: int,
    frames: int,
    window: float,
    draws: int,
    seed: int,
    order: int = 2,
) -> np.ndarray:
    """(D, D) covariance of the estimate ``theta`` (log-parameters, then the initial-state offsets)
    from the leader's measurement noise ``sigma`` [m] (module docstring). ``dt`` [s]: the
    recording's frame interval; the fit uses every ``stride``-th of its ``frames`` frames; the
    leader's speed is the :func:`derivative_filter` of ``window`` [s] and ``order``."""
    rng = np.random.default_rng(seed)
    e = sigma * rng.standard_normal((frames, draws))
    de = derivative_filter(e, dt, window, order)
    e, de = e[::stride][: len(problem.lx)], de[::stride][: len(problem.lx)]
    n = len(FIT_FIELDS)
    x0 = problem.x0 + (theta[n] if problem.initial else 0.0)
    v0 = max(problem.v0 + (theta[n + 1] if problem.initial else 0.0), 0.0)
    params = _population(np.repeat(np.exp(theta[:n])[:, None], draws, axis=1), problem.accel_exponent)
    with np.errstate(over="ignore", invalid="ignore"):
        sim = simulate_gaps(
            params, problem.lx[:, None] + e, problem.lv[:, None] + de, x0, v0, problem.dt, problem.length
        )
        r_b = (sim - (problem.gap[:, None] + e)) / problem.scale
    r_b = np.where(np.isfinite(r_b), r_b, 0.0)
    r0, jac = _jacobian(problem, theta)
    h = weight * (jac.T @ jac) + np.diag(np.asarray(inv_tau, dtype=float) ** 2)
    delta = -np.linalg.pinv(h) @ (weight * (jac.T @ (r_b - r0[:, None])))
    return delta @ delta.T / draws


def widen_interval(best, lo, hi, open_lo, open_hi, sd, lo_bound, hi_bound):
    """Each side of the interval ``[lo, hi]`` around ``best`` widened in quadrature by ``1.96 sd``
    (all in log space, one value per field); a side that reaches its bound is open there. Returns
    ``(lo, hi, open_lo, open_hi)``.

    >>> lo, hi, olo, ohi = widen_interval(np.array([0.0]), np.array([-0.03]), np.array([0.04]),
    ...     np.array([False]), np.array([False]), np.array([0.02 / 1.96]), np.array([-1.0]), np.array([0.045]))
    >>> lo.round(4).tolist(), hi.round(4).tolist(), olo.tolist(), ohi.tolist()   # 0.03 -> 0.036, 0.04 -> 0.0447
    ([-0.0361], [0.0447], [False], [False])
    """
    best, sd = np.asarray(best, dtype=float), np.asarray(sd, dtype=float)
    extra = 1.96 * sd
    new_lo = np.where(open_lo, lo, best - np.sqrt((best - lo) ** 2 + extra**2))
    new_hi = np.where(open_hi, hi, best + np.sqrt((hi - best) ** 2 + extra**2))
    open_lo = np.asarray(open_lo, dtype=bool) | (new_lo <= lo_bound + 1e-9)
    open_hi = np.asarray(open_hi, dtype=bool) | (new_hi >= hi_bound - 1e-9)
    return np.maximum(new_lo, lo_bound), np.minimum(new_hi, hi_bound), open_lo, open_hi


def _profile(
    problem: _Problem,
    best: np.ndarray,
    cov: np.ndarray,
    n_eff: float,
    j0: float,
    f_best: float,
    search: _Search,
    cfg,  # FitConfig
):
    """(lo, hi, open_lo, open_hi) per field in log space: the 95 % profile-likelihood interval
    (module docstring), and a profile point whose F is below ``f_best`` by more than 0.5 (the
    estimate was not the minimum), else None. The profile points of all fields are one
    vectorised LM problem."""
    lo, hi = search.lo, search.hi
    d = len(best)
    nf = len(FIT_FIELDS)
    sd = np.sqrt(np.maximum(np.diag(cov), 1e-12))
    half = np.minimum(1.96 * sd, hi - lo)
    steps = np.array([-2.0, -1.0, -0.5, 0.5, 1.0, 2.0])
    starts, free, where = [], [], []
    for k in range(nf):
        for c in steps:
            value = float(np.clip(best[k] + c * half[k], lo[k], hi[k]))
            # warm start: the other fields move along their regression on field k (Gauss-Newton)
            start = best + cov[:, k] / max(cov[k, k], 1e-12) * (value - best[k])
            start[k] = value
            mask = np.ones(d, dtype=bool)
            mask[k] = False
            starts.append(np.clip(start, lo, hi))
            free.append(mask)
            where.append((k, value))
    theta = _lm(problem, np.array(starts), np.array(free), n_eff / max(j0, 1e-300), search, cfg.lm_iterations)
    f_prof = search.objective(n_eff, problem.j(theta.T), theta)
    better = theta[int(np.argmin(f_prof))] if f_prof.min() < f_best - 0.5 else None
    dev = np.maximum(f_prof - f_best, 0.0)
    out_lo, out_hi = np.empty(nf), np.empty(nf)
    open_lo, open_hi = np.zeros(nf, dtype=bool), np.zeros(nf, dtype=bool)
    crit = math.sqrt(CHI2_95)
    for k in range(nf):
        pts = [(where[i][1], dev[i]) for i in range(len(where)) if where[i][0] == k]
        for side, store, flag in ((1, out_hi, open_hi), (-1, out_lo, open_lo)):
            bound = hi[k] if side > 0 else lo[k]
            seq = sorted([(abs(v - best[k]), math.sqrt(dv)) for v, dv in pts if (v - best[k]) * side > 0])
            prev = (0.0, 0.0)
            end = None
            for dist, root in seq:
                if root >= crit:
                    frac = (crit - prev[1]) / max(root - prev[1], 1e-12)
                    end = prev[0] + frac * (dist - prev[0])
                    break
                prev = (dist, root)
            if end is None:
                if len(seq) >= 2 and seq[-1][1] > seq[-2][1] and seq[-1][0] > seq[-2][0]:
                    # beyond the grid: extend the last slope of the signed root deviance
                    (d1, r1), (d2, r2) = seq[-2], seq[-1]
                    end = d2 + (crit - r2) * (d2 - d1) / (r2 - r1)
                else:
                    end = float("inf")
            limit = abs(bound - best[k])
            if end >= limit - 1e-9:
                store[k], flag[k] = bound, True
            else:
                store[k] = best[k] + side * end
    return out_lo, out_hi, open_lo, open_hi, better


def combine_estimates(values, lo, hi, identified, duration) -> tuple[float, float, float, bool, int]:
    """One driver's field from its episodes: (estimate, lo, hi, identified, episode used or -1).

    Identified episodes are combined by inverse variance in log space, each episode's standard
    deviation taken as ``log(hi / lo) / (2 x 1.96)`` (its 95 % interval): ``m = sum w_i log x_i /
    sum w_i``, ``w_i = 1 / sd_i^2``, interval ``exp(m +- 1.96 / sqrt(sum w_i))``. With none
    identified: the longest episode's estimate and interval, not identified.

    >>> est, lo, hi, ok, used = combine_estimates([1.0, 1.2], [0.8, 1.0], [1.25, 1.44], [True, True], [30, 20])
    >>> round(est, 3), ok, used
    (1.116, True, -1)
    """
    values, lo, hi = (np.asarray(a, dtype=float) for a in (values, lo, hi))
    identified, duration = np.asarray(identified, dtype=bool), np.asarray(duration, dtype=float)
    if identified.any():
        sd = np.log(hi[identified] / lo[identified]) / (2 * 1.96)
        w = 1.0 / np.maximum(sd, 1e-6) ** 2
        m = float(np.sum(w * np.log(values[identified])) / np.sum(w))
        half = 1.96 / math.sqrt(float(np.sum(w)))
        return math.exp(m), math.exp(m - half), math.exp(m + half), True, -1
    k = int(np.argmax(duration))
    return float(values[k]), float(lo[k]), float(hi[k]), False, k
