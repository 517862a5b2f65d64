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


@numba.njit(cache=True, nogil=True, fastmath=False, inline="always")
def _plain_pass(qi, zt, scale, period, acc):  # pragma: no cover - compiled
    """Query ``qi``'s squared distance to every point into ``acc (P,)``: one pass per column
    over all points (``zt (n, P)``, a point's column contiguous, so the loop over points
    vectorizes); returns the first minimum's index."""
    n, P = zt.shape
    acc[:] = 0.0
    for c in range(n):
        qc = qi[c]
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
    return arg


@numba.njit(cache=True, nogil=True, fastmath=False)
def _nearest_range(q, zt, scale, period, out, lo, hi):  # pragma: no cover - compiled
    """Queries ``lo … hi − 1``: :func:`_plain_pass` each."""
    acc = np.empty(zt.shape[1], dtype=zt.dtype)
    for i in range(lo, hi):
        out[i] = _plain_pass(q[i], zt, scale, period, acc)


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


# ---------------------------------------------------------------------------------------
# The same search for a batch of queries that moves a little between calls (the closed loop:
# one query per episode, one call per control step), pruned by bounds kept from the last call
# (docs/design.md §5, "Nearest-neighbour control"). The metric is a metric, so by the triangle
# inequality a point's distance to this call's query is at least its distance to the last
# call's query less that query's move. A point whose bound exceeds the distance to the last
# answer (or its successor), and so the nearest distance, cannot be the nearest; the others
# get their distance, summed over the columns in order of decreasing spread and given up once
# it exceeds the best so far (the partial sum is still a bound). Rows with no bounds yet, a
# non-finite move or too many candidates take :func:`_nearest_range`'s pass. Coordinates are
# wrapped into ``[−p/2, p/2)`` once, so that a difference wraps with one comparison. The answer
# is the exhaustive search's (ties to the lower index; tested against it).

#: A row takes the plain pass when more than this fraction of the points survive the bounds.
_DENSE_FRACTION = 0.05


@numba.njit(cache=True, nogil=True, fastmath=False, inline="always")
def _partial_distance(qw, zw, j, s2, period, half, order, limit):  # pragma: no cover
    """Squared distance of point ``j`` of ``zw (P, n)`` to ``qw``, both wrapped, columns in
    ``order``; returns early (a lower bound) once it exceeds ``limit``."""
    a = 0.0
    for k in range(order.shape[0]):
        c = order[k]
        w = qw[c] - zw[j, c]
        p = period[c]
        if w > half[c]:
            w -= p
        elif w <= -half[c]:
            w += p
        a += s2[c] * (w * w)
        if a > limit:
            return a
    return a


@numba.njit(cache=True, nogil=True, fastmath=False)
def _tracked_range(q, zt, zw, scale, period, order, zmax, eps, last_q, last_idx, bound, fresh,
                   out, lo, hi):  # pragma: no cover - compiled
    """Rows ``lo … hi − 1`` of :meth:`TrackedNearest.__call__` (module notes above): reads and
    updates each row's ``last_q``, ``last_idx``, ``bound (P,)`` (lower bounds of the points'
    distances, float64) and ``fresh`` (1: no bounds yet)."""
    n, P = zt.shape
    acc = np.empty(P, dtype=zt.dtype)
    s2 = np.empty(n)
    half = np.empty(n)
    inv = np.zeros(n)
    for c in range(n):
        s2[c] = scale[c] * scale[c]
        half[c] = 0.5 * period[c]
        if period[c] > 0.0:
            inv[c] = 1.0 / period[c]
    qw = np.empty(n)
    # margins for rounding: the points' type's sums (relative) and the wraps (absolute)
    rel = 8.0 * (n + 1) * eps + 1e-12
    for i in range(lo, hi):
        qi = q[i]
        qmax = 0.0
        finite = True
        for c in range(n):
            a = abs(qi[c]) * scale[c]
            if not math.isfinite(a):
                finite = False
            elif a > qmax:
                qmax = a
        ab = 64.0 * eps * math.sqrt(n) * (zmax + qmax) + 1e-300
        plain = fresh[i] != 0 or not finite
        B = bound[i]
        if not plain:
            move = 0.0
            for c in range(n):
                p = period[c]
                d = qi[c] - last_q[i, c]
                if p > 0.0:
                    d = d - p * math.floor(d * inv[c] + 0.5)
                    qw[c] = qi[c] - p * math.floor(qi[c] * inv[c] + 0.5)
                else:
                    qw[c] = qi[c]
                move += s2[c] * (d * d)
            move = math.sqrt(move) * (1.0 + rel) + ab
            plain = not math.isfinite(move)
        if not plain:
            j0 = last_idx[i]
            best = _partial_distance(qw, zw, j0, s2, period, half, order, np.inf)
            if j0 + 1 < P:
                best = min(best, _partial_distance(qw, zw, j0 + 1, s2, period, half, order,
                                                   np.inf))
            T = math.sqrt(best) * (1.0 + rel) + ab
            alive = 0
            for j in range(P):  # one vectorized pass: every bound less the move
                v = B[j] - move
                B[j] = v
                alive += v <= T
            if alive > _DENSE_FRACTION * P:
                plain = True
            else:
                best = np.inf
                arg = -1
                T2 = T * T
                for j in range(P):
                    if B[j] <= T:
                        dj = _partial_distance(qw, zw, j, s2, period, half, order, T2)
                        B[j] = math.sqrt(dj) * (1.0 - rel) - ab
                        if dj < best:  # strict: ties keep the lower index
                            best = dj
                            arg = j
                            T = math.sqrt(best) * (1.0 + rel) + ab
                            T2 = T * T
                out[i] = arg
        if plain:  # the plain pass, its sums kept as bounds
            out[i] = _plain_pass(qi, zt, scale, period, acc)
            for j in range(P):
                B[j] = math.sqrt(acc[j]) * (1.0 - rel) - ab
            fresh[i] = 0 if finite else 1
        last_idx[i] = out[i]
        for c in range(n):
            last_q[i, c] = qi[c]


class TrackedNearest:
    """:func:`nearest_wrapped` for a batch of queries followed from call to call (the closed
    loop's): the same indices, pruned by bounds kept from the last call (module notes above).
    The bounds are this object's state, one row per query: a call with another number of
    queries starts them anew, and unrelated queries only cost the pruning its gain. One caller
    at a time: a call while another runs (another thread) takes the plain search."""

    def __init__(self, zt: np.ndarray, scale: np.ndarray, period: np.ndarray):
        import threading

        self.zt, self.scale, self.period = zt, scale, period
        zw = np.array(zt.T, dtype=np.float64)
        for c in np.flatnonzero(period > 0):
            zw[:, c] -= period[c] * np.floor(zw[:, c] / period[c] + 0.5)
        self.zw = np.ascontiguousarray(zw)
        spread = (zw.std(axis=0) if len(zw) else np.zeros(len(period))) * scale
        self.order = np.argsort(-spread, kind="stable").astype(np.int64)
        self.zmax = float(np.max(scale * (np.abs(zt).max(axis=1) + period))) if zt.size else 0.0
        self.eps = float(np.finfo(zt.dtype).eps)
        self._lock = threading.Lock()
        self._rows = -1

    def reset(self) -> None:
        """Forget the bounds: the next call searches every point."""
        self._rows = -1

    def __getstate__(self):  # pickled (a library sent to another process) without its state
        return {k: v for k, v in self.__dict__.items()
                if k in ("zt", "scale", "period", "zw", "order", "zmax", "eps")}

    def __setstate__(self, state):
        import threading

        self.__dict__.update(state)
        self._lock = threading.Lock()
        self._rows = -1

    def __call__(self, q: np.ndarray, threads: int = 1) -> np.ndarray:
        from rhddp._threads import run_parallel

        if not self._lock.acquire(blocking=False):
            return nearest_wrapped(q, self.zt, self.scale, self.period, threads)
        try:
            q = np.ascontiguousarray(q, dtype=self.zt.dtype)
            Q, P = q.shape[0], self.zt.shape[1]
            if Q != self._rows:
                self.last_q = np.zeros((Q, self.zt.shape[0]), dtype=self.zt.dtype)
                self.last_idx = np.zeros(Q, dtype=np.int64)
                self.bound = np.zeros((Q, P))
                self.fresh = np.ones(Q, dtype=np.uint8)
                self._rows = Q
            out = np.empty(Q, dtype=np.int64)
            k = max(1, min(int(threads), Q))
            b = np.linspace(0, Q, k + 1).astype(np.int64)
            run_parallel(_tracked_range, [
                (q, self.zt, self.zw, self.scale, self.period, self.order, self.zmax, self.eps,
                 self.last_q, self.last_idx, self.bound, self.fresh, out, int(b[i]),
                 int(b[i + 1])) for i in range(k)])
            return out
        finally:
            self._lock.release()
