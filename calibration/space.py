"""The parameter space of a calibration sweep and its samplers.

A ``ParameterSpace`` names, for each ``DriverParams`` field, either a range ``(low, high)`` that
the sweep varies or a fixed value. The default space covers the paper's Table 3 with a margin
(aggressive and conservative values lie inside every range) and fixes ``desired_speed`` = 30 m/s
and ``accel_exponent`` = 4, as the paper does. Fields that are neither varied nor fixed take the
moderate preset's values.

Samplers map the unit hypercube [0, 1)^d (d = number of varied fields) onto the ranges,
``value = low + u (high - low)``:

- ``grid``: ``k`` evenly spaced levels per field (both ends included), ``k^d`` points with the
  largest ``k`` such that ``k^d <= samples`` (at least 2 levels, so ``samples >= 2^d``);
- ``random``: independent uniforms;
- ``lhs``: Latin hypercube (``scipy.stats.qmc.LatinHypercube``): each field's range is cut in
  ``samples`` strata and each stratum is used once;
- ``sobol``: scrambled Sobol sequence (``scipy.stats.qmc.Sobol``), best with a power of 2.

All are seeded: the same space, sampler, count and seed give the same samples.

>>> space = ParameterSpace.default()
>>> samples = space.sample(4, "lhs", seed=0)
>>> len(samples), samples[0].desired_speed
(4, 30.0)
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from socialdrive.traffic.checks import check_choice, check_int, read_document
from socialdrive.traffic.params import FIELD_RANGES, DriverParams, check_field, describe_range

SAMPLERS = ("grid", "random", "lhs", "sobol")

#: The shipped default space, stated once: the paper's Table 3 (aggressive ... conservative) with a
#: margin on each side, and the fields the paper holds fixed (v0 = 30 m/s, delta = 4).
DEFAULTS_FILE = Path(__file__).with_name("defaults.toml")


def _read_defaults() -> tuple[dict[str, tuple[float, float]], dict[str, float]]:
    doc = read_document(DEFAULTS_FILE, "default parameter-space file")
    return (
        {n: (float(lo), float(hi)) for n, (lo, hi) in doc["ranges"].items()},
        {n: float(v) for n, v in doc["fixed"].items()},
    )


DEFAULT_RANGES, DEFAULT_FIXED = _read_defaults()


def _check_range(name: str, low, high) -> tuple[float, float]:
    """Validate one field's sweep range: both ends valid for the field and low <= high."""
    check_choice("driver parameter", name, FIELD_RANGES)
    try:
        lo, hi = check_field(name, low), check_field(name, high)
    except ValueError as exc:
        raise ValueError(f"range of {name}: {exc}") from None
    if lo > hi:
        raise ValueError(f"range of {name}: low={lo:g} > high={hi:g}; give low <= high within {describe_range(name)}")
    return lo, hi


@dataclass(frozen=True)
class ParameterSpace:
    """Ranges of the varied fields and values of the fixed ones (validated on construction).

    ``ranges``: field -> (low, high), both within the field's validity range, low <= high
    (low == high is allowed and behaves as a fixed value). ``fixed``: field -> value.
    A field may not be both. Other fields take ``base``'s values (the moderate preset).
    """

    ranges: Mapping[str, tuple[float, float]] = field(default_factory=lambda: dict(DEFAULT_RANGES))
    fixed: Mapping[str, float] = field(default_factory=lambda: dict(DEFAULT_FIXED))
    base: DriverParams = field(default_factory=DriverParams)

    def __post_init__(self):
        ranges = {}
        for name, bounds in dict(self.ranges).items():
            try:
                low, high = bounds
            except (TypeError, ValueError):
                raise ValueError(f"range of {name} must be [low, high], got {bounds!r}") from None
            ranges[name] = _check_range(name, low, high)
        fixed = {}
        for name, value in dict(self.fixed).items():
            fixed[name] = check_field(name, value)
        both = set(ranges) & set(fixed)
        if both:
            raise ValueError(f"field(s) {', '.join(sorted(both))} are both varied and fixed; give each once")
        if not ranges:
            raise ValueError("the parameter space varies no field; give at least one range")
        # Field order follows DriverParams, so the hypercube's axes do not depend on input order.
        order = [n for n in FIELD_RANGES if n in ranges]
        object.__setattr__(self, "ranges", {n: ranges[n] for n in order})
        object.__setattr__(self, "fixed", {n: fixed[n] for n in FIELD_RANGES if n in fixed})
        if not isinstance(self.base, DriverParams):
            raise ValueError("base must be a DriverParams")

    # -- construction -------------------------------------------------------------------------
    @classmethod
    def default(cls) -> "ParameterSpace":
        return cls()

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any]) -> "ParameterSpace":
        """From ``{"ranges": {field: [low, high]}, "fixed": {field: value}}`` (a TOML document's
        shape). A missing ``ranges`` / ``fixed`` table takes the defaults."""
        unknown = set(data) - {"ranges", "fixed"}
        if unknown:
            raise ValueError(f"unknown parameter-space table(s) {', '.join(sorted(unknown))}; accepted: ranges, fixed")
        ranges = data.get("ranges", DEFAULT_RANGES)
        fixed = data.get("fixed", DEFAULT_FIXED)
        if not isinstance(ranges, Mapping) or not isinstance(fixed, Mapping):
            raise ValueError("parameter space: 'ranges' and 'fixed' must be tables")
        return cls(ranges=dict(ranges), fixed=dict(fixed))

    @classmethod
    def from_toml(cls, path: str | Path) -> "ParameterSpace":
        """Read ``[ranges]`` / ``[fixed]`` tables from a TOML file (or its ``[space]`` table)::

        [ranges]
        time_headway = [0.5, 3.0]
        politeness = [0.0, 1.0]
        [fixed]
        desired_speed = 30.0
        """
        doc = read_document(path, "parameter-space file")
        if "space" in doc:
            doc = doc["space"]
        return cls.from_mapping(doc)

    def with_flags(self, ranges: Iterable[str] = (), fixed: Iterable[str] = ()) -> "ParameterSpace":
        """Override fields from command-line strings ``"field=low:high"`` (vary) and
        ``"field=value"`` (fix). A field set one way is removed from the other."""
        new_ranges, new_fixed = dict(self.ranges), dict(self.fixed)
        for text in ranges:
            name, value = _split_flag(text, "field=low:high")
            parts = value.split(":")
            if len(parts) != 2:
                raise ValueError(f"--range {text!r}: expected field=low:high, e.g. time_headway=0.5:3")
            new_ranges[name] = (_number(name, parts[0]), _number(name, parts[1]))
            new_fixed.pop(name, None)
        for text in fixed:
            name, value = _split_flag(text, "field=value")
            new_fixed[name] = _number(name, value)
            new_ranges.pop(name, None)
        return ParameterSpace(ranges=new_ranges, fixed=new_fixed, base=self.base)

    def to_dict(self) -> dict[str, Any]:
        return {
            "ranges": {n: [lo, hi] for n, (lo, hi) in self.ranges.items()},
            "fixed": dict(self.fixed),
            "base": self.base.to_dict(),
        }

    # -- sampling -----------------------------------------------------------------------------
    @property
    def names(self) -> tuple[str, ...]:
        """The varied fields, in DriverParams order (the hypercube's axes)."""
        return tuple(self.ranges)

    @property
    def dim(self) -> int:
        return len(self.ranges)

    def unit_points(self, samples: int, sampler: str = "lhs", seed: int = 0) -> np.ndarray:
        """(n, d) points of the unit hypercube from ``sampler`` (see the module docstring)."""
        samples = check_int("samples", samples, low=1)
        check_choice("sampler", sampler, SAMPLERS)
        d = self.dim
        if sampler == "grid":
            k = grid_levels(samples, d)
            axes = [np.linspace(0.0, 1.0, k)] * d
            return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, d)
        if sampler == "random":
            return np.random.default_rng(seed).random((samples, d))
        from scipy.stats import qmc

        if sampler == "lhs":
            return qmc.LatinHypercube(d=d, seed=np.random.default_rng(seed)).random(samples)
        engine = qmc.Sobol(d=d, scramble=True, seed=np.random.default_rng(seed))
        with warnings.catch_warnings():  # scipy warns when n is not a power of 2; documented above
            warnings.simplefilter("ignore", UserWarning)
            return engine.random(samples)

    def scale(self, unit: np.ndarray) -> np.ndarray:
        """Map unit-cube points (n, d) onto the ranges: low + u (high - low)."""
        unit = np.asarray(unit, dtype=float)
        low = np.array([lo for lo, _ in self.ranges.values()])
        high = np.array([hi for _, hi in self.ranges.values()])
        return low + unit * (high - low)

    def params(self, values: Mapping[str, float]) -> DriverParams:
        """The DriverParams of one sample: ``values`` for the varied fields, fixed values, base."""
        return DriverParams.from_dict({**self.fixed, **values}, base=self.base)

    def sample(self, samples: int, sampler: str = "lhs", seed: int = 0) -> list[DriverParams]:
        """``samples`` DriverParams drawn with ``sampler`` (``grid`` may give fewer; see above)."""
        points = self.scale(self.unit_points(samples, sampler, seed))
        # Rounding to 1e-9 keeps values stable across platforms when written to and read from files.
        return [self.params({n: round(float(v), 9) for n, v in zip(self.names, row)}) for row in points]


def grid_levels(samples: int, dim: int) -> int:
    """Levels per field of a full grid with at most ``samples`` points (at least 2)."""
    k = int(math.floor(samples ** (1.0 / dim) + 1e-9))
    while (k + 1) ** dim <= samples:
        k += 1
    while k > 1 and k**dim > samples:
        k -= 1
    if k < 2:
        raise ValueError(
            f"samples={samples} is too few for a grid over {dim} fields: a grid needs at least "
            f"2^{dim} = {2**dim} samples; use --sampler lhs|sobol|random or vary fewer fields"
        )
    return k


def _split_flag(text: str, form: str) -> tuple[str, str]:
    if "=" not in text:
        raise ValueError(f"{text!r}: expected {form}")
    name, value = text.split("=", 1)
    name = name.strip()
    check_choice("driver parameter", name, FIELD_RANGES)
    return name, value.strip()


def _number(name: str, text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"{name}={text!r} is not a number; accepted range {describe_range(name)}") from None
