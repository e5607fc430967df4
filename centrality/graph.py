"""The traffic graph G_t of the paper: vehicles are vertices, edges join vehicles within a radius.

Everything here works frame by frame on plain arrays; long recordings are processed in chunks of
frames (:func:`frame_chunks`) so that the temporary ``(chunk, N, N)`` arrays, not ``(T, N, N)``
ones, bound the memory.
"""

from __future__ import annotations

import numpy as np

from ._checks import as_graph_inputs

#: Temporary per-chunk arrays hold about this many (frame, vehicle pair) entries: 2**18 float64
#: values are 2 MiB, so that per-chunk overheads are amortised (N = 22: about 1130 frames a
#: chunk) while peak memory stays flat for any T (N = 50: about 210 frames a chunk).
CHUNK_ENTRIES = 2**18


def frame_chunks(n_frames: int, n_vehicles: int, chunk_frames: int | None = None):
    """Yield ``slice`` objects covering ``range(n_frames)`` in consecutive chunks.

    ``chunk_frames`` None picks ``CHUNK_ENTRIES // (N (N - 1) / 2)`` frames (at least 1).
    """
    if chunk_frames is None:
        chunk_frames = max(1, CHUNK_ENTRIES // max(1, n_vehicles * (n_vehicles - 1) // 2))
    for start in range(0, n_frames, chunk_frames):
        yield slice(start, min(n_frames, start + chunk_frames))


def present_mask(pos: np.ndarray) -> np.ndarray:
    """(T, N) bool: True where both coordinates of a vehicle are known."""
    return ~np.isnan(pos).any(axis=-1)


class Pairs:
    """The P = N (N - 1) / 2 unordered vehicle pairs (i < j) in row-major order, as in
    ``scipy.spatial.distance.pdist``. Per-chunk quantities are pair-major ``(P, C)`` arrays
    for C frames: half the size of square ``(C, N, N)`` ones, and operations run along the
    long, contiguous frame axis."""

    def __init__(self, n: int):
        self.n = n
        self.i, self.j = np.triu_indices(n, 1)
        self.size = self.i.size
        # pairs (k, k+1) ... (k, N-1) are the contiguous run starts[k]:starts[k+1]
        self._starts = np.searchsorted(self.i, np.arange(n))
        # Vehicle sums: pairs with j == k become a contiguous run after a fixed permutation.
        # np.add.reduceat sums each run in a fixed order, so results do not depend on the
        # chunk length (a BLAS product's blocking could).
        self._by_j = np.argsort(self.j, kind="stable")
        self._col_starts = np.searchsorted(self.j[self._by_j], np.arange(1, n))

    def squared_distances(self, pos: np.ndarray) -> np.ndarray:
        """Pair-major ``(P, C)`` squared Euclidean distances [m^2] of each pair at each of the
        C frames of ``pos`` (C, N, 2); NaN when either vehicle is absent.

        Pair-major because it is computed with one broadcast subtraction per leading vehicle
        over contiguous rows (no (C, P) gathers): about 3x faster than working frame-major.
        """
        c, n = pos.shape[:2]
        x = pos[:, :, 0].T.copy()
        y = pos[:, :, 1].T.copy()
        dx = np.empty((self.size, c))
        dy = np.empty((self.size, c))
        for k in range(n - 1):
            run = slice(self._starts[k], self._starts[k + 1])
            np.subtract(x[k], x[k + 1 :], out=dx[run])
            np.subtract(y[k], y[k + 1 :], out=dy[run])
        dx *= dx
        dy *= dy
        dx += dy
        return dx

    def vehicle_sums(self, values: np.ndarray) -> np.ndarray:
        """(C, N): for each vehicle k, the sum of ``values[p]`` over the pairs p holding k;
        ``values`` is pair-major ``(P, C)``."""
        out = np.zeros((self.n, values.shape[1]))
        if self.n >= 2 and values.shape[1]:
            out[:-1] = np.add.reduceat(values, self._starts[:-1], axis=0)
            out[1:] += np.add.reduceat(values[self._by_j], self._col_starts, axis=0)
        return out.T


_PAIRS: dict[int, Pairs] = {}


def pairs(n: int) -> Pairs:
    """The (cached) :class:`Pairs` of N vehicles."""
    if n not in _PAIRS:
        _PAIRS[n] = Pairs(n)
    return _PAIRS[n]


def adjacency(sq_dist: np.ndarray, radius: float | None) -> np.ndarray:
    """Edge of each pair from its squared distance: both vehicles present and
    ``d <= radius``, tested as ``d**2 <= radius**2`` (None: any distance). The one definition
    of an edge, used by every function of the package."""
    if radius is None:
        return ~np.isnan(sq_dist)
    return sq_dist <= radius * radius  # NaN (an absent vehicle) compares False


def traffic_graph(positions, radius=None, *, chunk_frames=None) -> np.ndarray:
    """Weighted adjacency matrix A_t of the traffic graph at every frame.

    ``A[t, k, m] = d(v_k, v_m) = ||p_k(t) - p_m(t)||_2`` (metres) for ``k != m`` when both
    vehicles are present and ``d <= radius`` (every present pair when ``radius`` is None; the
    test is made as ``d**2 <= radius**2``, here and in every function of the package), and 0
    otherwise (no edge, an absent vehicle, the diagonal). Two vehicles at exactly the same
    position are adjacent at distance 0, which this dense form cannot tell from "no edge";
    :func:`centrality.closeness_centrality` works from the positions and keeps such an edge.

    Parameters
    ----------
    positions : array (T, N, 2)
        x, y of each vehicle at each frame [m]; a NaN row means the vehicle is absent.
    radius : float >= 0 or None
        Neighbourhood radius [m]; None gives the complete graph over present vehicles.

    Returns
    -------
    A : float64 array (T, N, N), symmetric, zero diagonal. That is 8 N^2 bytes a frame (2 GB
    for T = 100,000, N = 50); the centrality functions never build it.

    Example
    -------
    >>> import numpy as np
    >>> p = np.array([[[0.0, 0.0], [3.0, 4.0], [30.0, 0.0]]])
    >>> traffic_graph(p, radius=10.0)[0]
    array([[0., 5., 0.],
           [5., 0., 0.],
           [0., 0., 0.]])
    """
    pos, radius, chunk_frames = as_graph_inputs(positions, radius, chunk_frames)
    n_frames, n = pos.shape[:2]
    pr = pairs(n)
    out = np.zeros((n_frames, n, n))
    for sl in frame_chunks(n_frames, n, chunk_frames):
        sq = pr.squared_distances(pos[sl])
        weight = np.where(adjacency(sq, radius), np.sqrt(sq), 0.0).T  # (C, P)
        out[sl, pr.i, pr.j] = weight
        out[sl, pr.j, pr.i] = weight
    return out
