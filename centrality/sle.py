"""Style likelihood estimates (paper, equation "sle"): how fast a vehicle's centrality changes.

SLE_l = |d C_C / dt| (overtaking and sudden lane changes, from closeness) and
SLE_o = |d C_D / dt| (overspeeding, from degree); SLE_max is the maximum over a time window.
"""
from __future__ import annotations

import warnings

import numpy as np
from scipy.signal import savgol_filter

from ._checks import as_dt, as_series, as_smooth, as_window
from .closeness import closeness_centrality
from .degree import degree_centrality

#: columns of :func:`style_estimates`, in order
COLUMNS = ("sle_l_max", "sle_o_max", "sle_l_mean", "sle_o_mean", "frames")


def sle(series, dt, smooth=None) -> np.ndarray:
    """Style likelihood estimate: the absolute time derivative of a centrality series.

    ``SLE(t) = |d series / dt|`` by ``numpy.gradient`` (central differences inside, one-sided
    at the ends), units of ``series`` per second. Time runs along axis 0. NaN marks an absent
    vehicle: each run of consecutive finite values is differentiated on its own, so a gap
    does not spread NaN into its neighbours; a run of one frame has no derivative (NaN).

    Parameters
    ----------
    series : array (T,) or (T, N)
        Centrality over time (NaN where absent).
    dt : float > 0
        Seconds between frames.
    smooth : (window, order), optional
        Apply a Savitzky-Golay filter (``scipy.signal.savgol_filter``, ``window`` odd frames,
        polynomial ``order`` < window) to each run first; runs shorter than ``window`` are
        left unsmoothed.

    Returns
    -------
    float64 array shaped like ``series``, >= 0 or NaN.

    Example
    -------
    >>> import numpy as np
    >>> sle(np.array([0.0, 0.5, 1.0, 1.5]), dt=0.5)     # slope 1 per second
    array([1., 1., 1., 1.])
    """
    values = as_series(series)
    dt = as_dt(dt)
    smooth = as_smooth(smooth)
    flat = values.reshape(values.shape[0], -1).copy()
    if smooth is not None:
        window, order = smooth
        for column in flat.T:
            for start, stop in _finite_runs(column):
                if stop - start >= window:
                    column[start:stop] = savgol_filter(column[start:stop], window, order)
    return np.abs(_gradient(flat, dt)).reshape(values.shape)


def _finite_runs(column: np.ndarray):
    """(start, stop) of each run of consecutive finite values."""
    finite = np.concatenate(([False], np.isfinite(column), [False]))
    edges = np.flatnonzero(np.diff(finite.view(np.int8)))
    return zip(edges[::2], edges[1::2])


def _gradient(values: np.ndarray, dt: float) -> np.ndarray:
    """``numpy.gradient(run, dt)`` (edge_order=1) applied to every finite run of every column."""
    prev = np.full_like(values, np.nan)
    nxt = np.full_like(values, np.nan)
    prev[1:] = values[:-1]
    nxt[:-1] = values[1:]
    has_prev = np.isfinite(prev)
    has_next = np.isfinite(nxt)
    with np.errstate(invalid="ignore"):
        central = (nxt - prev) / (2.0 * dt)
        forward = (nxt - values) / dt
        backward = (values - prev) / dt
    out = np.where(has_prev & has_next, central,
                   np.where(has_next, forward, np.where(has_prev, backward, np.nan)))
    out[~np.isfinite(values)] = np.nan
    return out


def style_estimates(positions, speeds, dt, radius, window=None, *, smooth=None):
    """SLE_max and mean SLE of every vehicle, from its closeness and degree centrality.

    ``SLE_l = |d C_C / dt|`` [1/(m s)] from :func:`closeness_centrality` and
    ``SLE_o = |d C_D / dt|`` [vehicles/s] from :func:`degree_centrality`, both on the traffic
    graph of the given ``radius``; ``SLE_max = max_{t in window} SLE(t)``. Derivatives are taken
    over the whole recording, then restricted to the window, so its edges are not artefacts.

    Parameters
    ----------
    positions : array (T, N, 2)
        x, y [m]; a NaN row means absent.
    speeds : array (T, N)
        Speeds [m/s], finite wherever the position is present.
    dt : float > 0
        Seconds between frames.
    radius : float >= 0 or None
        Neighbourhood radius [m] of the traffic graph.
    window : (start, stop), optional
        Time window [s] of frames ``start <= t * dt < stop``; None takes every frame.
    smooth : (window, order), optional
        Savitzky-Golay smoothing of the centralities before differentiating (see :func:`sle`).

    Returns
    -------
    pandas.DataFrame, one row per vehicle (index ``vehicle``, 0 .. N-1), columns
    ``sle_l_max, sle_o_max, sle_l_mean, sle_o_mean`` (NaN when no derivative exists in the
    window) and ``frames`` (frames present in the window).

    Example
    -------
    >>> import numpy as np
    >>> t = np.arange(8.0)
    >>> x = np.stack([30 * t, 50 + 20 * t], axis=1)        # vehicle 0 passes vehicle 1
    >>> p = np.stack([x, np.zeros_like(x)], axis=-1)
    >>> v = np.tile([30.0, 20.0], (8, 1))
    >>> est = style_estimates(p, v, dt=1.0, radius=20.0)
    >>> est["sle_o_max"].tolist(), est["frames"].tolist()   # one overtake: a step of 1 -> 0.5/s
    ([0.5, 0.0], [8, 8])
    """
    import pandas as pd  # only for the returned table

    dt = as_dt(dt)
    span = as_window(window)
    closeness = closeness_centrality(positions, radius)
    degree = degree_centrality(positions, speeds, radius)
    sle_l = sle(closeness, dt, smooth)
    sle_o = sle(degree, dt, smooth)
    n_frames, n = closeness.shape
    if span is None:
        rows = slice(None)
    else:
        # Half-open [start, stop) in seconds; the tolerance keeps t = k * dt on the boundary
        # it was meant to be on despite rounding (e.g. 3 * 0.1 != 0.3).
        times = np.arange(n_frames) * dt
        eps = 1e-9 * dt
        rows = (times >= span[0] - eps) & (times < span[1] - eps)
    sle_l, sle_o, present = sle_l[rows], sle_o[rows], ~np.isnan(closeness[rows])
    with warnings.catch_warnings():
        # numpy warns on "All-NaN slice" / "Mean of empty slice": NaN is the intended result.
        warnings.simplefilter("ignore", RuntimeWarning)
        table = {
            "sle_l_max": _nan_reduce(np.nanmax, sle_l),
            "sle_o_max": _nan_reduce(np.nanmax, sle_o),
            "sle_l_mean": _nan_reduce(np.nanmean, sle_l),
            "sle_o_mean": _nan_reduce(np.nanmean, sle_o),
            "frames": present.sum(axis=0).astype(np.int64),
        }
    return pd.DataFrame(table, index=pd.RangeIndex(n, name="vehicle"), columns=list(COLUMNS))


def _nan_reduce(func, values: np.ndarray) -> np.ndarray:
    """Reduce over time ignoring NaN; NaN for a vehicle with no value (not 0, nor a warning)."""
    if values.shape[0] == 0:
        return np.full(values.shape[1], np.nan)
    return func(values, axis=0)
