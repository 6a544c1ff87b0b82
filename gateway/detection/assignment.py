"""Optimal assignment (the linear sum assignment problem) for the tracker's few tracks × blobs.

`linear_sum_assignment(cost)` returns (rows, cols) like scipy.optimize.linear_sum_assignment: every row of
a matrix with no more rows than columns (else every column) is assigned to a distinct column so that the
summed cost is minimal; rows ascending. Shortest augmenting paths with row and column potentials (the
Hungarian method in the Jonker-Volgenant form), O(n² m) on plain Python floats: for the 2-10 tracks and
blobs of a frame that is a few microseconds, and it keeps scipy.optimize (which drags in scipy.linalg,
sparse, spatial and OpenBLAS) out of the runtime. tests/detection/test_tracking.py checks it against scipy.
"""

from __future__ import annotations

import math

import numpy as np


def linear_sum_assignment(cost: np.ndarray | list) -> tuple[np.ndarray, np.ndarray]:
    """Minimal-cost assignment of rows to columns: (row indices ascending, their column indices).

    ValueError for a matrix that is not 2-D or holds a NaN or an infinity.
    """
    a = np.asarray(cost, dtype=np.float64)
    if a.ndim != 2:
        raise ValueError(f"cost matrix must be 2-D, got {a.ndim}-D")
    n, m = a.shape
    if n == 0 or m == 0:
        return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
    if not np.all(np.isfinite(a)):
        raise ValueError("cost matrix holds NaN or infinite entries")
    pairs = assign(a.tolist())
    pairs.sort()
    r_idx = np.fromiter((p[0] for p in pairs), dtype=np.intp, count=len(pairs))
    c_idx = np.fromiter((p[1] for p in pairs), dtype=np.intp, count=len(pairs))
    return r_idx, c_idx


def assign(rows: list[list[float]]) -> list[tuple[int, int]]:
    """The minimal-cost (row, column) pairs of a rectangular matrix of finite floats given as lists.

    The core of linear_sum_assignment on plain Python lists (the tracker's matrices are tiny: numpy's
    per-call overhead would be most of the cost). Pairs in no particular order.
    """
    n = len(rows)
    m = len(rows[0]) if n else 0
    if n == 0 or m == 0:
        return []
    if n > m:
        return [(r, c) for c, r in assign([list(col) for col in zip(*rows, strict=True)])]
    inf = math.inf
    u = [0.0] * (n + 1)  # row potentials (1-based; 0 is the virtual start)
    v = [0.0] * (m + 1)  # column potentials
    owner = [0] * (m + 1)  # owner[j]: the row (1-based) assigned to column j, 0 = free
    way = [0] * (m + 1)
    cols = range(1, m + 1)
    for i in range(1, n + 1):
        owner[0] = i
        j0 = 0
        minv = [inf] * (m + 1)
        used = [False] * (m + 1)
        while True:  # grow the alternating tree until a free column is reached
            used[j0] = True
            i0 = owner[j0]
            row = rows[i0 - 1]
            ui0 = u[i0]
            delta = inf
            j1 = 0
            for j in cols:
                if not used[j]:
                    cur = row[j - 1] - ui0 - v[j]
                    if cur < minv[j]:
                        minv[j] = cur
                        way[j] = j0
                        if cur < delta:
                            delta = cur
                            j1 = j
                    elif minv[j] < delta:
                        delta = minv[j]
                        j1 = j
            for j in range(m + 1):
                if used[j]:
                    u[owner[j]] += delta
                    v[j] -= delta
                else:
                    minv[j] -= delta
            j0 = j1
            if owner[j0] == 0:
                break
        while j0:  # augment along the path back to the start
            j1 = way[j0]
            owner[j0] = owner[j1]
            j0 = j1
    return [(owner[j] - 1, j - 1) for j in cols if owner[j]]
