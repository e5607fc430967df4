"""Style likelihood estimates (paper, equation "sle"): how fast a vehicle's centrality changes.

SLE_l = |d C_C / dt| (overtaking and sudden lane changes, from closeness) and
SLE_o = |d C_D / dt| (overspeeding, from degree); SLE_max is the maximum over a time window.
"""

from __future__ import annotations

import math

import numpy as np

from ._checks import as_dt, as_series, as_smooth, as_window
from .closeness import closeness_centrality
from .degree import degree_centrality
from .graph import CHUNK_ENTRIES, frame_chunks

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
    flat = values.reshape(values.shape[0], values.shape[1] if values.ndim == 2 else 1)
    if smooth is not None:
        from scipy.signal import savgol_filter  # imported here: scipy.signal takes a second to load

        window, order = smooth
        flat = flat.copy()
        for column in flat.T:
            for start, stop in _finite_runs(column):
                if stop - start >= window:
                    column[start:stop] = savgol_filter(column[start:stop], window, order)
    out = np.empty_like(flat)
    # Time chunks with one frame of halo either side: the derivative at t needs t - 1 and t + 1
    # only, so chunks give exactly the whole-series result with bounded temporaries.
    n_frames = flat.shape[0]
    for sl in frame_chunks(n_frames, 1, max(1, CHUNK_ENTRIES // max(1, flat.shape[1]))):
        lo, hi = max(sl.start - 1, 0), min(sl.stop + 1, n_frames)
        grad = _gradient(flat[lo:hi], dt)
        np.abs(grad[sl.start - lo : sl.stop - lo], out=out[sl])
    return out.reshape(values.shape)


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
    out = np.where(has_prev & has_next, central, np.where(has_next, forward, np.where(has_prev, backward, np.nan)))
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
    positions, speeds : arrays (T, N, 2) and (T, N)
        x, y [m] (a NaN row means absent) and speeds [m/s], as in :func:`degree_centrality`.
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
    # Whole (T, N) series are kept one or two at a time (8 N bytes a frame each); everything
    # else works in chunks of frames.
    closeness = closeness_centrality(positions, radius)
    n_frames, n = closeness.shape
    if span is None:
        rows = slice(0, n_frames)
    else:
        # Frames with start <= k * dt < stop; the tolerance keeps k * dt on the side of a
        # boundary it was meant to be on despite rounding (3 * 0.1 != 0.3).
        eps = 1e-9
        rows = slice(
            min(n_frames, max(0, math.ceil(span[0] / dt - eps))), min(n_frames, max(0, math.ceil(span[1] / dt - eps)))
        )
    frames = (~np.isnan(closeness[rows])).sum(axis=0)
    sle_l = sle(closeness, dt, smooth)
    del closeness
    l_max, l_mean = _max_and_mean(sle_l[rows])
    del sle_l
    sle_o = sle(degree_centrality(positions, speeds, radius), dt, smooth)
    o_max, o_mean = _max_and_mean(sle_o[rows])
    table = {
        "sle_l_max": l_max,
        "sle_o_max": o_max,
        "sle_l_mean": l_mean,
        "sle_o_mean": o_mean,
        "frames": frames.astype(np.int64),
    }
    return pd.DataFrame(table, index=pd.RangeIndex(n, name="vehicle"), columns=list(COLUMNS))


def _max_and_mean(values: np.ndarray):
    """Per column maximum and mean over time ignoring NaN (NaN for a column without values),
    accumulated over chunks of frames."""
    n_frames, n = values.shape
    peak = np.full(n, -np.inf)
    total = np.zeros(n)
    count = np.zeros(n)
    for sl in frame_chunks(n_frames, 1, max(1, CHUNK_ENTRIES // max(1, n))):
        block = values[sl]
        known = ~np.isnan(block)
        np.fmax(peak, np.fmax.reduce(block, axis=0, initial=-np.inf), out=peak)
        total += np.where(known, block, 0.0).sum(axis=0)
        count += known.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = total / count
    return np.where(count > 0, peak, np.nan), np.where(count > 0, mean, np.nan)
