"""The compiled second-order terms of full DDP (issue 30, item 1): the swimmer kernel's reverse
pass (:mod:`rhddp.swimmer.kernel_adjoint`) against torch autograd, ``λᵀ F_zz`` against
``torch.func`` Hessians and against the derivative model's torch ``F_zz`` (the model without
the hook), and DDP with either reaching the same optimum in the same iterations.

Ground truths: reverse-mode autograd and ``torch.func.hessian`` of the torch step (the same
equations, tested against the kernel elsewhere), and the torch forward-over-forward ``F_zz`` of
``DerivativeModel(second_order=True)`` without :class:`~rhddp.ddp.problem.SecondOrderTerms`.
The solver's model never sees the controller's limits (docs/design.md §5, "Limits"), so there
is no limits path to test here.
"""

from __future__ import annotations

import math

import pytest
import torch

from rhddp.ddp import DDPSettings, DDPStatus, solve
from rhddp.ddp.backward import backward_sweep
from rhddp.ddp.forward import rollout
from rhddp.ddp.problem import SecondOrderTerms, capability
from rhddp.ddp.qmodel import DerivativeModel, final_value
from rhddp.swimmer import Swimmer
from rhddp.swimmer import kernel_adjoint as ka
from rhddp.swimmer.task import SwimmerTask

DT = torch.float64
COORDS = ("absolute", "internal")
#: (links, substeps): the paper's one RK4 step, and composed substeps.
CASES = [(3, 1), (3, 3), (5, 2), pytest.param(5, 1, marks=pytest.mark.slow),
         pytest.param(10, 1, marks=pytest.mark.slow), pytest.param(10, 2, marks=pytest.mark.slow)]


def _task(d: int, coordinates: str, substeps: int = 1, backend: str = "auto") -> SwimmerTask:
    sw = Swimmer(d, substeps=substeps, backend=backend)
    target = torch.tensor([3.0, -2.0], dtype=DT)
    return SwimmerTask(sw, target, coordinates=coordinates)


def _points(task: SwimmerTask, B: int, seed: int):
    """Random states (moving, bent swimmers), torques and costates: (B, n), (B, m), (B, n)."""
    g = torch.Generator().manual_seed(seed)
    n, m = task.state_dim, task.action_dim
    x = 0.5 * torch.randn(B, n, generator=g, dtype=DT)
    return x, torch.randn(B, m, generator=g, dtype=DT), torch.randn(B, n, generator=g, dtype=DT)


def _torch_step(task: SwimmerTask):
    sw = task.swimmer
    return sw._step_internal_torch if task.coordinates == "internal" else sw._step


class _WithoutSecondOrder:
    """The task without :class:`SecondOrderTerms`: the derivative model's torch ``F_zz``."""

    def __init__(self, task: SwimmerTask):
        self.task = task
        self.state_dim, self.action_dim = task.state_dim, task.action_dim

    def step(self, x, u):
        return self.task.step(x, u)

    def reward(self, x, u):
        return self.task.reward(x, u)

    def final_reward(self, x):
        return self.task.final_reward(x)

    def step_jacobians(self, x, u):
        return self.task.step_jacobians(x, u)

    def reward_derivatives(self, x, u):
        return self.task.reward_derivatives(x, u)

    def final_reward_derivatives(self, x):
        return self.task.final_reward_derivatives(x)


@pytest.mark.slow  # the per-sample reference kernels: compiled for this test alone
@pytest.mark.parametrize("coordinates", COORDS)
@pytest.mark.parametrize(("d", "substeps"), CASES)
def test_reverse_pass_matches_autograd(d: int, substeps: int, coordinates: str) -> None:
    task = _task(d, coordinates, substeps)
    x, u, lam = _points(task, 6, seed=d)
    zb, ub = ka.step_vjp(task.swimmer.kernel, x.numpy(), u.numpy(), lam.numpy(),
                         internal=coordinates == "internal")
    xr, ur = x.clone().requires_grad_(), u.clone().requires_grad_()
    gx, gu = torch.autograd.grad((_torch_step(task)(xr, ur) * lam).sum(), (xr, ur))
    scale = max(float(gx.abs().max()), float(gu.abs().max()))
    torch.testing.assert_close(torch.from_numpy(zb), gx, atol=1e-12 * scale, rtol=0)
    torch.testing.assert_close(torch.from_numpy(ub), gu, atol=1e-12 * scale, rtol=0)


@pytest.mark.parametrize("coordinates", COORDS)
@pytest.mark.parametrize(("d", "substeps"), CASES)
def test_second_order_terms_match_torch_func(d: int, substeps: int, coordinates: str) -> None:
    """F, F_z and λᵀ F_zz of the hook against the torch step's value, Jacobian
    (``jacfwd``) and the Hessian of ``λᵀ F`` (``torch.func.hessian``), per sample."""
    task = _task(d, coordinates, substeps)
    x, u, lam = _points(task, 2, seed=10 + d)
    F, F_x, F_u, H = task.step_second_order(x, u, lam)
    step = _torch_step(task)
    n = task.state_dim
    torch.testing.assert_close(F, step(x, u), atol=1e-12, rtol=0)

    def one(v):
        return step(v[None, :n], v[None, n:])[0]

    z = torch.cat((x, u), -1)
    J = torch.func.vmap(torch.func.jacfwd(one))(z)
    Ht = torch.func.vmap(torch.func.hessian(lambda v, lb: (one(v) * lb).sum()))(z, lam)
    torch.testing.assert_close(torch.cat((F_x, F_u), -1), J, atol=1e-11, rtol=0)
    assert float((H - Ht).abs().max()) <= 1e-11 * float(Ht.abs().max())
    torch.testing.assert_close(H, H.transpose(-1, -2), atol=0, rtol=0)


@pytest.mark.slow  # the per-sample reference kernels: compiled for this test alone
@pytest.mark.parametrize("coordinates", COORDS)
@pytest.mark.parametrize(("d", "substeps"), CASES)
def test_blocked_kernel_matches_the_per_sample_reference(d: int, substeps: int,
                                                         coordinates: str) -> None:
    """The SIMD-blocked pass (which takes the first two directions from the affine target or
    position entries) gives the per-sample reference's F, F_z and λᵀ F_zz to rounding, over
    several blocks (150 samples) and a partial one."""
    task = _task(d, coordinates, substeps)
    for B in (1, 150):
        x, u, lam = (t.numpy() for t in _points(task, B, seed=B + d))
        kw = {"internal": coordinates == "internal"}
        fast = ka.step_second_order(task.swimmer.kernel, x, u, lam, **kw)
        ref = ka.step_second_order(task.swimmer.kernel, x, u, lam, blocked=False, **kw)
        for a, r in zip(fast, ref, strict=True):
            assert float(abs(a - r).max()) <= 1e-14 * float(abs(r).max())


@pytest.mark.parametrize("coordinates", COORDS)
def test_torch_fallback_matches_the_kernel(coordinates: str) -> None:
    """A swimmer without a kernel (backend="torch") gets the same terms from torch.func."""
    compiled, eager = _task(4, coordinates, 2), _task(4, coordinates, 2, backend="torch")
    x, u, lam = _points(compiled, 4, seed=3)
    for a, b in zip(compiled.step_second_order(x, u, lam), eager.step_second_order(x, u, lam),
                    strict=True):
        torch.testing.assert_close(a, b, atol=1e-11 * float(b.abs().max()), rtol=0)


def _nominal(task: SwimmerTask, N: int, seed: int):
    sw = task.swimmer
    x0 = sw.straight_state(batch_shape=(2,))
    x0[1, sw.ANGVEL] = 0.3
    z0 = task.initial_state(x0)
    g = torch.Generator().manual_seed(seed)
    U = 0.5 * torch.randn(2, N, task.action_dim, generator=g, dtype=DT)
    X, _, _ = rollout(task, z0, U)
    return X, U


@pytest.mark.parametrize("coordinates", COORDS)
@pytest.mark.parametrize(("d", "substeps"), CASES)
def test_model_matches_the_torch_second_order_model(d: int, substeps: int,
                                                    coordinates: str) -> None:
    """The derivative model with the hook gives the Q-matrices of the existing
    ``second_order=True`` model (torch ``F_zz``) to ~1e-9, along a whole sweep."""
    task = _task(d, coordinates, substeps)
    assert capability(task, SecondOrderTerms) is task
    N = 4
    X, U = _nominal(task, N, seed=d)
    fast = DerivativeModel(task, X, U, second_order=True)
    ref = DerivativeModel(_WithoutSecondOrder(task), X, U, second_order=True)
    assert fast.F_zz is None and ref.F_zz is not None
    n = task.state_dim
    Vt = backward_sweep(ref, final_value(task, X[:, -1]), torch.ones(2, dtype=DT), n).Vt
    for k in range(N):
        A, B = fast.q_tilde(k, Vt[:, k + 1]), ref.q_tilde(k, Vt[:, k + 1])
        assert float((A - B).abs().max()) <= 1e-9 * float(B.abs().max())
    torch.testing.assert_close(fast.finite_t, ref.finite_t)


@pytest.mark.parametrize("coordinates", COORDS)
@pytest.mark.parametrize(("d", "substeps"), CASES)
def test_compiled_sweep_matches_the_torch_sweep(d: int, substeps: int, coordinates: str) -> None:
    """The whole second-order sweep in one compiled loop (SecondOrderSweep) against the torch
    loop over the same model's q_tilde: gains, value models, expected improvements, status."""
    task = _task(d, coordinates, substeps)
    X, U = _nominal(task, 6, seed=d + 1)
    model = DerivativeModel(task, X, U, second_order=True)
    n = task.state_dim
    Vt_N = final_value(task, X[:, -1])
    solved = 0
    for mu in (torch.tensor([0.0, 0.0], dtype=DT), torch.tensor([1.0, 1e4], dtype=DT)):
        fused = backward_sweep(model, Vt_N, mu, n)
        loop = backward_sweep(model, Vt_N, mu, n, fused=False)
        torch.testing.assert_close(fused.ok, loop.ok)
        ok = loop.ok
        solved += int(ok.sum())
        for name in ("k", "K", "Vt", "dV1", "dV2") if bool(ok.any()) else ():
            a, b = getattr(fused, name)[ok], getattr(loop, name)[ok]
            assert float((a - b).abs().max()) <= 1e-10 * (1.0 + float(b.abs().max())), name
    assert solved > 0


def test_model_batch_operations_keep_the_nominal() -> None:
    """take / shifted / assign carry the nominal the hook is evaluated at."""
    task = _task(3, "internal")
    X, U = _nominal(task, 5, seed=0)
    model = DerivativeModel(task, X, U, second_order=True)
    Vt = torch.eye(1 + task.state_dim, dtype=DT).expand(2, -1, -1).clone()
    one = model.take(torch.tensor([1]))
    torch.testing.assert_close(one.q_tilde(2, Vt[1:]), model.q_tilde(2, Vt)[1:])
    tail = DerivativeModel(task, X[:, 4:], U[:, 4:], second_order=True)
    shifted = model.shifted(tail)
    torch.testing.assert_close(shifted.q_tilde(0, Vt), model.q_tilde(1, Vt))
    torch.testing.assert_close(shifted.q_tilde(4, Vt), model.q_tilde(4, Vt))
    other = DerivativeModel(task, X.flip(0), U.flip(0), second_order=True)
    model.assign(torch.tensor([0]), other.take(torch.tensor([1])))
    torch.testing.assert_close(model.q_tilde(3, Vt)[0], other.q_tilde(3, Vt)[1])


@pytest.mark.parametrize("coordinates", ["internal", pytest.param("absolute",
                                                                   marks=pytest.mark.slow)])
def test_full_ddp_reaches_the_same_optimum_in_the_same_iterations(coordinates: str) -> None:
    """3 links, N = 15, from zero controls: full DDP with the compiled terms and with torch's
    F_zz take the same iterations to the same optimum."""
    d, N = 3, 15
    task = _task(d, coordinates)
    sw = task.swimmer
    x0 = sw.straight_state(batch_shape=(1,))
    target = sw.nose(x0)[0] + 2.0 * torch.tensor([math.cos(2.0), math.sin(2.0)], dtype=DT)
    task = SwimmerTask(sw, target, coordinates=coordinates)
    z0 = task.initial_state(x0)
    U0 = torch.zeros(1, N, d - 1, dtype=DT)
    st = DDPSettings(q_model="derivatives", second_order=True, max_iterations=60)
    a = solve(task, z0, U0, st)
    b = solve(_WithoutSecondOrder(task), z0, U0, st)
    assert a.status == b.status == [DDPStatus.CONVERGED]
    assert int(a.iterations[0]) == int(b.iterations[0])
    assert float(a.total_reward[0]) == pytest.approx(float(b.total_reward[0]), rel=1e-12)
    torch.testing.assert_close(a.U, b.U, atol=1e-8, rtol=0)
