"""Driver parameters: one human driver's IDM (longitudinal) and MOBIL (lateral) parameters.

Field names follow DESIGN.md and the paper's Table 3 (section "Modeling Driver Behaviors").
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields
from typing import Iterable, Mapping

import numpy as np

from .checks import check_keys

#: Validity range of each field: (low, high, low_inclusive). High is always inclusive.
#: The ranges are wide enough for any sweep of interest and narrow enough to reject typos and
#: unit mistakes (a time headway of 100 s, a negative gap).
FIELD_RANGES: dict[str, tuple[float, float, bool]] = {
    "politeness": (0.0, 1.0, True),  # sin(phi_e), MOBIL politeness factor
    "lane_change_threshold": (0.0, 5.0, True),  # Delta a_th [m/s^2]
    "safe_braking": (0.0, 20.0, False),  # b_safe [m/s^2]
    "time_headway": (0.0, 10.0, False),  # T0 [s]
    "min_gap": (0.0, 30.0, True),  # d0 [m], bumper to bumper
    "max_accel": (0.0, 15.0, False),  # acc_max [m/s^2]
    "comfort_decel": (0.0, 20.0, False),  # acc_des [m/s^2]
    "desired_speed": (0.0, 60.0, False),  # v0 [m/s]
    "accel_exponent": (0.0, 10.0, False),  # delta
}

#: Lateral (MOBIL) and longitudinal (IDM) fields, for the 2-D sensitivity study.
LATERAL_FIELDS = ("politeness", "lane_change_threshold", "safe_braking")
LONGITUDINAL_FIELDS = ("time_headway", "min_gap", "max_accel", "comfort_decel", "desired_speed", "accel_exponent")


def describe_range(name: str) -> str:
    low, high, low_inclusive = FIELD_RANGES[name]
    return f"{'[' if low_inclusive else '('}{low:g}, {high:g}]"


def check_field(name: str, value) -> float:
    """Return ``value`` as a float, or raise ``ValueError`` naming the field, value and range."""
    if name not in FIELD_RANGES:
        raise ValueError(f"unknown driver parameter {name!r}; accepted: {', '.join(FIELD_RANGES)}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}={value!r} is not a number; accepted range {describe_range(name)}") from None
    low, high, low_inclusive = FIELD_RANGES[name]
    ok = (v >= low if low_inclusive else v > low) and v <= high and math.isfinite(v)
    if not ok:
        raise ValueError(f"{name}={value!r} is outside its accepted range {describe_range(name)}")
    return v


@dataclass(frozen=True)
class DriverParams:
    """One driver's IDM + MOBIL parameters (immutable, validated on construction).

    IDM:   dv/dt = max_accel [1 - (v / desired_speed)^accel_exponent - (d*/d)^2],
           d* = min_gap + v time_headway + v dv / (2 sqrt(max_accel comfort_decel)).
    MOBIL: change lane when a'_ego - a_ego + politeness ((a'_n - a_n) + (a'_o - a_o))
           > lane_change_threshold and a'_n > -safe_braking.

    Defaults are the paper's moderate preset.

    >>> DriverParams(time_headway=0.5).time_headway
    0.5
    """

    politeness: float = 0.3
    lane_change_threshold: float = 0.1
    safe_braking: float = 6.0
    time_headway: float = 1.0
    min_gap: float = 2.0
    max_accel: float = 3.0
    comfort_decel: float = 7.0
    desired_speed: float = 30.0
    accel_exponent: float = 4.0

    def __post_init__(self):
        for f in fields(self):
            object.__setattr__(self, f.name, check_field(f.name, getattr(self, f.name)))

    def to_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, float], base: "DriverParams | None" = None) -> "DriverParams":
        """Build from a mapping; unknown keys are an error, missing keys come from ``base``."""
        check_keys("driver parameter", data, tuple(FIELD_RANGES))
        values = (base or cls()).to_dict()
        values.update(data)
        return cls(**values)

    def replace(self, **changes) -> "DriverParams":
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class DriverParamArrays:
    """The fields of many drivers as numpy arrays (one entry per vehicle), for vectorised models.

    ``traffic.drivers`` accepts either a ``DriverParams`` or this; numpy broadcasting does the rest.
    """

    politeness: np.ndarray
    lane_change_threshold: np.ndarray
    safe_braking: np.ndarray
    time_headway: np.ndarray
    min_gap: np.ndarray
    max_accel: np.ndarray
    comfort_decel: np.ndarray
    desired_speed: np.ndarray
    accel_exponent: np.ndarray

    @classmethod
    def stack(cls, params: Iterable[DriverParams]) -> "DriverParamArrays":
        params = list(params)
        return cls(**{name: np.array([getattr(p, name) for p in params], dtype=float) for name in FIELD_RANGES})

    def __len__(self) -> int:
        return len(self.politeness)

    def __getitem__(self, index) -> "DriverParamArrays":
        return DriverParamArrays(**{name: getattr(self, name)[index] for name in FIELD_RANGES})
