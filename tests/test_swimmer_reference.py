"""``Swimmer.dynamics`` against independent derivations of ``q̈`` (issue 2, STYLE §11-12).

Ground truths:

- ``tests/sympy_swimmer.py``: symbolic Lagrangian + dissipation function of docs/design.md §2,
  Euler–Lagrange mass matrix and right-hand side lambdified and solved in float64;
- ``tests/lagrangian_reference.py``: the same Lagrangian with autograd second derivatives.

Both are compared with the block-Thomas Newton–Euler formulation of ``rhddp.swimmer`` on both
backends, at random states, torques, per-link lengths and masses and drag coefficients.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from lagrangian_reference import qdd_reference
from swimmer_random import BACKENDS, eps, random_action, random_params, random_state
from sympy_swimmer import mass_matrix_sympy, qdd_sympy

from rhddp import Swimmer

N_STATES = 8


def _case(seed: int, d: int, backend: str, dtype=torch.float64, vel_scale=1.0):
    rng = np.random.default_rng(seed)
    params = random_params(rng, d)
    sw = Swimmer(d, **params, backend=backend, dtype=dtype)
    x = random_state(rng, sw, (N_STATES,), vel_scale=vel_scale)
    u = random_action(rng, sw, (N_STATES,))
    return sw, params, x, u


def _sympy_batch(params, x, u) -> np.ndarray:
    X, U = x.double().numpy(), u.double().numpy()
    return np.stack([
        qdd_sympy(X[b], U[b], params["link_length"], params["link_mass"], params["kn"],
                  params["kt"])
        for b in range(X.shape[0])
    ])


def _rel_err(a: np.ndarray, ref: np.ndarray) -> float:
    """max |a − ref| relative to the size of ``ref`` (at least 1)."""
    return float(np.abs(a - ref).max() / max(1.0, np.abs(ref).max()))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("d", [2, 3, 4, *(pytest.param(d, marks=pytest.mark.slow) for d in (5, 6))])
def test_qdd_matches_sympy_lagrangian(d, backend):
    sw, params, x, u = _case(100 + d, d, backend)
    xdot = sw.dynamics(x, u)
    ref = _sympy_batch(params, x, u)
    err = _rel_err(xdot[:, 2 + d :].numpy(), ref)
    assert err < 1e-10, f"max |q̈ − q̈_sympy| / max(1, |q̈|) = {err:.2e}"
    # the first half of f is q̇ itself, exactly
    assert torch.equal(xdot[:, : 2 + d], x[:, 2 + d :])


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("d", [3, 4])
def test_qdd_matches_sympy_fast_motion(d, backend):
    """Large velocities and torques: the centripetal and drag terms dominate."""
    sw, params, x, u = _case(200 + d, d, backend, vel_scale=10.0)
    u = 20.0 * u
    err = _rel_err(sw.dynamics(x, u)[:, 2 + d :].numpy(), _sympy_batch(params, x, u))
    assert err < 1e-10, f"relative max |q̈ − q̈_sympy| = {err:.2e}"


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("d", [3, 4])
def test_qdd_float32_matches_sympy(d, backend):
    """float32 dynamics agree with the float64 symbolic reference to float32 precision."""
    sw, params, x, u = _case(300 + d, d, backend, dtype=torch.float32)
    xdot = sw.dynamics(x, u)
    assert xdot.dtype == torch.float32
    # the float32 swimmer holds float32-rounded parameters; evaluate the reference on them
    params32 = dict(params, link_length=sw.link_length.double().tolist(),
                    link_mass=sw.link_mass.double().tolist())
    err = _rel_err(xdot[:, 2 + d :].double().numpy(), _sympy_batch(params32, x, u))
    assert err < 2e3 * eps(torch.float32), f"relative max |q̈ − q̈_sympy| = {err:.2e}"


@pytest.mark.parametrize("d", [2, 3, 4])
def test_kinetic_energy_is_half_qdot_M_qdot(d):
    """``Swimmer.kinetic_energy`` equals ``½ q̇ᵀ M(q) q̇`` with the symbolic mass matrix."""
    sw, params, x, _ = _case(400 + d, d, "auto")
    E = sw.kinetic_energy(x).numpy()
    for b in range(N_STATES):
        M = mass_matrix_sympy(x[b].numpy(), params["link_length"], params["link_mass"])
        qd = x[b, 2 + d :].numpy()
        np.testing.assert_allclose(E[b], 0.5 * qd @ M @ qd, rtol=1e-12, atol=1e-14)
        # the mass matrix is symmetric positive definite
        np.testing.assert_allclose(M, M.T, atol=1e-14)
        assert np.linalg.eigvalsh(M).min() > 0


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("d", list(range(2, 11)))
def test_qdd_matches_autograd_lagrangian(d, backend):
    sw, params, x, u = _case(500 + d, d, backend)
    n = 4
    xdot = sw.dynamics(x[:n], u[:n])
    lengths = torch.tensor(params["link_length"], dtype=torch.float64)
    masses = torch.tensor(params["link_mass"], dtype=torch.float64)
    ref = torch.stack([
        qdd_reference(x[b], u[b], lengths, masses, params["kn"], params["kt"]) for b in range(n)
    ])
    err = _rel_err(xdot[:, 2 + d :].numpy(), ref.numpy())
    assert err < 1e-10, f"relative max |q̈ − q̈_autograd| = {err:.2e}"


@pytest.mark.parametrize("d", [3, 4])
def test_the_two_references_agree(d):
    """The symbolic and the autograd derivation agree with each other (oracle sanity)."""
    _, params, x, u = _case(600 + d, d, "torch")
    lengths = torch.tensor(params["link_length"], dtype=torch.float64)
    masses = torch.tensor(params["link_mass"], dtype=torch.float64)
    auto = torch.stack([
        qdd_reference(x[b], u[b], lengths, masses, params["kn"], params["kt"])
        for b in range(N_STATES)
    ])
    err = _rel_err(auto.numpy(), _sympy_batch(params, x, u))
    assert err < 1e-11, f"sympy vs autograd Lagrangian: {err:.2e}"


def test_torque_convention_is_tau_i_minus_tau_im1():
    """From rest, a single joint torque τ_1 > 0 turns link 1 counter-clockwise and link 2
    clockwise: generalized forces τ_1 − τ_0 = +τ_1 on θ_1 and τ_2 − τ_1 = −τ_1 on θ_2."""
    sw = Swimmer(3)
    x = sw.straight_state()
    u = torch.tensor([1.0, 0.0], dtype=torch.float64)
    alpha = sw.dynamics(x, u)[sw.ANGVEL]
    assert alpha[1] < 0 < alpha[0]
    np.testing.assert_allclose(
        alpha.numpy(),
        qdd_sympy(x.numpy(), u.numpy(), [1.0] * 3, [1.0] * 3, sw.kn, sw.kt)[2:],
        rtol=1e-12, atol=1e-14,
    )
