"""Priors of the per-episode IDM fit (``calibration.idm_fit``): a log-normal prior per field,
``P(theta) = sum_f ((theta_f - mu_f) / tau_f)^2`` in log-parameters, from published ranges
("literature") or fitted across the drivers of a recording ("population"); "none" is no prior.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

#: the fitted IDM fields, in the order of every parameter vector (``calibration.idm_fit`` uses this one)
FIT_FIELDS = ("desired_speed", "time_headway", "min_gap", "max_accel", "comfort_decel")
PRIORS = ("literature", "population", "none")
#: Published IDM ranges (the weak prior "literature": each range taken as +-1 standard deviation of a
#: log-normal). T0, d0, a_max: Treiber and Kesting's calibrations to NGSIM data (T 0.8-1.8 s,
#: s0 1-3 m, a 0.5-2 m/s^2). v0 and a_des are not pinned down by those calibrations; their ranges
#: here are this project's choice around the book's usual highway values (v0 120 km/h, b 1.5 m/s^2).
LITERATURE_RANGES = {
    "desired_speed": (22.0, 40.0),
    "time_headway": (0.8, 1.8),
    "min_gap": (1.0, 3.0),
    "max_accel": (0.5, 2.0),
    "comfort_decel": (0.7, 3.0),
}


@dataclass(frozen=True)
class Prior:
    """A log-normal prior per field: ``mu`` (log of the centre), ``tau`` (standard deviation of the
    log); fields absent are not penalised. ``name``: "literature", "population" or "none"."""

    name: str = "none"
    mu: Mapping[str, float] = field(default_factory=dict)
    tau: Mapping[str, float] = field(default_factory=dict)
    source: Mapping[str, str] = field(default_factory=dict)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(mu, 1/tau) over FIT_FIELDS; 1/tau = 0 where a field has no prior."""
        mu = np.array([self.mu.get(f, 0.0) for f in FIT_FIELDS])
        inv = np.array([1.0 / self.tau[f] if f in self.tau else 0.0 for f in FIT_FIELDS])
        return mu, inv

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "centre": {f: math.exp(m) for f, m in self.mu.items()},
            "log_sd": dict(self.tau),
            "source": dict(self.source),
        }


def literature_prior() -> Prior:
    """The weak prior of ``LITERATURE_RANGES``: mu = log sqrt(lo hi), tau = log(hi / lo) / 2.

    >>> p = literature_prior()
    >>> round(math.exp(p.mu["time_headway"]), 3), round(p.tau["time_headway"], 3)
    (1.2, 0.405)
    """
    mu = {f: 0.5 * math.log(lo * hi) for f, (lo, hi) in LITERATURE_RANGES.items()}
    tau = {f: 0.5 * math.log(hi / lo) for f, (lo, hi) in LITERATURE_RANGES.items()}
    return Prior(
        "literature", mu, tau, {f: f"published range {lo:g}-{hi:g}" for f, (lo, hi) in LITERATURE_RANGES.items()}
    )


def population_prior(values: Mapping[str, np.ndarray], min_drivers: int = 5, min_tau: float = 0.1) -> Prior:
    """A prior fitted across the drivers of a recording: per field, from the values of the drivers
    for whom it is identified, mu = median of log values and tau = 1.4826 x median absolute
    deviation of the logs (the standard deviation for normal data, robust to outliers), at least
    ``min_tau``. A field identified for fewer than ``min_drivers`` drivers takes the literature
    prior (said so in ``source``).

    >>> p = population_prior({"time_headway": np.array([1.0, 1.2, 1.5, 1.1, 1.3])})
    >>> round(math.exp(p.mu["time_headway"]), 2), p.source["min_gap"].startswith("literature")
    (1.2, True)
    """
    lit = literature_prior()
    mu, tau, source = dict(lit.mu), dict(lit.tau), dict(lit.source)
    for f in FIT_FIELDS:
        v = np.asarray(values.get(f, []), dtype=float)
        v = v[np.isfinite(v) & (v > 0)]
        if len(v) >= min_drivers:
            logs = np.log(v)
            mu[f] = float(np.median(logs))
            tau[f] = max(float(1.4826 * np.median(np.abs(logs - mu[f]))), min_tau)
            source[f] = f"population: {len(v)} identified drivers"
        else:
            source[f] = f"literature ({len(v)} identified drivers, fewer than {min_drivers})"
    return Prior("population", mu, tau, source)
