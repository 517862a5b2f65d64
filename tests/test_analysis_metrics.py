"""The analysis metrics on synthetic data with known answers (analysis/metrics.py)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
import torch

from analysis import metrics as M
from rhddp.swimmer.reward import target_reward

DT = 0.05


# ---------------------------------------------------------------------- PCA
def test_pca_of_an_ellipse_is_exact():
    t = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    X = np.stack([3 * np.cos(t), np.sin(t), np.zeros_like(t)], 1)
    p = M.pca(X, 3)
    assert p.explained == pytest.approx([0.9, 0.1, 0.0], abs=1e-12)
    assert p.variance[:2] == pytest.approx([4.5 * 400 / 399, 0.5 * 400 / 399])
    assert abs(p.components[0] @ [1, 0, 0]) == pytest.approx(1.0)
    assert np.abs(p.project(X)[:, 0]).max() == pytest.approx(3.0)


def test_pca_recovers_a_known_rotated_covariance():
    rng = np.random.default_rng(0)
    R, _ = np.linalg.qr(rng.normal(size=(5, 5)))
    var = np.array([9.0, 4.0, 1.0, 0.25, 0.01])
    X = (rng.normal(size=(40_000, 5)) * np.sqrt(var)) @ R.T + 7.0
    p = M.pca(X, 3)
    assert p.explained == pytest.approx(var[:3] / var.sum(), rel=0.03)
    for i in range(3):  # each axis is the known eigenvector, up to sign
        assert abs(p.components[i] @ R[:, i]) == pytest.approx(1.0, abs=2e-3)
    assert p.mean == pytest.approx(np.full(5, 7.0), abs=0.05)
    # deterministic signs: the largest entry of each component is positive
    assert (p.components[np.arange(3), np.abs(p.components).argmax(1)] > 0).all()


# ---------------------------------------------------------------------- limit cycles
def cycle(t: np.ndarray, P: float) -> np.ndarray:
    w = 2 * np.pi / P
    return np.stack([np.cos(w * t), np.sin(w * t), 0.3 * np.cos(2 * w * t)], 1)


def test_period_and_returns_of_an_exact_limit_cycle():
    P = 1.33  # not a multiple of dt: returns are interpolated between samples
    t = np.arange(600) * DT
    lc = M.limit_cycle(cycle(t, P), DT)
    assert lc.period == pytest.approx(P, rel=2e-3)
    assert lc.correlation == pytest.approx(1.0, abs=0.01)
    assert len(lc.returns) >= 20
    # chord interpolation error only: the sagitta r (w dt)^2 / 8 ~ 0.007 (+ the harmonic)
    assert lc.returns.max() < 0.02


def test_returns_of_a_converging_transient_shrink_at_the_known_rate():
    P, tau = 1.6, 2.0
    t = np.arange(800) * DT
    y = cycle(t, P) + 0.8 * np.exp(-t / tau)[:, None] * np.array([0.0, 0.0, 1.0])
    lc = M.limit_cycle(y, DT)
    assert lc.period == pytest.approx(P, rel=0.02)
    r = lc.returns[:8]
    assert (np.diff(r) < 0).all()
    # the out-of-plane offset shrinks by exp(-P/tau) per cycle
    assert np.median(r[1:] / r[:-1]) == pytest.approx(math.exp(-P / tau), rel=0.05)
    assert lc.final_return < 0.01


def test_a_strong_harmonic_does_not_halve_the_period():
    P = 2.0
    t = np.arange(1000) * DT
    w = 2 * np.pi / P
    y = np.stack([np.cos(w * t), 2 * np.cos(2 * w * t)], 1)
    assert M.period(y, DT)[0] == pytest.approx(P, rel=1e-3)


def test_no_oscillation_no_period():
    t = np.arange(300) * DT
    assert math.isnan(M.period(np.stack([t, 2 * t], 1), DT)[0])
    lc = M.limit_cycle(np.stack([t, t], 1), DT)
    assert math.isnan(lc.period) and len(lc.returns) == 0 and math.isnan(lc.final_return)


def test_orbit_distance():
    t = np.linspace(0, 2 * np.pi, 200)
    circle = np.stack([np.cos(t), np.sin(t)], 1)
    shifted = np.stack([np.cos(t + 0.37), np.sin(t + 0.37)], 1)
    assert M.orbit_distance(shifted, circle) < 1e-3
    assert M.orbit_distance(circle, 1.1 * circle) == pytest.approx(0.1, abs=1e-3)
    assert M.orbit_size(circle) == pytest.approx(1.0, abs=1e-3)


def test_point_to_polyline():
    line = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    pts = np.array([[0.5, 0.2], [2.0, 0.5], [-1.0, 0.0], [1.0, 1.0]])
    assert M.point_to_polyline(pts, line) == pytest.approx([0.2, 1.0, 1.0, 0.0])


# ---------------------------------------------------------------------- divergence
def test_intervals_match_known_values():
    assert M.wilson_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert M.clopper_pearson(5, 10) == pytest.approx((0.1871, 0.8129), abs=1e-4)
    assert M.clopper_pearson(0, 10) == pytest.approx((0.0, 1 - 0.025 ** 0.1))
    assert M.clopper_pearson(10, 10) == pytest.approx((0.025 ** 0.1, 1.0))
    assert M.wilson_interval(0, 10)[0] == 0.0
    assert all(math.isnan(v) for v in M.wilson_interval(0, 0) + M.clopper_pearson(0, 0))


@pytest.mark.parametrize("rate", [0.02, 0.1, 0.5])
def test_intervals_cover_a_known_divergence_rate(rate):
    rng = np.random.default_rng(1)
    n, reps = 256, 2000
    ks = rng.binomial(n, rate, size=reps)
    cp = np.mean([lo <= rate <= hi for lo, hi in (M.clopper_pearson(k, n) for k in ks)])
    wi = np.mean([lo <= rate <= hi for lo, hi in (M.wilson_interval(k, n) for k in ks)])
    assert cp >= 0.94  # exact interval: at least the nominal coverage (up to MC error)
    assert wi == pytest.approx(0.95, abs=0.025)


def test_divergence_fractions_of_a_known_table():
    rng = np.random.default_rng(2)
    rows = []
    truth = {(1, "none"): 0.8, (1, "limited"): 0.3, (21, "none"): 0.05, (21, "limited"): 0.0}
    for (size, lim), p in truth.items():
        k = int(round(p * 200))
        div = np.zeros(200, bool)
        div[rng.choice(200, k, replace=False)] = True
        rows.append(pd.DataFrame({"library_size": size, "limit": lim, "diverged": div}))
    df = M.divergence_fractions(pd.concat(rows), ["library_size", "limit"])
    assert len(df) == 4 and (df.n == 200).all()
    for _, r in df.iterrows():
        p = truth[(r.library_size, r.limit)]
        assert r.fraction == pytest.approx(p) and r.k == round(p * 200)
        assert r.cp_lo <= p <= r.cp_hi and r.wilson_lo <= p <= r.wilson_hi
    assert list(df.library_size) == [1, 1, 21, 21]


# ---------------------------------------------------------------------- reward
def test_reward_matches_the_library_and_its_regimes():
    r = np.linspace(0, 10, 101)
    p = torch.tensor(np.stack([r, np.zeros_like(r)], 1))
    assert M.target_reward(r, 2.0) == pytest.approx(target_reward(p, 2.0).numpy())
    tol = 0.05
    rq, rl = M.reward_regimes(tol)
    f = M.target_reward
    assert f(rq) / (-rq**2) == pytest.approx(1 - tol)  # the boundaries are exact
    assert f(rl) / (-rl) == pytest.approx(1 - tol)
    assert f(0.5 * rq) / (-(0.5 * rq) ** 2) > 1 - tol
    assert f(2 * rl) / (-2 * rl) > 1 - tol
    assert rq < 1 < rl


# ---------------------------------------------------------------------- time courses
def test_first_within_and_swim_phases():
    t = np.arange(400) * DT
    speed = np.interp(t, [0, 4, 8, 10, 20], [0, 1.0, 1.0, 0.0, 0.0])
    dist = 7.1 - np.concatenate([[0], np.cumsum(speed[:-1]) * DT])
    assert M.first_within(dist, 0.3, DT) == pytest.approx(t[np.argmax(dist <= 0.3)])
    assert math.isnan(M.first_within(dist, -1.0, DT))
    assert M.first_within(dist, 10.0, DT, start=100) == 0.0
    ph = M.swim_phases(dist, speed, radius=0.3, stop_speed=0.05)
    # braking starts where the speed falls below 95% of its peak: t = 8.1 s
    assert ph.braking == 162 and ph.reached == int(np.argmax(dist <= 0.3))
    assert ph.stopped > ph.reached and speed[ph.stopped] < 0.05
    never = M.swim_phases(dist + 10, speed)
    assert never.reached == -1 and never.stopped == -1


# ---------------------------------------------------------------------- solver
def test_sweep_histogram():
    s = np.array([[30, 1, 1, 2, 3, 0], [25, 2, 2, 1, 1, 1]])
    h = M.sweep_histogram(s)
    assert h["counts"] == {0: 1, 1: 5, 2: 3, 3: 1} and h["n"] == 10
    assert h["at_most_2"] == pytest.approx(0.9) and h["zero"] == pytest.approx(0.1)
    assert h["mean"] == pytest.approx(1.4) and h["median"] == 1.0
    assert M.sweep_histogram(s, skip_first=False)["n"] == 12
    assert M.sweep_histogram(np.zeros((2, 1)))["n"] == 0


def test_iterations_to_within():
    J = -1.0 - np.exp(-np.arange(1, 41) / 3.0)  # final ~ -1
    k = M.iterations_to_within(J, 1e-3)
    final = J[-1]
    assert abs(J[k - 1] - final) <= 1e-3 * (1 + abs(final)) < abs(J[k - 2] - final)
    assert M.iterations_to_within(np.array([]), 1e-3) == -1


def test_power_law():
    x = np.array([10, 14, 18, 24])
    p, c = M.power_law(x, 3.0 * x**2.5)
    assert (p, c) == pytest.approx((2.5, 3.0))
