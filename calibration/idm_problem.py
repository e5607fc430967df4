"""The IDM fit's objective: simulated followers behind a recorded leader, the spacing residuals,
their Jacobian and the (vectorised) local optimisers. Split out of :mod:`calibration.idm_fit`
(which re-exports :func:`simulate_gaps` and :func:`simulate_gap`); see its docstring for the model.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from socialdrive.traffic.drivers import idm_acceleration
from socialdrive.traffic.params import DriverParamArrays

from .idm_prior import FIT_FIELDS


def _population(values: np.ndarray, accel_exponent: float) -> DriverParamArrays:
    """DriverParamArrays of S candidates from a (len(FIT_FIELDS), S) array (MOBIL fields unused)."""
    s = values.shape[1]
    fixed = {name: np.zeros(s) for name in ("politeness", "lane_change_threshold", "safe_braking")}
    return DriverParamArrays(
        **fixed, **{name: values[i] for i, name in enumerate(FIT_FIELDS)}, accel_exponent=np.full(s, accel_exponent)
    )


def simulate_gaps(params, leader_x, leader_v, x0: float, v0: float, dt: float, length: float) -> np.ndarray:
    """Gaps [m] of IDM followers (one per candidate of ``params``) behind a recorded leader.

    ``leader_x``, ``leader_v``: (K,) the leader's centre [m] and speed [m/s] every ``dt`` s;
    ``x0``, ``v0``: the follower's centre and speed at step 0 (scalars, or one per candidate); ``length``: half the sum of both
    vehicles' lengths [m], so gap = leader_x - x - length. Returns (K, S): step 0 is the recorded
    start. Ballistic update with speeds clipped at 0 (no reversing).
    """
    leader_x = np.asarray(leader_x, dtype=float)
    leader_v = np.asarray(leader_v, dtype=float)
    s = len(np.atleast_1d(params.time_headway))
    x = np.broadcast_to(np.asarray(x0, dtype=float), (s,)).copy()
    v = np.broadcast_to(np.asarray(v0, dtype=float), (s,)).copy()
    gaps = np.empty((len(leader_x), s))
    gaps[0] = leader_x[0] - x - length
    for k in range(1, len(leader_x)):
        a = idm_acceleration(params, v, gaps[k - 1], v - leader_v[k - 1])
        v_new = np.maximum(v + a * dt, 0.0)
        x = x + 0.5 * (v + v_new) * dt
        v = v_new
        gaps[k] = leader_x[k] - x - length
    return gaps


def simulate_gap(params, leader_x, leader_v, x0: float, v0: float, dt: float, length: float) -> np.ndarray:
    """:func:`simulate_gaps` of one driver: (K,) gaps [m]."""
    return simulate_gaps(params, leader_x, leader_v, x0, v0, dt, length)[:, 0]


# -- the objective ---------------------------------------------------------------------------------
class _Problem:
    """One episode's residuals: r(theta) = (s_sim - s_data) / sqrt(sum s_data^2), (K, S) for (D, S)
    parameters, so J = sum r^2 per column. theta: the log of ``FIT_FIELDS``, then (when
    ``initial``) the follower's initial position and speed offsets [m, m/s] from the recorded ones:
    nuisance parameters, since a start off by a measurement error would persist as a systematic
    spacing error for as long as the driver takes to relax it."""

    def __init__(self, lx, lv, gap, x0, v0, dt, length, accel_exponent, initial: bool):
        self.lx, self.lv, self.gap = lx, lv, np.asarray(gap, dtype=float)
        self.x0, self.v0, self.dt, self.length, self.accel_exponent = x0, v0, dt, length, accel_exponent
        self.initial = initial
        self.scale = math.sqrt(float(np.sum(self.gap**2)))

    def residuals(self, theta: np.ndarray) -> np.ndarray:
        n = len(FIT_FIELDS)
        x0 = self.x0 + (theta[n] if self.initial else 0.0)
        v0 = np.maximum(self.v0 + (theta[n + 1] if self.initial else 0.0), 0.0)
        with np.errstate(over="ignore", invalid="ignore"):
            sim = simulate_gaps(
                _population(np.exp(theta[:n]), self.accel_exponent), self.lx, self.lv, x0, v0, self.dt, self.length
            )
            r = (sim - self.gap[:, None]) / self.scale
        return np.where(np.isfinite(r), r, 1e3)

    def j(self, theta: np.ndarray) -> np.ndarray:
        return np.sum(self.residuals(theta) ** 2, axis=0)


def _differences(problem: _Problem, points: np.ndarray, eps: float) -> tuple[np.ndarray, np.ndarray]:
    """(r at P points (K, P), central-difference Jacobians (K, P, D)) of (P, D) points: every
    point and its 2D shifted copies in one vectorised call."""
    p, d = points.shape
    cand = np.repeat(points[:, :, None], 2 * d + 1, axis=2)  # (P, D, 2D+1)
    for i in range(d):
        cand[:, i, 2 * i + 1] += eps
        cand[:, i, 2 * i + 2] -= eps
    r = problem.residuals(cand.transpose(1, 0, 2).reshape(d, p * (2 * d + 1)))
    r = r.reshape(len(problem.gap), p, 2 * d + 1)
    return r[:, :, 0], (r[:, :, 1::2] - r[:, :, 2::2]) / (2 * eps)


def _jacobian(problem: _Problem, theta: np.ndarray, eps: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """(r at theta (K,), central-difference Jacobian (K, D)) in log-parameters, one vectorised call."""
    r, jac = _differences(problem, theta[None, :], eps)
    return r[:, 0], jac[:, 0, :]


def _polish(problem: _Problem, best: np.ndarray, j_best: float, lo: np.ndarray, hi: np.ndarray):
    """Local least-squares refinement of J (``scipy.optimize.least_squares``, trust-region
    reflective, within the bounds) from the global optimiser's best point; kept if it lowers J."""
    from scipy.optimize import least_squares

    start = np.clip(best, lo + 1e-9, hi - 1e-9)
    try:
        res = least_squares(
            lambda th: problem.residuals(th[:, None])[:, 0],
            start,
            jac=lambda th: _jacobian(problem, th, 1e-3)[1],
            bounds=(lo, hi),
            method="trf",
            max_nfev=30,
            x_scale="jac",
        )
    except ValueError:  # non-finite residuals at the start: keep the global optimum
        return best, j_best
    j_new = float(problem.j(res.x[:, None])[0])
    return (np.asarray(res.x, dtype=float), j_new) if j_new < j_best else (best, j_best)


class _Search(NamedTuple):
    """Where one fit searches, in log space: each coordinate within [``lo``, ``hi``], pulled
    towards ``mu`` by the Gaussian prior's penalty ``((theta - mu) inv_tau)^2`` (``inv_tau`` 0: no
    prior on that coordinate). The local optimisers, the profile and the fit share it."""

    mu: np.ndarray
    inv_tau: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    def penalty(self, theta: np.ndarray) -> np.ndarray:
        """``sum ((theta - mu) inv_tau)^2`` over the last axis of ``theta`` (D,) or (P, D)."""
        return np.sum(((theta - self.mu) * self.inv_tau) ** 2, axis=-1)

    def objective(self, n_eff: float, j: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """The penalised objective ``F = n_eff log J + penalty`` of points ``theta`` (P, D) whose
        mean squared spacing errors are ``j`` (P,)."""
        return n_eff * np.log(np.maximum(j, 1e-300)) + self.penalty(theta)


def _lm(
    problem: _Problem,
    theta: np.ndarray,
    free: np.ndarray,
    weight: float,
    search: _Search,
    iterations: int,
    eps: float = 0.02,
) -> np.ndarray:
    """Levenberg-Marquardt on P problems at once: minimise ``G = weight J + search.penalty(theta)``
    over the ``free`` (P, D) coordinates of ``theta`` (P, D), within [lo, hi]. One simulation call per
    iteration: the trial points and their Jacobians are evaluated together (a rejected step keeps the
    previous point and Jacobian and retries with more damping). Returns the (P, D) minimisers."""
    mu, inv_tau, lo, hi = search
    p, d = theta.shape
    theta = np.clip(theta.copy(), lo, hi)

    def evaluate(points):
        r, jac = _differences(problem, points, eps)
        return r, jac * free[None, :, :]

    def objective(points, r):
        return weight * np.sum(r**2, axis=0) + search.penalty(points)

    r, jac = evaluate(theta)
    g_val = objective(theta, r)
    lam = np.full(p, 1e-2)
    eye = np.eye(d)
    for _ in range(iterations):
        a = np.einsum("kpi,kpj->pij", jac, jac)
        grad = weight * np.einsum("kpi,kp->pi", jac, r) + ((theta - mu) * inv_tau**2) * free
        h = weight * a + np.einsum("pi,ij->pij", (inv_tau**2) * free, eye)
        damp = h + lam[:, None, None] * (np.einsum("pii->pi", h)[:, :, None] * eye + 1e-9 * eye)
        damp = np.where(free[:, :, None] & free[:, None, :], damp, eye)
        step = -np.linalg.solve(damp, (grad * free)[:, :, None])[:, :, 0]
        trial = np.clip(theta + step * free, lo, hi)
        r_t, jac_t = evaluate(trial)
        g_t = objective(trial, r_t)
        better = g_t < g_val
        theta = np.where(better[:, None], trial, theta)
        r = np.where(better[None, :], r_t, r)
        jac = np.where(better[None, :, None], jac_t, jac)
        g_val = np.where(better, g_t, g_val)
        lam = np.where(better, lam / 3.0, lam * 4.0)
    return theta
