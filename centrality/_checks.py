"""Validation at the package boundary: every public function calls these before any math.

Messages name the parameter, the expected shape or range and the value received, so that a
caller (and the command line, which prints ``ValueError`` messages as one line) can act on them.
centrality is a leaf package, so it keeps these few checks of its own rather than importing them.
"""

from __future__ import annotations

import math
from numbers import Real

import numpy as np


def _float_array(name: str, value, expected: str) -> np.ndarray:
    """``value`` as a float64 array, or a ``ValueError`` naming ``name`` and ``expected``."""
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array of shape {expected}; {exc}") from None


def _pair(value, message: str):
    """The two items of ``value``, or a ``ValueError`` with ``message``."""
    try:
        first, second = value
    except (TypeError, ValueError):
        raise ValueError(message) from None
    return first, second


def _is_int(value) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def _is_finite_real(value) -> bool:
    return not isinstance(value, bool) and isinstance(value, Real) and math.isfinite(value)


def as_positions(positions) -> np.ndarray:
    """``positions`` as a float64 ``(T, N, 2)`` array; NaN marks an absent vehicle."""
    pos = _float_array("positions", positions, "(T, N, 2) in metres")
    if pos.ndim != 3 or pos.shape[2] != 2:
        raise ValueError(
            f"positions must have shape (T, N, 2) (frames, vehicles, x/y in metres); got shape {pos.shape}"
        )
    if np.isinf(pos).any():
        raise ValueError("positions must be finite, or NaN where a vehicle is absent; got an infinite value")
    return pos


def _per_frame(name: str, value, shape: tuple[int, int], present: np.ndarray, what: str) -> np.ndarray:
    """``value`` as a float64 ``(T, N)`` array matching the positions, finite where present."""
    v = _float_array(name, value, f"(T, N) = {shape} {what}")
    if v.shape != shape:
        raise ValueError(f"{name} must have shape (T, N) = {shape} to match positions (T, N, 2); got shape {v.shape}")
    bad = present & ~np.isfinite(v)
    if bad.any():
        t, k = map(int, np.argwhere(bad)[0])
        raise ValueError(
            f"{name} must be finite ({what}) wherever the vehicle's position is present; {name}[{t}, {k}] = {v[t, k]}"
        )
    return v


def as_speeds(speeds, shape: tuple[int, int], present: np.ndarray) -> np.ndarray:
    """``speeds`` as a float64 ``(T, N)`` array matching the positions, finite where present."""
    return _per_frame("speeds", speeds, shape, present, "m/s")


def as_lanes(lanes, shape: tuple[int, int], present: np.ndarray) -> np.ndarray:
    """``lanes`` (lane index) as a float64 ``(T, N)`` array matching the positions, finite where present."""
    return _per_frame("lanes", lanes, shape, present, "lane index")


def as_radius(radius, *, allow_none: bool = True) -> float | None:
    """``radius`` in metres: None (every pair adjacent) or a finite number >= 0."""
    if radius is None and allow_none:
        return None
    if not _is_finite_real(radius) or radius < 0:
        accepted = "a finite number >= 0 (metres) or None" if allow_none else "a finite number >= 0 (metres)"
        raise ValueError(f"radius must be {accepted}; got {radius!r}")
    return float(radius)


def as_dt(dt) -> float:
    """``dt`` in seconds: a finite number > 0."""
    if not _is_finite_real(dt) or dt <= 0:
        raise ValueError(f"dt must be a finite number of seconds > 0; got {dt!r}")
    return float(dt)


def as_series(series) -> np.ndarray:
    """``series`` as float64, shape ``(T,)`` or ``(T, N)`` (time along axis 0)."""
    s = _float_array("series", series, "(T,) or (T, N)")
    if s.ndim not in (1, 2):
        raise ValueError(f"series must have shape (T,) or (T, N) (time along axis 0); got shape {s.shape}")
    return s


def as_smooth(smooth) -> tuple[int, int] | None:
    """``smooth``: None or ``(window, order)``, window an odd integer >= 3, 0 <= order < window."""
    if smooth is None:
        return None
    window, order = _pair(smooth, f"smooth must be None or a pair (window, order); got {smooth!r}")
    if not _is_int(window) or window < 3 or window % 2 == 0:
        raise ValueError(f"smooth window must be an odd integer >= 3 (frames); got {window!r}")
    if not _is_int(order) or not 0 <= order < window:
        raise ValueError(f"smooth order must be an integer with 0 <= order < window = {window}; got {order!r}")
    return int(window), int(order)


def as_window(window) -> tuple[float, float] | None:
    """``window``: None (all frames) or ``(start, stop)`` in seconds with 0 <= start < stop."""
    if window is None:
        return None
    try:
        start, stop = (float(w) for w in window)
    except (TypeError, ValueError):
        raise ValueError(f"window must be None or a pair (start, stop) in seconds; got {window!r}") from None
    if not (math.isfinite(start) and start >= 0 and stop > start):
        raise ValueError(f"window must satisfy 0 <= start < stop (seconds); got {window!r}")
    return start, stop


def as_chunk_frames(chunk_frames) -> int | None:
    if chunk_frames is None:
        return None
    if not _is_int(chunk_frames) or chunk_frames < 1:
        raise ValueError(f"chunk_frames must be None or an integer >= 1; got {chunk_frames!r}")
    return int(chunk_frames)


def as_graph_inputs(positions, radius, chunk_frames) -> tuple[np.ndarray, float | None, int | None]:
    """The checked ``(positions, radius, chunk_frames)`` of a function on the traffic graph."""
    return as_positions(positions), as_radius(radius), as_chunk_frames(chunk_frames)
