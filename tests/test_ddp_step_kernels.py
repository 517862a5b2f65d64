"""The solver's compiled loops over a plain problem's step (rhddp.ddp.scalar_program,
rhddp.ddp.step_kernels; STYLE §11-12): the recorded scalar code against the torch function it
records (values and forward-mode Jacobians against torch.func.jacfwd), the four loops against
the solver's eager torch loops, and the cases where the solver keeps its torch code."""

from __future__ import annotations

import math

import pytest
import torch

from rhddp.cartpole import CartPoleSwingUp, hanging
from rhddp.ddp.forward import line_search, rollout
from rhddp.ddp.problem import LinearQuadraticProblem
from rhddp.ddp.scalar_program import UnsupportedStepError, scalar_program
from rhddp.ddp.step_kernels import StepKernels, disabled, step_kernels

D = torch.float64


def _many_ops(x, u):
    """Most of what the recorder understands, row-wise: (..., 3), (..., 2) -> (..., 3)."""
    a, b, c = x[..., 0], x[..., 1], x[..., 2]
    M = torch.tensor([[1.0, -2.0, 0.5], [0.25, 3.0, -1.0]], dtype=x.dtype)
    lin = x @ M.T  # (..., 2)
    s = (torch.sin(a) * torch.exp(-b**2) + torch.tanh(c) / (1.5 + torch.cos(b))
         + torch.sqrt(1.0 + a * a) - torch.atan2(b, 1.0 + c * c))
    t = torch.where(a > 0.1, torch.clamp(b, -0.5, 0.5), u[..., 0] ** 3) + lin.sum(-1)
    v = torch.cat([u * 2.0 - 1.0, torch.sigmoid(lin[..., :1])], -1).pow(2).sum(-1)
    return torch.stack([s, t, v + torch.abs(c) * torch.log(2.0 + a.square())], -1)


def _program_fn(p, n: int, m: int, derivatives: bool):
    args = ", ".join([f"x{i}" for i in range(n)] + [f"u{j}" for j in range(m)])
    ret = f"({', '.join(p.F)},)"
    if derivatives:
        ret += ", (" + ", ".join("(" + ", ".join(r) + ",)" for r in p.dF) + ",)"
    src = f"def f({args}):\n" + "".join(f"    {line}\n" for line in p.lines) + f"    return {ret}\n"
    scope = {"math": math, "np": __import__("numpy")}
    exec(src, scope)  # noqa: S102 - the code under test
    return scope["f"]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_scalar_program_values_and_jacobians(seed):
    g = torch.Generator().manual_seed(seed)
    x, u = torch.randn(3, generator=g, dtype=D), torch.randn(2, generator=g, dtype=D)
    p = scalar_program(_many_ops, 3, 2, x, u, derivatives=True)
    F, dF = _program_fn(p, 3, 2, True)(*x.tolist(), *u.tolist())
    ref = _many_ops(x[None], u[None])[0]
    J = torch.func.jacfwd(lambda z: _many_ops(z[None, :3], z[None, 3:])[0])(torch.cat([x, u]))
    err_F = float((torch.tensor(F, dtype=D) - ref).abs().max())
    err_J = float((torch.tensor(dF, dtype=D) - J).abs().max())
    print(f"value residual {err_F:.1e}, Jacobian residual {err_J:.1e}")
    assert err_F < 1e-14 * (1 + float(ref.abs().max()))
    assert err_J < 1e-13 * (1 + float(J.abs().max()))


def test_scalar_program_rejects_what_it_cannot_express():
    x, u = torch.zeros(2, dtype=D), torch.zeros(1, dtype=D)
    with pytest.raises(UnsupportedStepError):  # a linear solve
        scalar_program(lambda x, u: torch.linalg.solve(
            torch.eye(2, dtype=D) + x[..., None] * x[..., None, :], x[..., None])[..., 0], 2, 1,
            x, u)
    with pytest.raises(UnsupportedStepError):  # a per-problem parameter broadcast on the row
        scalar_program(lambda x, u: x + torch.zeros(5, 2, dtype=D), 2, 1, x, u)


def _loops(problem, x0, U):
    g = torch.Generator().manual_seed(1)
    B, N, m = U.shape
    n = x0.shape[-1]
    X, _, _ = rollout(problem, x0, U)
    k = 0.1 * torch.randn(B, N, m, generator=g, dtype=D)
    K = 0.1 * torch.randn(B, N, m, n, generator=g, dtype=D)
    alphas = torch.logspace(0, -3, 5, dtype=D)
    return X, k, K, alphas


def test_loops_match_the_eager_solver_loops():
    problem = CartPoleSwingUp()
    g = torch.Generator().manual_seed(0)
    x0 = hanging(3) + 0.1 * torch.randn(3, 4, generator=g, dtype=D)
    U = torch.randn(3, 20, 1, generator=g, dtype=D)
    kernels = step_kernels(problem, x0, U)
    assert isinstance(kernels, StepKernels) and kernels.rewards and kernels.final_derivatives
    X, k, K, alphas = _loops(problem, x0, U)
    for fast, ref in zip(rollout(problem, x0, U, kernels), rollout(problem, x0, U), strict=True):
        torch.testing.assert_close(fast, ref, rtol=1e-12, atol=1e-12)
    for fast, ref in zip(line_search(problem, X, U, k, K, alphas, kernels),
                         line_search(problem, X, U, k, K, alphas), strict=True):
        torch.testing.assert_close(fast, ref, rtol=1e-12, atol=1e-12)
    Xk = X[:, :-1]
    torch.testing.assert_close(kernels.step(Xk, U), problem.step(Xk, U), rtol=1e-14, atol=1e-14)
    torch.testing.assert_close(kernels.reward(Xk, U), problem.reward(Xk, U), rtol=1e-14,
                               atol=1e-14)
    F, F_x, F_u = kernels.jacobians(Xk[0], U[0])
    J = torch.func.vmap(torch.func.jacfwd(
        lambda z: problem.step(z[None, :4], z[None, 4:])[0]))(torch.cat([Xk[0], U[0]], -1))
    torch.testing.assert_close(torch.cat([F_x, F_u], -1), J, rtol=1e-12, atol=1e-12)
    r, r_x, r_xx = kernels.final_reward_derivatives(X[:, -1])
    H = torch.func.vmap(torch.func.hessian(lambda x: problem.final_reward(x[None])[0]))(X[:, -1])
    torch.testing.assert_close(r_xx, H, rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(r, problem.final_reward(X[:, -1]), rtol=1e-14, atol=1e-14)


def test_where_the_solver_keeps_its_torch_loops():
    problem = CartPoleSwingUp()
    x0, U = hanging(2), torch.zeros(2, 10, 1, dtype=D)
    with disabled():
        assert step_kernels(problem, x0, U) is None
    assert step_kernels(problem, x0.float(), U.float()) is None  # float64 only
    assert step_kernels(problem, x0, U[:, :0]) is None
    n, m = 2, 1
    lq = LinearQuadraticProblem(torch.eye(n, dtype=D), torch.ones(n, m, dtype=D),
                                torch.eye(n, dtype=D), torch.eye(m, dtype=D))
    assert step_kernels(lq, torch.zeros(2, n, dtype=D), torch.zeros(2, 5, m, dtype=D)) is None

    class Hooked(CartPoleSwingUp):  # a problem with its own compiled rollouts
        def open_loop_rollout(self, x0, U):
            return None

    assert step_kernels(Hooked(), x0, U) is None

    class PerProblemStep(CartPoleSwingUp):  # a (B, n) parameter in the step: not one row's
        drift = torch.tensor([[0.0, 0.0, 0.1, 0.0], [0.0, 0.0, -0.1, 0.0]], dtype=D)

        def step(self, x, u):
            return super().step(x, u) + self.drift.view(-1, *([1] * (x.dim() - 2)), 4)

    assert step_kernels(PerProblemStep(), x0, U) is None


def test_changed_constants_are_recorded_again():
    problem = CartPoleSwingUp(dt=0.05)
    x0, U = hanging(2) + 0.1, torch.ones(2, 10, 1, dtype=D)
    first = step_kernels(problem, x0, U)
    assert first is not None
    problem.dt = 0.02  # the recorded step baked dt = 0.05
    problem._step = CartPoleSwingUp(dt=0.02)._step
    assert step_kernels(problem, x0, U) is None  # disagrees: not used, recorded next time
    second = step_kernels(problem, x0, U)
    assert second is not None and second is not first
    torch.testing.assert_close(second.step(x0, U[:, 0]), problem.step(x0, U[:, 0]),
                               rtol=1e-14, atol=1e-14)
