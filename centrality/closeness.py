"""Closeness centrality C_C of every vehicle at every frame (paper, equation "closeness").

Why it is fast: the complete graph (``radius=None``) needs no path search at all, because
Euclidean distances obey the triangle inequality, so the direct edge is a shortest path. In a
radius graph the same argument holds inside any connected component that is a clique; only
the vehicles of the other components (chains such as a - b - c with a, c out of range) need
shortest paths, and those are found by a Floyd-Warshall pass vectorised over all components
of the same size at once, costing K s^3 for K components of s vehicles instead of N^3 per frame.
When numba is installed, a compiled kernel (``_numba.py``) does the radius-graph work frame by
frame instead, several times faster; the numpy path is the reference and the fallback.
"""

from __future__ import annotations

import numpy as np

from . import _numba
from ._checks import as_graph_inputs
from .graph import adjacency, frame_chunks, pairs, present_mask


def closeness_centrality(positions, radius=None, *, chunk_frames=None) -> np.ndarray:
    """Closeness centrality of each vehicle in the traffic graph of each frame.

    For vehicle k at frame t, with n the number of vehicles present at t, r the number of
    vehicles reachable from k in G_t (k included) and d_t the shortest-path distance [m]
    through edges of length ``d(v_k, v_m) <= radius``::

        C_C^k[t] = (r - 1) / sum_{m reachable, m != k} d_t(v_k, v_m)  *  (r - 1) / (n - 1)

    In a connected graph r = n and this is the paper's ``(N - 1) / sum_m d_t(v_k, v_m)``; the
    second factor is the Wasserman-Faust scaling that networkx applies to disconnected graphs,
    so each frame equals ``networkx.closeness_centrality(G_t, distance="weight")``. Units: 1/m.
    An absent vehicle (NaN position) gives NaN; an isolated vehicle, or the only vehicle of a
    frame, gives 0.

    Parameters
    ----------
    positions : array (T, N, 2)
        x, y [m] of each vehicle at each frame; a NaN row means absent.
    radius : float >= 0 or None
        Edge radius [m] (an edge when ``d <= radius``); None gives the complete graph.
    chunk_frames : int, optional
        Frames processed at once (default: sized so temporaries stay a few MiB). The result
        does not depend on it.

    Returns
    -------
    C_C : float64 array (T, N) [1/m]; NaN where the vehicle is absent.

    Example
    -------
    Three vehicles on a line at x = 0, 10, 30 m; with ``radius=15`` the graph is the path
    0 - 1 and vehicle 2 alone:

    >>> import numpy as np
    >>> p = np.array([[[0.0, 0.0], [10.0, 0.0], [30.0, 0.0]]])
    >>> closeness_centrality(p)[0]          # 2/40, 2/30, 2/50
    array([0.05      , 0.06666667, 0.04      ])
    >>> closeness_centrality(p, radius=15.0)[0]   # (1/10) * (1/2)
    array([0.05, 0.05, 0.  ])
    """
    pos, radius, chunk_frames = as_graph_inputs(positions, radius, chunk_frames)
    n_frames, n = pos.shape[:2]
    out = np.empty((n_frames, n))
    for sl in frame_chunks(n_frames, n, chunk_frames):
        out[sl] = _closeness_chunk(pos[sl], radius)
    return out


def _closeness_chunk(pos: np.ndarray, radius: float | None) -> np.ndarray:
    """(C, N) closeness of the C frames of ``pos`` (C, N, 2)."""
    n_frames, n = pos.shape[:2]
    present = present_mask(pos)
    n_present = present.sum(axis=1, keepdims=True)
    pr = pairs(n)
    if radius is None:
        # Complete graph: every present vehicle reaches every other by its direct edge.
        dist = np.sqrt(pr.squared_distances(pos))
        total = pr.vehicle_sums(np.where(np.isnan(dist), 0.0, dist))
        reach = n_present
    else:
        total = np.zeros((n_frames, n))
        reach = np.ones((n_frames, n), dtype=np.int64)
        x, y = np.ascontiguousarray(pos[:, :, 0]), np.ascontiguousarray(pos[:, :, 1])
        if not _numba.run_kernel(x, y, present, radius * radius, total, reach):
            total, reach = _radius_graph_paths(pr, pos, radius)
    with np.errstate(divide="ignore", invalid="ignore"):
        closeness = ((reach - 1) / total) * ((reach - 1) / (n_present - 1))
    closeness = np.where((total > 0) & (n_present > 1), closeness, 0.0)
    closeness[~present] = np.nan
    return closeness


def _radius_graph_paths(pr, pos, radius):
    """(C, N) sums of shortest-path distances [m] and counts of reachable vehicles (self
    included) in the radius graphs of the C frames of ``pos``."""
    n_frames, n = pos.shape[:2]
    n_nodes = n_frames * n
    sq = pr.squared_distances(pos)  # (P, C)
    adj = adjacency(sq, radius)
    # The edge list of the whole chunk, node f * N + k: frames are disjoint blocks, each edge
    # once (i < j). Frame-major order (a transposed copy of the small boolean array), so that
    # `rows` comes sorted as CSR needs.
    flat = np.flatnonzero(adj.T.copy())
    frame, pair = np.divmod(flat, pr.size)
    length = np.sqrt(sq[pair, frame])
    rows = frame * n + pr.i[pair]
    cols = frame * n + pr.j[pair]
    # Direct edges are shortest paths (triangle inequality): exact wherever a component is a clique.
    row_count = np.bincount(rows, minlength=n_nodes)
    degree = row_count + np.bincount(cols, minlength=n_nodes)
    total = np.bincount(rows, weights=length, minlength=n_nodes) + np.bincount(cols, weights=length, minlength=n_nodes)
    reach = degree + 1
    if rows.size:
        _paths_outside_cliques(rows, cols, length, row_count, total, reach)
    return total.reshape(n_frames, n), reach.reshape(n_frames, n)


def _paths_outside_cliques(rows, cols, length, row_count, total, reach) -> None:
    """Overwrite ``total`` and ``reach`` (flat, node f * N + k) for the vehicles of connected
    components that are not cliques, by Floyd-Warshall within each component: components of
    the same size s are stacked into one (K, s, s) array and solved together."""
    from scipy.sparse import csr_matrix  # imported here: only this path needs scipy.sparse
    from scipy.sparse.csgraph import connected_components

    n_nodes = total.size
    indptr = np.zeros(n_nodes + 1, dtype=np.int64)
    np.cumsum(row_count, out=indptr[1:])
    graph = csr_matrix((np.ones(rows.size, dtype=np.int8), cols, indptr), shape=(n_nodes, n_nodes))
    n_comp, labels = connected_components(graph, directed=True, connection="weak")  # weak: undirected
    size = np.bincount(labels, minlength=n_comp)
    edges = np.bincount(labels[rows], minlength=n_comp)
    needs_paths = size * (size - 1) // 2 != edges  # not a clique, so at least 3 vehicles
    if not needs_paths.any():
        return
    # Vehicles of those components sorted by (component size, component): each size is a run,
    # each component s consecutive vehicles; `stack` and `slot` place a vehicle in its (K, s, s).
    nodes = np.flatnonzero(needs_paths[labels])
    node_label = labels[nodes]
    nodes = nodes[np.argsort(size[node_label] * n_comp + node_label, kind="stable")]
    node_size = size[labels[nodes]]
    run_starts = np.flatnonzero(np.r_[True, node_size[1:] != node_size[:-1]])
    rank = np.arange(nodes.size) - np.repeat(run_starts, np.diff(np.r_[run_starts, nodes.size]))
    stack = np.empty(n_nodes, dtype=np.intp)
    slot = np.empty(n_nodes, dtype=np.intp)
    stack[nodes], slot[nodes] = np.divmod(rank, node_size)
    # Size of each edge's component where it needs paths, 0 elsewhere.
    edge_size = np.where(needs_paths, size, 0)[labels[rows]]
    for start, stop in zip(run_starts, np.r_[run_starts[1:], nodes.size]):
        s = int(node_size[start])
        members = nodes[start:stop].reshape(-1, s)  # (K components, s vehicles)
        sel = np.flatnonzero(edge_size == s)
        e_rows, e_cols, e_len = rows[sel], cols[sel], length[sel]
        k, a, b = stack[e_rows], slot[e_rows], slot[e_cols]
        paths = np.full((members.shape[0], s, s), np.inf)
        paths[:, np.arange(s), np.arange(s)] = 0.0
        paths[k, a, b] = e_len
        paths[k, b, a] = e_len
        _floyd_warshall(paths)
        total[members] = paths.sum(axis=2)
        reach[members] = s


def _floyd_warshall(paths: np.ndarray) -> None:
    """In place all-pairs shortest paths of a stack of symmetric (K, s, s) weight matrices
    (inf: no edge). Symmetric, so column m is row m (a contiguous read), and IEEE addition is
    commutative, so the matrices stay exactly symmetric."""
    via = np.empty_like(paths)
    for m in range(paths.shape[1]):
        row = paths[:, m, :]
        np.add(row[:, :, None], row[:, None, :], out=via)
        np.minimum(paths, via, out=paths)
