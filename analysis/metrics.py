"""The numbers behind the figures, as small pure functions (numpy in, numbers out).

Every figure script computes what it reports through these, and ``tests/test_analysis_metrics.py``
checks each on synthetic data with a known answer (a known limit cycle, a known divergence
rate, a known power law, ...).

Conventions: a trajectory is an array ``(T, k)`` (time first, then the coordinates), sampled
every ``dt`` seconds; a "step" is an index into it. Rewards are maximized (paper's sign).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

# ---------------------------------------------------------------------- PCA (Fig. 1b)


@dataclass(frozen=True)
class PCA:
    """Principal axes of a point cloud.

    mean: (D,); components: (k, D) unit eigenvectors of the covariance, largest first;
    variance: (k,) their eigenvalues; explained: (k,) fraction of the total variance.
    """

    mean: np.ndarray
    components: np.ndarray
    variance: np.ndarray
    explained: np.ndarray

    def project(self, X: np.ndarray) -> np.ndarray:
        """``X (..., D)`` -> coordinates on the axes ``(..., k)``."""
        return (np.asarray(X) - self.mean) @ self.components.T


def pca(X: np.ndarray, k: int = 3) -> PCA:
    """The ``k`` leading eigenvectors of the covariance of ``X (T, D)`` (rows are samples).

    Eigenvector signs are fixed so that each component's largest-magnitude entry is positive
    (the projection is then reproducible).
    """
    X = np.asarray(X, dtype=float)
    if X.ndim != 2 or len(X) < 2:
        raise ValueError(f"X must be (T >= 2, D), got {X.shape}")
    mean = X.mean(0)
    C = np.cov(X - mean, rowvar=False).reshape(X.shape[1], X.shape[1])
    w, V = np.linalg.eigh(C)
    order = np.argsort(w)[::-1]
    w, V = np.clip(w[order], 0.0, None), V[:, order]
    k = min(k, X.shape[1])
    comps = V[:, :k].T
    flip = np.sign(comps[np.arange(k), np.abs(comps).argmax(1)])
    comps = comps * flip[:, None]
    total = w.sum()
    explained = w[:k] / total if total > 0 else np.full(k, np.nan)
    return PCA(mean=mean, components=comps, variance=w[:k], explained=explained)


# ---------------------------------------------------------------------- limit cycles (Fig. 1b)


def autocorrelation(y: np.ndarray) -> np.ndarray:
    """Normalized autocorrelation of a trajectory ``y (T, k)``, summed over coordinates.

    ``c[τ] = Σ_t (y_t − ȳ)·(y_{t+τ} − ȳ) / (T − τ)``, divided by ``c[0]``: ``(T,)``.
    """
    y = np.asarray(y, dtype=float)
    y = y.reshape(len(y), -1) - y.reshape(len(y), -1).mean(0)
    T = len(y)
    n = 1 << (2 * T - 1).bit_length()
    f = np.fft.rfft(y, n=n, axis=0)
    c = np.fft.irfft((f * f.conj()), n=n, axis=0)[:T].sum(1)
    c = c / (T - np.arange(T))
    return c / c[0] if c[0] > 0 else np.full(T, np.nan)


def period(y: np.ndarray, dt: float = 1.0, *, max_fraction: float = 0.5,
           peak_ratio: float = 0.7) -> tuple[float, float]:
    """The period of an oscillating trajectory ``y (T, k)`` and how periodic it is.

    The local maxima of :func:`autocorrelation` after it has first dropped below zero,
    within lags ``< max_fraction · T``; the first of them that reaches ``peak_ratio`` of the
    highest (so that a harmonic's smaller bump at a fraction of the period is passed over),
    refined by a parabola through the three samples around it. Returns ``(period in units
    of dt, correlation at that lag)``; ``(nan, nan)`` if there is no such peak (no
    oscillation, or too short a record).
    """
    c = autocorrelation(y)
    lim = int(max_fraction * len(c))
    below = np.flatnonzero(c[:lim] < 0)
    if len(below) == 0:
        return math.nan, math.nan
    i = np.arange(max(below[0], 1), lim - 1)
    peaks = i[(c[i] >= c[i - 1]) & (c[i] > c[i + 1])]
    if len(peaks) == 0:
        return math.nan, math.nan
    best = c[peaks].max()
    j = int(peaks[np.flatnonzero(c[peaks] >= peak_ratio * best)[0]])
    a, b, e = c[j - 1], c[j], c[j + 1]
    den = a - 2 * b + e
    shift = 0.5 * (a - e) / den if den != 0 else 0.0
    return (j + shift) * dt, float(b - 0.25 * (a - e) * shift)


def point_to_polyline(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Distance of each point ``(P, k)`` to the polyline through ``line (L, k)``: ``(P,)``."""
    p = np.asarray(points, dtype=float)[:, None, :]
    a, b = np.asarray(line, dtype=float)[:-1], np.asarray(line, dtype=float)[1:]
    ab = b - a
    den = (ab * ab).sum(-1)
    s = np.where(den > 0, ((p - a) * ab).sum(-1) / np.where(den > 0, den, 1.0), 0.0)
    q = a + np.clip(s, 0.0, 1.0)[..., None] * ab
    return np.sqrt(((p - q) ** 2).sum(-1)).min(1)


def orbit_size(y: np.ndarray) -> float:
    """RMS distance of the points of ``y (T, k)`` from their mean (the scale of an orbit)."""
    y = np.asarray(y, dtype=float)
    return float(np.sqrt(((y - y.mean(0)) ** 2).sum(-1).mean()))


def return_distances(y: np.ndarray, period_steps: float, *, start: int = 0) -> np.ndarray:
    """How close successive cycles come: one distance per complete cycle after ``start``.

    For cycle ``j`` starting at ``t_j = start + j·P``, the distance from ``y[t_j]`` to the
    piece of trajectory one period later (the polyline over ``[t_j + P/2, t_j + 3P/2]``).
    Zero on an exact limit cycle (up to interpolation error); a transient converging to the
    cycle gives distances that shrink cycle after cycle.
    """
    y = np.asarray(y, dtype=float)
    P = float(period_steps)
    if not P > 1:
        return np.zeros(0)
    out = []
    j = 0
    while True:
        t = int(round(start + j * P))
        lo, hi = int(math.floor(t + P / 2)), int(math.ceil(t + 1.5 * P))
        if hi >= len(y):
            break
        out.append(point_to_polyline(y[t : t + 1], y[lo : hi + 1])[0])
        j += 1
    return np.asarray(out)


def orbit_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Mean distance from the points of orbit ``a (T, k)`` to the polyline of orbit ``b``."""
    return float(point_to_polyline(a, b).mean())


@dataclass(frozen=True)
class LimitCycle:
    """A measured limit cycle: period (s), periodicity (autocorrelation at one period),
    the orbit's RMS size, and the relative return distances of the successive cycles
    (divided by the size)."""

    period: float
    correlation: float
    size: float
    returns: np.ndarray

    @property
    def final_return(self) -> float:
        return float(self.returns[-1]) if len(self.returns) else math.nan


def limit_cycle(y: np.ndarray, dt: float, *, skip: float = 0.0) -> LimitCycle:
    """Period and return distances of ``y (T, k)`` after skipping ``skip`` seconds."""
    y = np.asarray(y, dtype=float)[int(round(skip / dt)) :]
    if len(y) < 8:
        return LimitCycle(math.nan, math.nan, math.nan, np.zeros(0))
    P, corr = period(y, dt)
    size = orbit_size(y)
    rets = return_distances(y, P / dt) / size if math.isfinite(P) and size > 0 else np.zeros(0)
    return LimitCycle(period=P, correlation=corr, size=size, returns=rets)


# ---------------------------------------------------------------------- divergence


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion ``k / n``."""
    if n <= 0:
        return math.nan, math.nan
    from scipy.stats import norm

    z = float(norm.ppf(0.5 + confidence / 2))
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (0.0 if k == 0 else max(0.0, mid - half)), (1.0 if k == n else min(1.0, mid + half))


def clopper_pearson(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Exact (Clopper–Pearson) interval for a binomial proportion ``k / n``."""
    if n <= 0:
        return math.nan, math.nan
    from scipy.stats import beta

    a = 1 - confidence
    lo = 0.0 if k == 0 else float(beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


def divergence_fractions(episodes: pd.DataFrame, by: Sequence[str],
                         confidence: float = 0.95) -> pd.DataFrame:
    """Diverged fraction per group of an ``episodes`` table, with both intervals.

    Columns: the ``by`` keys, ``n`` episodes, ``k`` diverged, ``fraction``, ``wilson_lo``,
    ``wilson_hi``, ``cp_lo``, ``cp_hi`` (Clopper–Pearson). Rows sorted by ``by``.
    """
    rows = []
    for key, g in episodes.groupby(list(by), dropna=False, sort=True):
        key = key if isinstance(key, tuple) else (key,)
        n, k = len(g), int(g["diverged"].astype(bool).sum())
        wl, wh = wilson_interval(k, n, confidence)
        cl, ch = clopper_pearson(k, n, confidence)
        rows.append({**dict(zip(by, key, strict=True)), "n": n, "k": k, "fraction": k / n,
                     "wilson_lo": wl, "wilson_hi": wh, "cp_lo": cl, "cp_hi": ch})
    return pd.DataFrame(rows)


# ---------------------------------------------------------------------- reward (Fig. 2b)


def target_reward(r: np.ndarray, cx: float = 1.0) -> np.ndarray:
    """``−cx r² / sqrt(r² + 1)`` at distances ``r`` (eq. 8's first term)."""
    r = np.asarray(r, dtype=float)
    return -cx * r * r / np.sqrt(r * r + 1)


def reward_regimes(tolerance: float = 0.05) -> tuple[float, float]:
    """Where ``−r²/sqrt(r²+1)`` is within ``tolerance`` (relative) of its two regimes.

    Returns ``(r_quadratic, r_linear)``: it is within ``tolerance`` of ``−r²`` for
    ``r <= r_quadratic`` and of the line ``−r`` for ``r >= r_linear`` (closed forms of
    ``1/sqrt(r²+1) >= 1 − tol`` and ``r/sqrt(r²+1) >= 1 − tol``).
    """
    a = 1.0 - tolerance
    return math.sqrt(1.0 / (a * a) - 1.0), a / math.sqrt(1.0 - a * a)


# ---------------------------------------------------------------------- time courses


def first_within(distance: np.ndarray, radius: float, dt: float, *, start: int = 0) -> float:
    """Seconds from step ``start`` until ``distance (T,)`` first gets ``<= radius`` (NaN: never)."""
    d = np.asarray(distance, dtype=float)[start:]
    hit = np.flatnonzero(d <= radius)
    return float(hit[0] * dt) if len(hit) else math.nan


@dataclass(frozen=True)
class Phases:
    """Steps of a swim to a target: braking (the last step, before the target is reached, at
    which the speed is within ``peak_fraction`` of its peak), reached (within the radius),
    stopped (reached and slower than the stop speed); -1 when it did not happen."""

    braking: int
    reached: int
    stopped: int


def swim_phases(distance: np.ndarray, speed: np.ndarray, *, radius: float = 0.3,
                stop_speed: float = 0.05, peak_fraction: float = 0.95) -> Phases:
    """The phases of a swim from ``distance (T,)`` to the target and CoM ``speed (T,)``."""
    d, v = np.asarray(distance, dtype=float), np.asarray(speed, dtype=float)
    hit = np.flatnonzero(d <= radius)
    reached = int(hit[0]) if len(hit) else -1
    upto = reached + 1 if reached >= 0 else len(v)
    braking = -1
    if upto > 0 and np.isfinite(v[:upto]).any():
        fast = np.flatnonzero(v[:upto] >= peak_fraction * np.nanmax(v[:upto]))
        braking = int(fast[-1])
    stopped = -1
    if reached >= 0:
        slow = np.flatnonzero((v[reached:] < stop_speed) & (d[reached:] <= radius))
        stopped = int(reached + slow[0]) if len(slow) else -1
    return Phases(braking=braking, reached=reached, stopped=stopped)


# ---------------------------------------------------------------------- solver


def sweep_histogram(sweeps: np.ndarray, *, skip_first: bool = True) -> dict[str, object]:
    """Statistics of DDP sweeps per receding step of ``sweeps (B, T)`` (or ``(T,)``).

    skip_first drops step 0 (the cold solve from scratch). Returns ``counts`` {sweeps:
    count}, ``mean``, ``median``, ``at_most_2`` (fraction of re-solves that took 1 or 2
    sweeps, the paper's claim), ``zero`` (fraction that took none: already converged) and
    ``n``.
    """
    s = np.atleast_2d(np.asarray(sweeps))
    s = (s[:, 1:] if skip_first else s).reshape(-1)
    if s.size == 0:
        return {"counts": {}, "mean": math.nan, "median": math.nan, "at_most_2": math.nan,
                "zero": math.nan, "n": 0}
    vals, counts = np.unique(s, return_counts=True)
    return {"counts": {int(a): int(b) for a, b in zip(vals, counts, strict=True)},
            "mean": float(s.mean()), "median": float(np.median(s)),
            "at_most_2": float((s <= 2).mean()), "zero": float((s == 0).mean()), "n": int(s.size)}


def iterations_to_within(reward: np.ndarray, tolerance: float = 1e-3) -> int:
    """First iteration whose reward is within ``tolerance · (1 + |J*|)`` of the final ``J*``.

    ``reward (I,)`` is the reward after each iteration (non-decreasing for DDP); returns the
    1-based iteration count, 0 if the start already was, -1 for an empty record.
    """
    r = np.asarray(reward, dtype=float)
    if r.size == 0:
        return -1
    final = r[-1]
    ok = np.flatnonzero(np.abs(r - final) <= tolerance * (1 + abs(final)))
    return int(ok[0]) + 1


def power_law(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Least-squares fit ``y = c · x^p`` in log–log: returns ``(p, c)``."""
    lx, ly = np.log(np.asarray(x, dtype=float)), np.log(np.asarray(y, dtype=float))
    p, logc = np.polyfit(lx, ly, 1)
    return float(p), float(np.exp(logc))
