"""Driver presets: the paper's Table 3, a versioned JSON file format, and interpolation.

File format (``schema`` = "socialdrive/presets", ``version`` = 1)::

    {"schema": "socialdrive/presets", "version": 1,
     "presets": {"aggressive": {...DriverParams fields...}, "moderate": {...}, "conservative": {...}},
     "classifier": {...optional, written by calibration...},
     "spread": {...optional: preset -> {field: standard deviation in the field's units}...},
     "provenance": {...optional: scenario, samples, seeds, backend, package version...}}

``spread`` (written by ``calibrate --from-tracks``: the per-field standard deviation of a class's
identified drivers) is the driver heterogeneity a simulation draws from (scenario option
``driver_spread``): each HV's field ~ N(preset value, spread), clipped to ``FIELD_RANGES``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Collection, Mapping, Sequence

from .atomic import atomic_json
from .checks import as_float, read_document
from .params import FIELD_RANGES, LATERAL_FIELDS, LONGITUDINAL_FIELDS, DriverParams

SCHEMA = "socialdrive/presets"
VERSION = 1
NAMES = ("aggressive", "moderate", "conservative")

#: Table 3's columns, in its order; the rows of ``_PAPER`` (and other driver tables) follow it.
TABLE3_FIELDS = (*LATERAL_FIELDS, "time_headway", "min_gap", "max_accel", "comfort_decel")


def driver_table(
    rows: Mapping[str, Sequence[float]], columns: Sequence[str] = TABLE3_FIELDS
) -> dict[str, DriverParams]:
    """A table of drivers as the paper prints one: name -> DriverParams of one row of values, in
    the order of ``columns`` (the other fields keep their defaults).

    >>> driver_table({"slow": (0.5, 0.1, 4.0, 2.0, 3.0, 1.5, 2.0)})["slow"].time_headway
    2.0
    """
    return {name: DriverParams(**dict(zip(columns, values, strict=True))) for name, values in rows.items()}


_PAPER = driver_table(
    {  # politeness, lane_change_threshold, safe_braking, time_headway, min_gap, max_accel, comfort_decel
        "aggressive": (0.0, 0.0, 12.0, 0.5, 1.0, 7.0, 12.0),
        "moderate": (0.3, 0.1, 6.0, 1.0, 2.0, 3.0, 7.0),
        "conservative": (1.0, 0.4, 2.0, 3.0, 6.0, 1.0, 2.0),
    }
)


#: The authors' public presets (DESIGN.md, "The paper layout"): aggressive a 9, b 12, d0 0.5,
#: T0 0.5, politeness 0, delta a_th 0, b_safe 12; moderate 3/6/5/1.5/0.5/0.2/3; conservative
#: 2/4/7/2/0.7/0.4/2; desired speed 25 m/s. Shipped as a presets file; ``read("authors")`` reads it.
AUTHORS_FILE = Path(__file__).with_name("presets_authors.json")


def authors() -> dict[str, DriverParams]:
    """The authors' public presets (``AUTHORS_FILE``): name -> DriverParams."""
    return load(AUTHORS_FILE)


def paper() -> dict[str, DriverParams]:
    """The paper's Table 3: ``{"aggressive", "moderate", "conservative"}`` -> DriverParams."""
    return dict(_PAPER)


#: The AVs' driver parameters (their IDM autopilot, and how others predict them), on every
#: backend: Table 3's moderate preset, whatever presets file the HVs drive, so that changing
#: the human drivers never changes the machines.
AV_DRIVER_PARAMS = _PAPER["moderate"]


class PresetsFileError(ValueError):
    """A presets file that is missing, corrupt, or not a socialdrive presets file."""


#: Names ``read`` / ``load`` accept instead of a path: the two shipped tables.
SHIPPED = ("paper", "authors")


def read(path: str | os.PathLike) -> dict[str, Any]:
    """Read and validate a whole presets document; ``presets`` values become DriverParams. The
    names ``"authors"`` (the shipped ``AUTHORS_FILE``) and ``"paper"`` (Table 3, ``paper()``)
    need no file.

    >>> sorted(read("paper")["presets"]) == sorted(read("authors")["presets"]) == sorted(NAMES)
    True
    """
    if str(path) == "paper":  # Table 3 lives in the code, not in a file
        return {"schema": SCHEMA, "version": VERSION, "presets": paper(), "spread": {}}
    path = AUTHORS_FILE if str(path) == "authors" else Path(path)
    if not path.exists():  # the one line also names the shipped tables one may have meant
        raise PresetsFileError(
            f"presets file {str(path)!r} does not exist; give a presets JSON file or a "
            f"shipped name: {', '.join(SHIPPED)}"
        )
    doc = read_document(path, "presets file", PresetsFileError)
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        raise PresetsFileError(f'{str(path)!r} is not a socialdrive presets file (expected "schema": "{SCHEMA}")')
    if doc.get("version") != VERSION:
        raise PresetsFileError(
            f"{str(path)!r} has presets schema version {doc.get('version')!r}; this socialdrive reads version {VERSION}"
        )
    raw = doc.get("presets")
    if not isinstance(raw, dict) or not raw:
        raise PresetsFileError(f'{str(path)!r} has no "presets" object')
    presets = {}
    for name, values in raw.items():
        if not isinstance(values, dict) or set(values) != set(FIELD_RANGES):
            raise PresetsFileError(
                f"{str(path)!r}: preset {name!r} must give exactly the fields {', '.join(FIELD_RANGES)}"
            )
        try:
            presets[name] = DriverParams(**values)
        except ValueError as exc:
            raise PresetsFileError(f"{str(path)!r}: preset {name!r}: {exc}") from None
    doc = dict(doc)
    doc["presets"] = presets
    doc["spread"] = _read_spread(doc.get("spread"), presets, path)
    return doc


def _check_named(name: str, accepted: Collection[str], problem: str) -> None:
    """Nothing when ``name`` is one of ``accepted``, else a ``PresetsFileError``: ``problem``, then
    the accepted names (a file's author sees at once what the file may say instead)."""
    if name not in accepted:
        raise PresetsFileError(f"{problem}; accepted: {', '.join(accepted)}")


def _read_spread(raw, presets: Mapping[str, DriverParams], path) -> dict[str, dict[str, float]]:
    """The optional ``spread`` object: preset name -> {field: standard deviation >= 0}."""
    if raw is None:
        return {}
    where = f'{str(path)!r}: "spread"'
    if not isinstance(raw, dict):
        raise PresetsFileError(f"{where} must map preset names to {{field: standard deviation}}")
    spread = {}
    for name, fields in raw.items():
        _check_named(name, presets, f"{where} names preset {name!r}, which the file does not define")
        if not isinstance(fields, dict):
            raise PresetsFileError(f"{where}[{name!r}] must map fields to standard deviations")
        spread[name] = {}
        for field, sd in fields.items():
            _check_named(field, FIELD_RANGES, f"{where}[{name!r}]: unknown field {field!r}")
            value = as_float(sd)
            if not (value >= 0 and value < float("inf")):
                raise PresetsFileError(f"{where}[{name!r}][{field!r}]={sd!r} must be a standard deviation >= 0")
            spread[name][field] = value
    return spread


def load_spread(path: str | os.PathLike) -> dict[str, dict[str, float]]:
    """The per-preset, per-field standard deviations of a presets file (``{}`` when it has none)."""
    return read(path)["spread"]


def load(path: str | os.PathLike) -> dict[str, DriverParams]:
    """Load the presets of a versioned JSON presets file, or of a name of ``SHIPPED`` (``"paper"``,
    ``"authors"``): name -> DriverParams."""
    return read(path)["presets"]


def save(
    presets: Mapping[str, DriverParams],
    path: str | os.PathLike,
    *,
    classifier: Mapping | None = None,
    provenance: Mapping | None = None,
    spread: Mapping[str, Mapping[str, float]] | None = None,
) -> Path:
    """Write a presets file atomically (a crash never leaves a half-written file). ``spread``:
    preset name -> {field: standard deviation in the field's units} (see the module docstring)."""
    doc: dict[str, Any] = {
        "schema": SCHEMA,
        "version": VERSION,
        "presets": {name: p.to_dict() for name, p in presets.items()},
    }
    if classifier is not None:
        doc["classifier"] = dict(classifier)
    if spread:
        doc["spread"] = {name: {f: float(v) for f, v in fields.items()} for name, fields in spread.items()}
    if provenance is not None:
        doc["provenance"] = dict(provenance)
    return write_json_atomic(doc, path)


def write_json_atomic(doc: Any, path: str | os.PathLike) -> Path:
    """Write ``doc`` as indented JSON atomically (values JSON does not know are written as str)."""
    return atomic_json(doc, path)


def _check_t(t: float) -> float:
    t = float(t)
    if 0.0 <= t <= 1.0:
        return t
    raise ValueError(f"t={t!r} is outside its accepted range [0, 1]")


def interpolate(a: DriverParams, b: DriverParams, t: float, fields: tuple[str, ...] | None = None) -> DriverParams:
    """Linear interpolation ``(1 - t) a + t b`` of the given fields (all fields by default);
    other fields keep ``a``'s values. ``t = 0`` gives ``a``, ``t = 1`` gives ``b``.

    >>> p = paper()
    >>> interpolate(p["conservative"], p["aggressive"], 0.5).time_headway
    1.75
    """
    t = _check_t(t)
    names = tuple(FIELD_RANGES) if fields is None else fields
    unknown = set(names) - set(FIELD_RANGES)
    if unknown:
        raise ValueError(
            f"unknown driver parameter(s) {', '.join(sorted(unknown))}; accepted: {', '.join(FIELD_RANGES)}"
        )
    values = a.to_dict()
    for name in names:
        values[name] = (1.0 - t) * getattr(a, name) + t * getattr(b, name)
    return DriverParams(**values)


def interpolate_lateral(a: DriverParams, b: DriverParams, t: float) -> DriverParams:
    """Interpolate only the MOBIL fields (politeness, lane_change_threshold, safe_braking)."""
    return interpolate(a, b, t, LATERAL_FIELDS)


def interpolate_longitudinal(a: DriverParams, b: DriverParams, t: float) -> DriverParams:
    """Interpolate only the IDM fields (time_headway, min_gap, max_accel, comfort_decel, ...)."""
    return interpolate(a, b, t, LONGITUDINAL_FIELDS)


def aggressiveness(
    level: float,
    lateral: float | None = None,
    longitudinal: float | None = None,
    presets: Mapping[str, DriverParams] | None = None,
) -> DriverParams:
    """A driver at aggressiveness ``level`` in [0, 1] (0 = conservative, 1 = aggressive), or with
    separate lateral / longitudinal levels for the 2-D study."""
    p = dict(presets or paper())
    lat = level if lateral is None else lateral
    lon = level if longitudinal is None else longitudinal
    cons, aggr = p["conservative"], p["aggressive"]
    mixed = interpolate_lateral(cons, aggr, lat)
    return interpolate(mixed, aggr, lon, LONGITUDINAL_FIELDS)
