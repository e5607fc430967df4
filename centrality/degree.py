"""Degree centrality C_D: the running count of new, not-faster neighbours (paper, equation "degree").

Why it needs no loop over frames: a pair (k, m) can add to a count only at the first frame
it is ever adjacent (afterwards it has been seen), so the whole recording reduces to one event
per pair. Chunks of frames find the first adjacency of the pairs not seen before; each event
adds 1 to the vehicle(s) not slower than the other at that frame, and a cumulative sum over time
turns the events into the running counts.
"""

from __future__ import annotations

import numpy as np

from ._checks import as_chunk_frames, as_positions, as_radius, as_speeds
from .graph import adjacency, frame_chunks, pairs, present_mask


def degree_centrality(positions, speeds, radius, *, chunk_frames=None) -> np.ndarray:
    """Degree centrality of each vehicle: how many vehicles it has newly come near while not slower.

    With N_k(t) = {m != k present at t : d(v_k, v_m) <= radius and nu_m <= nu_k}::

        C_D^k[t] = |{m in N_k(t) : (k, m) not an edge of G_tau for any tau < t}| + C_D^k[t - 1]

    A pair that is adjacent at the first frame where either of its vehicles is present is
    marked seen without being counted, so counts start at 0 and the first frame of a recording
    (or a vehicle entering next to others) does not read as a burst of overtakes. A vehicle that
    is absent for a while keeps its count and the pairs it has seen. Equal speeds count for both
    vehicles. Units: vehicles (a count); NaN where the vehicle is absent.

    Parameters
    ----------
    positions : array (T, N, 2)
        x, y [m]; a NaN row means absent.
    speeds : array (T, N)
        Speed nu [m/s] of each vehicle; must be finite wherever the position is present.
    radius : float >= 0 or None
        Neighbourhood radius [m] (``d <= radius``); None makes every present pair adjacent.
    chunk_frames : int, optional
        Frames processed at once; the result does not depend on it.

    Returns
    -------
    C_D : float64 array (T, N), a count of vehicles; NaN where the vehicle is absent.

    Example
    -------
    Vehicle 0 at 30 m/s starts 50 m behind vehicle 1 at 20 m/s and passes it:

    >>> import numpy as np
    >>> t = np.arange(8.0)
    >>> x = np.stack([30 * t, 50 + 20 * t], axis=1)
    >>> p = np.stack([x, np.zeros_like(x)], axis=-1)
    >>> v = np.tile([30.0, 20.0], (8, 1))
    >>> degree_centrality(p, v, radius=20.0)[:, 0]
    array([0., 0., 0., 1., 1., 1., 1., 1.])
    >>> degree_centrality(p, v, radius=20.0)[:, 1]   # the slower one being passed
    array([0., 0., 0., 0., 0., 0., 0., 0.])
    """
    pos = as_positions(positions)
    present = present_mask(pos)
    v = as_speeds(speeds, pos.shape[:2], present)
    radius = as_radius(radius)
    chunk_frames = as_chunk_frames(chunk_frames)
    n_frames, n = pos.shape[:2]
    pr = pairs(n)
    # First frame each vehicle is present (n_frames when never).
    first = np.where(present.any(axis=0), present.argmax(axis=0), n_frames) if n_frames else np.zeros(n, int)
    seen = np.zeros(pr.size, dtype=bool)
    counts = np.zeros((n_frames, n))  # events first, running counts after the cumsum
    for sl in frame_chunks(n_frames, n, chunk_frames):
        adj = adjacency(pr.squared_distances(pos[sl]), radius)  # (P, C)
        new = adj.any(axis=1) & ~seen
        if not new.any():
            continue
        pair = np.flatnonzero(new)
        t = sl.start + adj[pair].argmax(axis=1)  # first adjacency of each newly seen pair
        seen[pair] = True
        i, j = pr.i[pair], pr.j[pair]
        counted = (t != first[i]) & (t != first[j])
        vi, vj = v[t, i], v[t, j]
        for k, keep in ((i, counted & (vj <= vi)), (j, counted & (vi <= vj))):
            np.add.at(counts, (t[keep], k[keep]), 1.0)
    np.cumsum(counts, axis=0, out=counts)
    counts[~present] = np.nan
    return counts
