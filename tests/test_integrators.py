"""Integrators and the swimmer's discrete step (issue 2, STYLE §11).

Ground truths: the order of accuracy as a log–log slope against a fine-step reference (RK4: 4
globally, 5 for one step; explicit Euler: 1 and 2 as a contrast), ``Swimmer.step`` against
``rk4_step`` of ``Swimmer.dynamics``, and ``torch.autograd.gradcheck`` (central differences)
for the derivatives of ``step`` through the torch path.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.autograd.forward_ad as fwAD
from swimmer_random import BACKENDS, random_action, random_params, random_state

from rhddp import Swimmer
from rhddp.integrators import euler, euler_step, rk4, rk4_step

T_FINAL = 0.5
STEPS = np.array([10, 20, 40, 80, 160])  # dt = T_FINAL / STEPS


def _setup(d: int, seed: int, batch=(8,)):
    rng = np.random.default_rng(seed)
    sw = Swimmer(d, **random_params(rng, d))
    return sw, random_state(rng, sw, batch), random_action(rng, sw, batch)


def _integrate(step, f, x, u, dt, n):
    for _ in range(n):
        x = step(f, x, u, dt)
    return x


def _slope(dts, errors) -> float:
    return float(np.polyfit(np.log(dts), np.log(errors), 1)[0])


@pytest.mark.parametrize("d", [3, 5, 10])
def test_global_order_rk4_and_euler(d):
    sw, x, u = _setup(d, 10 + d)
    # reference: RK4 at 8x the finest step, so its error is 8**-4 (2.4e-4) of the finest
    # step's, far below what moves the fitted slope
    ref = _integrate(rk4_step, sw.dynamics, x, u, T_FINAL / 1280, 1280)
    dts = T_FINAL / STEPS
    err_rk4 = [float((_integrate(rk4_step, sw.dynamics, x, u, h, n) - ref).abs().max())
               for h, n in zip(dts, STEPS, strict=True)]
    err_euler = [float((_integrate(euler_step, sw.dynamics, x, u, h, n) - ref).abs().max())
                 for h, n in zip(dts, STEPS, strict=True)]
    s_rk4, s_euler = _slope(dts, err_rk4), _slope(dts, err_euler)
    print(f"d={d}: RK4 global slope {s_rk4:.3f}, Euler {s_euler:.3f}")
    assert 3.7 < s_rk4 < 4.3, f"RK4 global slope {s_rk4:.2f}, errors {err_rk4}"
    assert 0.8 < s_euler < 1.2, f"Euler global slope {s_euler:.2f}, errors {err_euler}"
    assert min(err_rk4) > 1e3 * torch.finfo(torch.float64).eps  # above the rounding floor


@pytest.mark.parametrize("d", [3, 10])
def test_local_order_rk4_and_euler(d):
    """One step: local error O(dt⁵) for RK4 and O(dt²) for Euler."""
    sw, x, u = _setup(d, 20 + d)
    dts = np.array([0.025, 0.0125, 0.00625, 0.003125])
    errs = {"rk4": [], "euler": []}
    for h in dts:
        ref = _integrate(rk4_step, sw.dynamics, x, u, h / 64, 64)
        errs["rk4"].append(float((rk4_step(sw.dynamics, x, u, h) - ref).abs().max()))
        errs["euler"].append(float((euler_step(sw.dynamics, x, u, h) - ref).abs().max()))
    s_rk4, s_euler = _slope(dts, errs["rk4"]), _slope(dts, errs["euler"])
    print(f"d={d}: RK4 local slope {s_rk4:.3f}, Euler {s_euler:.3f}")
    assert 4.6 < s_rk4 < 5.4, f"RK4 local slope {s_rk4:.2f}, errors {errs['rk4']}"
    assert 1.8 < s_euler < 2.2, f"Euler local slope {s_euler:.2f}, errors {errs['euler']}"


@pytest.mark.parametrize("d", [3, 10])
def test_swimmer_step_converges_with_order_4(d):
    """The swimmer's own step (the numba kernel's fused RK4) at several ``dt``."""
    rng = np.random.default_rng(30 + d)
    params = random_params(rng, d)
    sws = [Swimmer(d, **params, dt=T_FINAL / n) for n in STEPS]
    fine = Swimmer(d, **params, dt=T_FINAL / 2560)
    x, u = random_state(rng, fine, (8,)), random_action(rng, fine, (8,))

    def run(sw, n):
        y = x
        for _ in range(n):
            y = sw.step(y, u)
        return y

    ref = run(fine, 2560)
    errs = [float((run(sw, n) - ref).abs().max()) for sw, n in zip(sws, STEPS, strict=True)]
    s = _slope(T_FINAL / STEPS, errs)
    print(f"d={d}: Swimmer.step global slope {s:.3f}")
    assert 3.7 < s < 4.3, f"Swimmer.step global slope {s:.2f}, errors {errs}"


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("d", [3, 6, 10])
@pytest.mark.parametrize("dt", [0.05, 0.013])
def test_swimmer_step_is_rk4_of_dynamics(d, backend, dt):
    rng = np.random.default_rng(40 + d)
    sw = Swimmer(d, **random_params(rng, d), dt=dt, backend=backend)
    x, u = random_state(rng, sw, (16,)), random_action(rng, sw, (16,))
    a, b = sw.step(x, u), rk4_step(sw.dynamics, x, u, dt)
    err = float((a - b).abs().max()) / max(1.0, float(b.abs().max()))
    assert err < 1e-13, f"step vs rk4_step(dynamics): {err:.2e}"
    assert torch.allclose(rk4(sw.dynamics, dt)(x, u), b, rtol=0, atol=0)
    assert torch.allclose(euler(sw.dynamics, dt)(x, u), x + dt * sw.dynamics(x, u), rtol=0,
                          atol=0)


def test_rk4_on_linear_ode_matches_exponential_series():
    """On ẋ = A x + B u one RK4 step is the 4th-order Taylor polynomial of the exact flow."""
    gen = torch.Generator().manual_seed(0)
    A = torch.randn(4, 4, generator=gen, dtype=torch.float64)
    Bm = torch.randn(4, 2, generator=gen, dtype=torch.float64)
    x = torch.randn(3, 4, generator=gen, dtype=torch.float64)
    u = torch.randn(3, 2, generator=gen, dtype=torch.float64)
    h = 0.1

    def f(x, u):
        return x @ A.T + u @ Bm.T

    # Taylor: Σ_{k≤4} h^k/k! A^k x + Σ_{k≤4} h^k/k! A^{k−1} B u
    Ph = sum(torch.linalg.matrix_power(h * A, k) / math.factorial(k) for k in range(5))
    Qh = sum(h * torch.linalg.matrix_power(h * A, k - 1) / math.factorial(k) for k in range(1, 5))
    expected = x @ Ph.T + u @ (Qh @ Bm).T
    torch.testing.assert_close(rk4_step(f, x, u, h), expected, rtol=1e-14, atol=1e-14)


# ---------------------------------------------------------------------------- derivatives
@pytest.mark.parametrize(
    "d", [3, 5, pytest.param(10, marks=pytest.mark.slow)]
)
@pytest.mark.parametrize("backend", BACKENDS)
def test_gradcheck_step(d, backend):
    rng = np.random.default_rng(50 + d)
    sw = Swimmer(d, **random_params(rng, d), backend=backend)
    x = random_state(rng, sw, (2,)).requires_grad_()
    u = random_action(rng, sw, (2,)).requires_grad_()
    assert torch.autograd.gradcheck(sw.step, (x, u), eps=1e-6, atol=1e-7, rtol=1e-6)
    assert torch.autograd.gradcheck(sw.dynamics, (x, u), eps=1e-6, atol=1e-7, rtol=1e-6)


@pytest.mark.parametrize("d", [3])
def test_gradgradcheck_step(d):
    """Second derivatives (DDP's F_xx, F_uu, F_ux) through the torch path."""
    rng = np.random.default_rng(60 + d)
    sw = Swimmer(d, **random_params(rng, d))
    x = random_state(rng, sw).requires_grad_()
    u = random_action(rng, sw).requires_grad_()
    assert torch.autograd.gradgradcheck(sw.step, (x, u), eps=1e-6, atol=1e-6, rtol=1e-5)


@pytest.mark.parametrize("d", [3, 10])
def test_autograd_path_values_equal_the_kernel(d):
    """Inputs requiring grad go to the torch code: same values as the kernel, and gradients."""
    rng = np.random.default_rng(70 + d)
    sw = Swimmer(d, **random_params(rng, d))
    x, u = random_state(rng, sw, (5,)), random_action(rng, sw, (5,))
    xg = x.clone().requires_grad_()
    y = sw.step(xg, u)
    assert y.grad_fn is not None
    torch.testing.assert_close(y.detach(), sw.step(x, u), rtol=1e-12, atol=1e-12)
    y.sum().backward()
    _, F_x, _ = sw.step_jacobians(x, u)
    torch.testing.assert_close(xg.grad, F_x.sum(-2), rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("d", [3, 10])
def test_forward_mode_ad_through_step(d):
    """``torch.autograd.forward_ad`` dual tensors carry the tangent ``F_x t`` through ``step``.

    Dual tensors do not ``requires_grad``: the "auto" backend must still send them to the
    differentiable torch code instead of the numba kernel.
    """
    rng = np.random.default_rng(80 + d)
    sw = Swimmer(d, **random_params(rng, d))
    x, u = random_state(rng, sw, (3,)), random_action(rng, sw, (3,))
    t = torch.from_numpy(rng.normal(size=x.shape))
    _, F_x, _ = sw.step_jacobians(x, u)
    expected = (F_x @ t[..., None])[..., 0]
    with fwAD.dual_level():
        y = sw.step(fwAD.make_dual(x, t), u)
        tangent = fwAD.unpack_dual(y).tangent
    assert tangent is not None, "forward-mode tangent dropped by Swimmer.step"
    torch.testing.assert_close(tangent, expected, rtol=1e-10, atol=1e-10)


def test_vmap_and_jacfwd_go_through_torch():
    sw = Swimmer(4)
    rng = np.random.default_rng(90)
    x, u = random_state(rng, sw, (3,)), random_action(rng, sw, (3,))
    def step(x, u):  # validation does data-dependent control flow: off inside torch.func
        return sw.step(x, u, check=False)

    J = torch.func.vmap(torch.func.jacfwd(step, argnums=1))(x, u)
    _, _, F_u = sw.step_jacobians(x, u)
    torch.testing.assert_close(J, F_u, rtol=1e-10, atol=1e-12)
    torch.testing.assert_close(torch.func.vmap(step)(x, u), sw.step(x, u), rtol=1e-12,
                               atol=1e-12)
    # one state, no vmap: jacfwd alone works with the checks on
    J1 = torch.func.jacfwd(sw.step, argnums=1)(x[0], u[0])
    torch.testing.assert_close(J1, F_u[0], rtol=1e-10, atol=1e-12)
