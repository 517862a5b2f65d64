"""Linear dynamics + quadratic reward: DDP must reproduce the finite-horizon Riccati
recursion after ONE iteration, with either Q-model; the collocation fit of an exactly
quadratic function is exact."""

from __future__ import annotations

import pytest
import torch

from rhddp.ddp import DDPSettings, DDPStatus, solve
from rhddp.ddp.backward import backward_sweep
from rhddp.ddp.problem import LinearQuadraticProblem
from rhddp.ddp.qmodel import (
    CollocationCloud,
    CollocationModel,
    DerivativeModel,
    cloud_pattern,
    final_value,
    n_unknowns,
)

DT = torch.float64
TOL = 1e-9


def random_lq(n: int, m: int, seed: int) -> LinearQuadraticProblem:
    g = torch.Generator().manual_seed(seed)

    def rnd(*shape: int) -> torch.Tensor:
        return torch.randn(*shape, generator=g, dtype=DT)

    def spd(k: int) -> torch.Tensor:
        M = rnd(k, k)
        return M @ M.T / k + 0.5 * torch.eye(k, dtype=DT)

    A = 0.95 * torch.eye(n, dtype=DT) + 0.1 * rnd(n, n)
    return LinearQuadraticProblem(
        A, rnd(n, m), spd(n), spd(m),
        c=rnd(n), q=rnd(n), S=0.1 * rnd(m, n), s=rnd(m), Qf=spd(n), qf=rnd(n),
    )  # fmt: skip


def riccati(p: LinearQuadraticProblem, N: int):
    """Finite-horizon LQR with affine terms, written out plainly (cost = -reward).

    Cost-to-go V_k(x) = 1/2 x^T P_k x + s_k^T x + const; optimal policy u_k = K_k x + k_k.
    Returns K (N, m, n), k (N, m), P (N+1, n, n), s (N+1, n).
    """
    A, B, c = p.A, p.B, p.c
    P, s = p.Qf, p.qf
    Ps, ss, Ks, ks = [P], [s], [], []
    for _ in range(N):
        Hxx = p.Q + A.T @ P @ A
        Huu = p.R + B.T @ P @ B
        Hux = p.S + B.T @ P @ A
        hx = p.q + A.T @ (P @ c + s)
        hu = p.s + B.T @ (P @ c + s)
        K = -torch.linalg.solve(Huu, Hux)
        k = -torch.linalg.solve(Huu, hu)
        P = Hxx + Hux.T @ K
        P = 0.5 * (P + P.T)
        s = hx + Hux.T @ k
        Ps.insert(0, P)
        ss.insert(0, s)
        Ks.insert(0, K)
        ks.insert(0, k)
    return torch.stack(Ks), torch.stack(ks), torch.stack(Ps), torch.stack(ss)


def optimal_trajectory(p: LinearQuadraticProblem, x0: torch.Tensor, K, k):
    """Roll the Riccati policy out from x0: states (N+1, n), controls (N, m)."""
    xs, us = [x0], []
    for t in range(K.shape[0]):
        us.append(K[t] @ xs[-1] + k[t])
        xs.append(p.A @ xs[-1] + p.B @ us[-1] + p.c)
    return torch.stack(xs), torch.stack(us)


SETTINGS = {
    "derivatives": DDPSettings(q_model="derivatives", max_iterations=1),
    "full DDP": DDPSettings(q_model="derivatives", second_order=True, max_iterations=1),
    "collocation": DDPSettings(q_model="collocation", max_iterations=1, collocation_scale=1.0),
    "collocation small cloud": DDPSettings(
        q_model="collocation", max_iterations=1, collocation_scale=1e-2
    ),
    "collocation symmetric": DDPSettings(
        q_model="collocation",
        max_iterations=1,
        collocation_pattern="symmetric",
        collocation_scale=(0.5, 1.0, 2.0, 1.0, 0.3, 1.5),
    ),  # fmt: skip
}


@pytest.mark.parametrize("name", list(SETTINGS))
def test_one_iteration_is_riccati(name: str) -> None:
    n, m, N, B = 4, 2, 12, 3
    p = random_lq(n, m, seed=1)
    g = torch.Generator().manual_seed(2)
    x0 = torch.randn(B, n, generator=g, dtype=DT)
    U0 = torch.randn(B, N, m, generator=g, dtype=DT)
    res = solve(p, x0, U0, SETTINGS[name])
    # A cloud of radius h fits the quadratic from values that differ by ~h²: its rounding
    # error grows as 1/h² (measured on Vx, entries up to 29: 1.9e-11 at h = 1, 1.3e-7 at
    # h = 1e-2). The small cloud's bound follows that model: TOL / h² / 20 = 5e-7, 4x the
    # worst measured error. (A flat 1e-7 held on one CPU and failed by 1.3x on another.)
    h = SETTINGS[name].collocation_scale
    tol = TOL if "small" not in name else TOL / h**2 / 20
    K_opt, k_opt, P, s = riccati(p, N)
    for b in range(B):
        x_opt, u_opt = optimal_trajectory(p, x0[b], K_opt, k_opt)
        torch.testing.assert_close(res.U[b], u_opt, atol=tol, rtol=0)
        torch.testing.assert_close(res.X[b], x_opt, atol=tol, rtol=0)
        torch.testing.assert_close(res.K[b], K_opt, atol=tol, rtol=0)
        # the value model is the (negated) Riccati cost-to-go along the optimum
        torch.testing.assert_close(res.Vxx[b], -P, atol=tol, rtol=0)
        Vx = -(P @ x_opt[..., None])[..., 0] - s
        torch.testing.assert_close(res.Vx[b], Vx, atol=tol, rtol=0)
        torch.testing.assert_close(res.k[b], torch.zeros_like(res.k[b]), atol=tol, rtol=0)
    # one step, then the check at the new nominal finds nothing left to gain
    assert res.status == [DDPStatus.CONVERGED] * B
    assert res.iterations.tolist() == [1] * B
    assert res.history.alpha[0].tolist() == [1.0] * B
    torch.testing.assert_close(res.history.actual[0], res.history.expected[0], rtol=1e-9, atol=0)
    torch.testing.assert_close(res.V0[:, 0], res.total_reward, rtol=1e-12, atol=TOL)


@pytest.mark.parametrize("q_model", ["derivatives", "collocation"])
def test_first_sweep_is_riccati_about_the_nominal(q_model: str) -> None:
    """The open-loop term at a non-optimal nominal is the Riccati control minus U0."""
    n, m, N, B = 3, 2, 8, 2
    p = random_lq(n, m, seed=3)
    g = torch.Generator().manual_seed(4)
    x0 = torch.randn(B, n, generator=g, dtype=DT)
    U0 = torch.randn(B, N, m, generator=g, dtype=DT)
    X = [x0]
    for t in range(N):
        X.append(p.step(X[-1], U0[:, t]))
    X = torch.stack(X, 1)
    if q_model == "derivatives":
        model = DerivativeModel(p, X, U0)
    else:
        model = CollocationModel(p, X, U0, CollocationCloud(n, m, scale=1.0, dtype=DT))
    sweep = backward_sweep(model, final_value(p, X[:, -1]), torch.zeros(B, dtype=DT), n)
    assert sweep.ok.all()
    K_opt, k_opt, _, _ = riccati(p, N)
    # the optimal policy is affine, u*_t(x) = K_t x + k_t: at the nominal state the
    # open-loop term is u*_t(X_t) - U0_t
    k_expected = (K_opt @ X[:, :-1, :, None])[..., 0] + k_opt - U0
    torch.testing.assert_close(sweep.k, k_expected, atol=TOL, rtol=0)
    torch.testing.assert_close(sweep.K, K_opt.expand(B, -1, -1, -1), atol=TOL, rtol=0)


@pytest.mark.parametrize("pattern", ["minimal", "symmetric", "random"])
@pytest.mark.parametrize("scale", [1.0, 1e-3])
def test_collocation_fit_of_a_quadratic_is_exact(pattern: str, scale: float) -> None:
    nz = 7
    g = torch.Generator().manual_seed(5)
    c = torch.randn((), generator=g, dtype=DT)
    grad = torch.randn(nz, generator=g, dtype=DT)
    M = torch.randn(nz, nz, generator=g, dtype=DT)
    H = M + M.T
    if pattern == "random":
        zeta = torch.randn(2 * n_unknowns(nz), nz, generator=g, dtype=DT)
    else:
        zeta = cloud_pattern(pattern, nz, DT)
    s = scale * torch.linspace(0.5, 2.0, nz, dtype=DT)
    cloud = CollocationCloud(4, 3, scale=s, pattern=zeta, dtype=DT)
    dz = cloud.offsets
    q = c + dz @ grad + 0.5 * ((dz @ H) * dz).sum(-1)
    Qt = cloud.fit(q[None]).view(1 + nz, 1 + nz)
    # the sparse (gather) application equals the dense pseudo-inverse
    torch.testing.assert_close(Qt.flatten(), q @ cloud.P, atol=1e-12 / scale**2, rtol=1e-12)
    expected = torch.zeros(1 + nz, 1 + nz, dtype=DT)
    expected[0, 0] = 2 * c
    expected[0, 1:] = expected[1:, 0] = grad
    expected[1:, 1:] = H
    tol = 1e-11 if scale == 1.0 else 1e-6  # 1e-3 cloud: Hessian digits lost ~ eps / s^2
    torch.testing.assert_close(Qt, expected, atol=tol, rtol=0)


def test_minimal_cloud_is_square_and_sparse() -> None:
    nz = 9
    cloud = CollocationCloud(5, 4, dtype=DT)
    assert cloud.offsets.shape == (n_unknowns(nz), nz)
    # each coefficient of Q_z, Q_zz uses at most 4 samples (central / 4-point differences)
    nnz_per_entry = (cloud.P != 0).sum(0).view(1 + nz, 1 + nz)[1:, :]
    assert int(nnz_per_entry.max()) <= 4
    assert cloud.gather is not None


def test_cloud_too_small_is_rejected() -> None:
    with pytest.raises(ValueError, match="does not determine"):
        CollocationCloud(2, 1, pattern=torch.randn(5, 3, dtype=DT), dtype=DT)
