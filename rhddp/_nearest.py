"""The library's exact nearest-neighbour search as one compiled loop (docs/design.md §5,
"Nearest-neighbour control"): for each query the stored point of least
``Σ_c (s_c · w_c)²``, ``w_c`` the query's difference to the point, wrapped to
``(−p_c/2, p_c/2]`` where the period ``p_c > 0``, plain where ``p_c = 0``.

The torch form (:meth:`rhddp.library.TrajectoryLibrary._nearest_brute` for ``k > 1``) builds
the ``(Q, P)`` wrapped difference of every periodic column in ten passes over memory per
column; this loop keeps one query's ``(P,)`` sums in cache and adds each column in one pass
over the points that the compiler vectorizes. Ties keep the lower index, as ``argmin`` does.
Chunks of queries run on the package's threads (:func:`rhddp._threads.run_parallel`;
``nogil``).
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True, nogil=True, fastmath=False)
def _nearest_range(q, zt, scale, period, out, lo, hi):  # pragma: no cover - compiled
    """Queries ``lo … hi − 1``: one pass per column over all points (``zt (n, P)``, a point's
    column contiguous, so the loop over points vectorizes), then the first minimum."""
    n, P = zt.shape
    acc = np.empty(P, dtype=zt.dtype)
    for i in range(lo, hi):
        acc[:] = 0.0
        for c in range(n):
            qc = q[i, c]
            s2 = scale[c] * scale[c]
            p = period[c]
            row = zt[c]
            if p > 0.0:
                half = 0.5 * p
                inv = 1.0 / p
                for j in range(P):
                    # rhddp.library.wrapped_difference's form, with 1/p for the division: the
                    # same squared difference to rounding (either side of ±p/2 squares alike)
                    r = half - (qc - row[j])
                    r = r - p * math.floor(r * inv)
                    w = half - r
                    w = w + p if w <= -half else w
                    acc[j] += s2 * (w * w)
            else:
                for j in range(P):
                    d = qc - row[j]
                    acc[j] += s2 * (d * d)
        best = acc[0]
        arg = 0
        for j in range(1, P):
            if acc[j] < best:  # strict: ties keep the lower index, as argmin does
                best = acc[j]
                arg = j
        out[i] = arg


def nearest_wrapped(q: np.ndarray, zt: np.ndarray, scale: np.ndarray, period: np.ndarray,
                    threads: int = 1) -> np.ndarray:
    """Indices ``(Q,)`` of the nearest of the points ``zt.T`` (``zt (n, P)``: the library's
    points by column, :meth:`rhddp.library.TrajectoryLibrary` keeps it) to each query
    ``q (Q, n)`` under the scaled wrapped metric (module docstring); ``threads`` chunks of
    queries."""
    from rhddp._threads import run_parallel

    q = np.ascontiguousarray(q, dtype=zt.dtype)
    out = np.empty(q.shape[0], dtype=np.int64)
    Q = q.shape[0]
    k = max(1, min(int(threads), Q))
    b = np.linspace(0, Q, k + 1).astype(np.int64)
    run_parallel(_nearest_range, [(q, zt, scale, period, out, int(b[i]), int(b[i + 1]))
                                  for i in range(k)])
    return out
