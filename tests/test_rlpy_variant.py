"""The RLPy/GRL equations and RLPy's reward, a named non-default variant (docs/design.md §2, §3).

Ground truths, each independent of the code under test: the extra generalized force
``Σ_k G_ik sin(θ_i − θ_k) θ̇_i θ̇_k`` from its formula with ``P`` built here from the chain
geometry and the mass matrix from the Hessian of the kinetic energy in the velocities; the
energy balance (exact: conserved drag-free; variant: its rate is the extra force's power);
the reward's derivatives against autograd.
"""

from __future__ import annotations

import math

import pytest
import torch
from test_substeps import passive_blowups

from rhddp.swimmer import Swimmer, SwimmerTask
from rhddp.swimmer.coordinates import to_internal
from rhddp.swimmer.reward import target_reward, target_reward_derivatives

F64 = torch.float64


def _centre_matrix(lengths: torch.Tensor, masses: torch.Tensor) -> torch.Tensor:
    """``P`` with ``x̄_i = Σ_k P_ik t̂_k`` (centres about the CoM), from the pin constraints:
    ``x_i − x_1 = ½ l_1 t̂_1 + l_2 t̂_2 + … + l_{i−1} t̂_{i−1} + ½ l_i t̂_i``, then minus the
    mass-weighted mean."""
    d = len(lengths)
    rel = torch.zeros(d, d, dtype=F64)
    for i in range(1, d):
        rel[i] = rel[i - 1]
        rel[i, i - 1] += 0.5 * lengths[i - 1]
        rel[i, i] += 0.5 * lengths[i]
    return rel - (masses / masses.sum()) @ rel


def _extra_force(P, masses, th, w):
    G = P.T @ torch.diag(masses) @ P
    diff = th[..., :, None] - th[..., None, :]
    return (G * torch.sin(diff) * w[..., :, None] * w[..., None, :]).sum(-1)


def _mass_matrix(sw: Swimmer, x: torch.Tensor) -> torch.Tensor:
    """``∂²T/∂q̇²`` of one state ``x (n,)``: ``(2+d, 2+d)``."""
    q, qd = x[: 2 + sw.n_links], x[2 + sw.n_links :]
    return torch.func.hessian(lambda v: sw.kinetic_energy(torch.cat((q, v))))(qd)


@pytest.mark.parametrize("n_links", [3, 5, 10])
def test_the_variant_differs_from_exact_by_exactly_the_extra_force(n_links):
    g = torch.Generator().manual_seed(n_links)
    lengths = 0.5 + torch.rand(n_links, generator=g, dtype=F64)
    masses = 0.5 + torch.rand(n_links, generator=g, dtype=F64)
    kw = dict(link_length=lengths, link_mass=masses)
    exact, rlpy = Swimmer(n_links, **kw), Swimmer(n_links, equations="rlpy", **kw)
    P = _centre_matrix(lengths, masses)
    x = exact.straight_state()
    th = 3.0 * torch.randn(n_links, generator=g, dtype=F64)
    x = x.clone()
    x[exact.ANG] = th
    torch.testing.assert_close(  # P is the geometry's map to the centres
        exact.link_centres(x),
        torch.stack((P @ torch.cos(th), P @ torch.sin(th)), -1), rtol=1e-13, atol=1e-13)
    xs = torch.randn(8, exact.state_dim, generator=g, dtype=F64)
    xs[:, exact.ANG] *= 3.0
    xs[:, exact.ANGVEL] *= 4.0
    us = torch.randn(8, n_links - 1, generator=g, dtype=F64)
    fe, fr = exact.dynamics(xs, us), rlpy.dynamics(xs, us)
    d = n_links
    assert torch.equal(fe[:, : 2 + d], fr[:, : 2 + d])  # q̇ is the state's
    for b in range(8):
        M = _mass_matrix(exact, xs[b])
        dq = M @ (fr[b, 2 + d :] - fe[b, 2 + d :])  # the generalized-force difference
        want = torch.cat((torch.zeros(2, dtype=F64),
                          _extra_force(P, masses, xs[b, exact.ANG], xs[b, exact.ANGVEL])))
        torch.testing.assert_close(dq, want, rtol=1e-9, atol=1e-9)


def _drag_free(equations: str, dt: float = 0.01) -> Swimmer:
    return Swimmer(3, kn=2e-12, kt=1e-12, dt=dt, equations=equations)


def _random_starts(sw: Swimmer, count: int, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    x = sw.straight_state(batch_shape=(count,))
    x[:, sw.ANG] = torch.randn(count, sw.n_links, generator=g, dtype=F64)
    x[:, sw.ANGVEL] = torch.randn(count, sw.n_links, generator=g, dtype=F64)
    return x


def test_drag_free_exact_conserves_energy_and_the_variant_does_not():
    """Drag-free, zero torque, 2 s: the exact equations keep the kinetic energy (to RK4's
    error), the variant changes it by tens of per cent."""
    ratios = {}
    for equations in ("exact", "rlpy"):
        sw = _drag_free(equations)
        x = _random_starts(sw, 32)
        u = torch.zeros(32, 2, dtype=F64)
        E0 = sw.kinetic_energy(x)
        for _ in range(200):
            x = sw.step(x, u)
        ratios[equations] = sw.kinetic_energy(x) / E0
    r = ratios["rlpy"]
    lost = float((r < 1).double().mean())
    print(f"variant E(2 s)/E(0): median {float(r.median()):.3f}, min {float(r.min()):.3f}, "
          f"max {float(r.max()):.3f}, fraction that lost energy {lost:.2f}")
    assert float((ratios["exact"] - 1.0).abs().max()) < 1e-6
    assert float((r - 1.0).abs().median()) > 0.1


def test_the_variant_energy_rate_is_the_power_of_its_extra_force():
    """``dE/dt`` along ``f`` (a Jacobian–vector product of the kinetic energy) equals the
    drag and joint power, plus for the variant ``Σ_i θ̇_i · extra_i``: the extra term sits on
    the angles' generalized forces and nowhere else."""
    g = torch.Generator().manual_seed(5)
    for equations in ("exact", "rlpy"):
        sw = Swimmer(4, equations=equations, backend="torch")
        x = torch.randn(6, sw.state_dim, generator=g, dtype=F64)
        u = torch.randn(6, 3, generator=g, dtype=F64)
        f = sw.dynamics(x, u)
        _, rate = torch.func.jvp(sw.kinetic_energy, (x,), (f,))
        want = sw.drag_power(x) + sw.joint_power(x, u)
        if equations == "rlpy":
            P = _centre_matrix(sw.link_length, sw.link_mass)
            w = x[:, sw.ANGVEL]
            want = want + (w * _extra_force(P, sw.link_mass, x[:, sw.ANG], w)).sum(-1)
        torch.testing.assert_close(rate, want, rtol=1e-10, atol=1e-10)


def test_the_variant_is_named_non_default():
    assert Swimmer(3).equations == "exact"
    sw = Swimmer(3, equations="rlpy")
    assert sw.kernel is not None and sw.kernel.equations == "rlpy"
    assert Swimmer(3).kernel.equations == "exact"
    with pytest.raises(ValueError, match="equations"):
        Swimmer(3, equations="matlab")
    assert "rlpy" in repr(sw)


def _rlpy_states(sw, B, seed):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(B, sw.state_dim, generator=g, dtype=F64)
    x[:, sw.ANGVEL] *= 3.0  # fast joints: the extra force grows with θ̇²
    u = torch.randn(B, sw.action_dim, generator=g, dtype=F64)
    return x, u


@pytest.mark.parametrize("n_links,substeps", [(3, 1), (5, 1), (10, 1), (4, 3)])
def test_the_compiled_variant_is_the_torch_variant(n_links, substeps):
    """The kernel's ``equations="rlpy"`` (``G`` in the parameter rows after the exact ones)
    against the torch equations (whose extra force the tests above check against its formula):
    xdot, one step and internal steps, per sample (B = 3) and in SIMD blocks (B = 300), the
    complex-step Jacobians against torch's forward-mode ones; the exact kernel differs."""
    sw = Swimmer(n_links, equations="rlpy", substeps=substeps, backend="numba")
    ref = Swimmer(n_links, equations="rlpy", substeps=substeps, backend="torch")
    exact = Swimmer(n_links, substeps=substeps, backend="numba")
    for B in (3, 300):
        x, u = _rlpy_states(sw, B, seed=B + n_links)
        torch.testing.assert_close(sw.dynamics(x, u), ref.dynamics(x, u), rtol=1e-11,
                                   atol=1e-11)
        torch.testing.assert_close(sw.step(x, u), ref.step(x, u), rtol=1e-11, atol=1e-11)
        assert float((exact.dynamics(x, u) - ref.dynamics(x, u)).abs().max()) > 1e-3
        z = to_internal(sw, x, torch.zeros(B, 2, dtype=F64))
        torch.testing.assert_close(sw.step_internal(z, u), ref.step_internal(z, u),
                                   rtol=1e-11, atol=1e-11)
    x, u = _rlpy_states(sw, 12, seed=7)
    got = sw.step_jacobians(x, u)
    want = ref.step_jacobians(x, u)
    for a, b in zip(got, want, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-9, atol=1e-9)


def test_the_variant_second_order_terms_come_from_torch():
    """Full DDP's compiled second-order terms are the exact equations' reverse pass: an rlpy
    swimmer's task takes torch's (the same as the torch backend's), and the compiled function
    refuses an rlpy kernel by name."""
    from rhddp.swimmer import kernel_adjoint

    sw = Swimmer(3, equations="rlpy")
    target = torch.tensor([2.0, 1.0], dtype=F64)
    task = SwimmerTask(sw, target=target)
    ref = SwimmerTask(Swimmer(3, equations="rlpy", backend="torch"), target=target)
    x, u = _rlpy_states(sw, 4, seed=3)
    lam = torch.randn(4, sw.state_dim, generator=torch.Generator().manual_seed(1), dtype=F64)
    for a, b in zip(task.step_second_order(x, u, lam), ref.step_second_order(x, u, lam),
                    strict=True):
        torch.testing.assert_close(a, b, rtol=1e-9, atol=1e-9)
    with pytest.raises(ValueError, match="rlpy"):
        kernel_adjoint.step_second_order(sw.kernel, x.numpy(), u.numpy(), lam.numpy())


def test_the_variant_blows_up_more_often_than_the_exact_equations():
    """The issue's comparison: passive 10-link swimmers at θ̇ ~ N(0, 8²) rad/s, 50 starts,
    blow-up = a non-finite state (the variant's energy may rise physically)."""
    counts = {(eq, dt): passive_blowups(eq, dt, 1, energy_check=False)
              for eq in ("exact", "rlpy") for dt in (0.05, 0.01)}
    print(f"non-finite of 50: {counts}")
    assert counts["rlpy", 0.05] > counts["exact", 0.05]
    assert counts["rlpy", 0.01] > counts["exact", 0.01] == 0


# ---------------------------------------------------------------------- the reward variant
def test_rlpy_reward_and_its_derivatives():
    g = torch.Generator().manual_seed(0)
    p = 3.0 * torch.randn(50, 2, generator=g, dtype=F64)
    r = torch.linalg.norm(p, dim=-1)
    torch.testing.assert_close(target_reward(p, 2.0, form="rlpy"), -2.0 * r**2 / (r + 1.0))
    value, grad, hess = target_reward_derivatives(p, 2.0, form="rlpy")
    fn = lambda q: target_reward(q, 2.0, form="rlpy")  # noqa: E731
    torch.testing.assert_close(value, fn(p))
    torch.testing.assert_close(grad, torch.func.vmap(torch.func.grad(fn))(p),
                               rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(hess, torch.func.vmap(torch.func.hessian(fn))(p),
                               rtol=1e-10, atol=1e-10)
    _, g0, h0 = target_reward_derivatives(torch.zeros(1, 2, dtype=F64), 2.0, form="rlpy")
    assert torch.equal(g0, torch.zeros(1, 2, dtype=F64))
    torch.testing.assert_close(h0[0], -4.0 * torch.eye(2, dtype=F64))  # −cx a(0) I, a(0) = 2
    with pytest.raises(ValueError, match="reward form"):
        target_reward(p, form="sqrt")


@pytest.mark.parametrize("coordinates", ["absolute", "internal"])
def test_task_with_the_rlpy_reward(coordinates):
    sw = Swimmer(3)
    target = torch.tensor([2.0, -1.0], dtype=F64)
    paper = SwimmerTask(sw, target, coordinates=coordinates)
    rlpy = SwimmerTask(sw, target, coordinates=coordinates, reward="rlpy")
    g = torch.Generator().manual_seed(1)
    x = sw.straight_state(batch_shape=(4,))
    x[:, sw.ANG] = torch.randn(4, 3, generator=g, dtype=F64)
    x = paper.initial_state(x, target)
    u = torch.randn(4, 2, generator=g, dtype=F64)
    pnorm = torch.linalg.norm(paper.offset(x), dim=-1)
    torch.testing.assert_close(rlpy.reward(x, u),
                               -2.0 * pnorm**2 / (pnorm + 1.0) - 0.04 * (u * u).sum(-1))
    assert not torch.allclose(rlpy.reward(x, u), paper.reward(x, u))
    value, grad, hess = rlpy.reward_derivatives(x, u)
    xu = torch.cat((x, u), -1)
    n = x.shape[-1]
    fn = lambda v: rlpy.reward(v[None, :n], v[None, n:])[0]  # noqa: E731
    torch.testing.assert_close(value, rlpy.reward(x, u))
    torch.testing.assert_close(grad, torch.func.vmap(torch.func.grad(fn))(xu),
                               rtol=1e-10, atol=1e-10)
    torch.testing.assert_close(hess, torch.func.vmap(torch.func.hessian(fn))(xu),
                               rtol=1e-9, atol=1e-9)
    torch.testing.assert_close(rlpy.final_reward(x), -2.0 * pnorm**2 / (pnorm + 1.0))
    with pytest.raises(ValueError, match="reward"):
        SwimmerTask(sw, target, reward="grl")


def test_exact_default_values_unchanged():
    """The defaults are the paper's: the task's reward is eq. (8)."""
    sw = Swimmer(3)
    task = SwimmerTask(sw, torch.tensor([1.0, 0.0], dtype=F64))
    x = sw.straight_state(batch_shape=(2,))
    u = torch.zeros(2, 2, dtype=F64)
    p2 = (task.offset(x) ** 2).sum(-1)
    torch.testing.assert_close(task.reward(x, u), -2.0 * p2 / torch.sqrt(p2 + 1.0))
    assert task.reward_form == "paper" and not math.isnan(float(task.reward(x, u)[0]))
