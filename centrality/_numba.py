"""Optional compiled kernel for closeness on radius graphs (numba, when installed).

The numpy path (``closeness._radius_graph_paths``) is the reference and is always available;
this kernel computes the same sums frame by frame without building chunk-wide edge lists,
about 3x faster. It is used only when numba imports and compiles; set the environment
variable ``SOCIALDRIVE_NUMBA=0`` to use the numpy path. Both agree to rounding (tested).

``radius_path_sums`` is plain Python that numba can compile, so its logic is also testable
without numba (slowly, on small inputs).
"""

from __future__ import annotations

import math
import os
import warnings

import numpy as np

_kernel = None  # None: not tried yet; False: unavailable; else the compiled function


def radius_path_sums(x, y, present, r2, total, reach):
    """Per frame: sum of shortest-path distances and number of reachable vehicles (self
    included) of each present vehicle in the graph with edges ``d**2 <= r2``.

    x, y, present: (C, N); total, reach: (C, N) outputs (float64, int64), written where present.
    """
    n_frames, n = x.shape
    members = np.empty(n, dtype=np.int64)  # present vehicles of the frame
    label = np.empty(n, dtype=np.int64)  # component of each present slot
    queue = np.empty(n, dtype=np.int64)
    dist = np.empty((n, n))  # edge lengths between present slots, inf: no edge
    sub = np.empty((n, n))
    for f in range(n_frames):
        m = 0
        for k in range(n):
            if present[f, k]:
                members[m] = k
                m += 1
        for a in range(m):
            dist[a, a] = 0.0
            ka = members[a]
            for b in range(a + 1, m):
                kb = members[b]
                # the same operations, in the same order, as Pairs.squared_distances
                dx = x[f, ka] - x[f, kb]
                dy = y[f, ka] - y[f, kb]
                q = dx * dx + dy * dy
                w = math.sqrt(q) if q <= r2 else math.inf
                dist[a, b] = w
                dist[b, a] = w
            label[a] = -1
        for a in range(m):
            if label[a] >= 0:
                continue
            # breadth-first search of a's component; count its edges
            s = 0
            queue[0] = a
            label[a] = a
            head = 0
            edges = 0
            while head <= s:
                u = queue[head]
                head += 1
                for b in range(m):
                    if b != u and dist[u, b] < math.inf:
                        edges += 1
                        if label[b] < 0:
                            label[b] = a
                            s += 1
                            queue[s] = b
            s += 1
            edges //= 2
            if edges == s * (s - 1) // 2:
                # a clique: direct edges are shortest paths (triangle inequality)
                for i in range(s):
                    acc = 0.0
                    for j in range(s):
                        acc += dist[queue[i], queue[j]]
                    total[f, members[queue[i]]] = acc
                    reach[f, members[queue[i]]] = s
                continue
            for i in range(s):
                for j in range(s):
                    sub[i, j] = dist[queue[i], queue[j]]
            for v in range(s):
                for i in range(s):
                    siv = sub[i, v]
                    if siv == math.inf:
                        continue
                    for j in range(s):
                        c = siv + sub[v, j]
                        if c < sub[i, j]:
                            sub[i, j] = c
            for i in range(s):
                acc = 0.0
                for j in range(s):
                    acc += sub[i, j]
                total[f, members[queue[i]]] = acc
                reach[f, members[queue[i]]] = s


def kernel():
    """The compiled :func:`radius_path_sums`, or None when numba is missing or disabled."""
    global _kernel
    if _kernel is None:
        _kernel = False
        # The project's one numba switch, read as traffic.fast reads it (0 | 1, default 1).
        switch = os.environ.get("SOCIALDRIVE_NUMBA", "1")
        if switch not in ("0", "1"):
            raise ValueError(f"unknown SOCIALDRIVE_NUMBA {switch!r}; accepted: 0, 1")
        if switch == "1":
            try:
                import numba
            except ImportError:
                pass
            else:
                _kernel = numba.njit(cache=True, nogil=True)(radius_path_sums)
    return _kernel or None


def run_kernel(x, y, present, r2, total, reach) -> bool:
    """Run the compiled kernel if there is one; False (nothing written) otherwise or when
    compiling fails, after which the numpy path is used for the rest of the process."""
    global _kernel
    compiled = kernel()
    if compiled is None:
        return False
    try:
        compiled(x, y, present, r2, total, reach)
    except Exception as exc:  # a numba / numpy version mismatch must not break the package
        warnings.warn(
            f"centrality: numba kernel unavailable ({exc.__class__.__name__}: {exc}); using the numpy path",
            RuntimeWarning,
            stacklevel=3,
        )
        _kernel = False
        return False
    return True
