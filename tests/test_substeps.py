"""Integrator substeps (docs/design.md §2): one ``step`` of ``dt`` is ``substeps`` classical RK4
steps of ``dt / substeps``, on every path (torch, per-sample and blocked kernels, internal
coordinates, complex-step Jacobians, the compiled rollouts and clouds), and more substeps stop
the RK4 blow-up of fast passive 10-link swimmers.

Ground truths: ``k`` hand-written RK4 steps of the torch reference; ``torch.func.jacfwd``;
the ``k^-4`` error decay of ``k`` substeps against a fine reference; energy (zero torque: the
kinetic energy never rises).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from rhddp.integrators import rk4, rk4_step, rk4_substeps
from rhddp.swimmer import Swimmer
from rhddp.swimmer.coordinates import internal_dim
from rhddp.swimmer.kernel import _step_serial

F64 = torch.float64


def _pair(n_links: int, substeps: int, seed: int) -> tuple[Swimmer, Swimmer]:
    """A swimmer with random links (kernels) and its torch twin."""
    g = torch.Generator().manual_seed(seed)
    lengths = 0.5 + torch.rand(n_links, generator=g, dtype=F64)
    masses = 0.5 + torch.rand(n_links, generator=g, dtype=F64)
    kw = dict(link_length=lengths, link_mass=masses, substeps=substeps)
    return Swimmer(n_links, **kw), Swimmer(n_links, **kw, backend="torch")


def _states(sw: Swimmer, batch: int, seed: int, internal: bool = False):
    g = torch.Generator().manual_seed(seed)
    n = internal_dim(sw.n_links) if internal else sw.state_dim
    x = torch.randn(batch, n, generator=g, dtype=F64)
    if internal:
        x[:, :2] *= 5.0
    else:
        x[:, sw.ANG] *= 4.0
        x[:, sw.ANGVEL] *= 3.0
    return x, torch.randn(batch, sw.action_dim, generator=g, dtype=F64)


# ---------------------------------------------------------------------- torch reference
@pytest.mark.parametrize("substeps", [1, 2, 5])
@pytest.mark.parametrize("n_links", [3, 10])
def test_substeps_are_k_rk4_steps_of_dt_over_k(n_links, substeps):
    sw = Swimmer(n_links, substeps=substeps, backend="torch")
    x, u = _states(sw, 6, n_links)
    ref = x
    for _ in range(substeps):
        ref = rk4_step(sw.dynamics, ref, u, sw.dt / substeps)
    torch.testing.assert_close(sw.step(x, u), ref, rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(rk4_substeps(sw.dynamics, x, u, sw.dt, substeps), ref,
                               rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(rk4(sw.dynamics, sw.dt, substeps)(x, u), ref, rtol=1e-12,
                               atol=1e-12)


def test_one_substep_is_bit_for_bit_the_single_rk4_step():
    for backend in ("torch", "numba"):
        a, b = Swimmer(5, backend=backend), Swimmer(5, substeps=1, backend=backend)
        x, u = _states(a, 20, 0)
        assert torch.equal(a.step(x, u), b.step(x, u))
    sw = Swimmer(5, backend="torch")
    x, u = _states(sw, 4, 1)
    assert torch.equal(rk4_substeps(sw.dynamics, x, u, 0.05, 1), rk4_step(sw.dynamics, x, u, 0.05))


def test_the_integrator_order_shows_as_k_to_the_minus_4():
    """One step of dt in k substeps: k local errors C (dt/k)^5, so the error falls as k^-4."""
    sw = Swimmer(10, backend="torch")
    x, u = _states(sw, 8, 3)
    fine = rk4_substeps(sw.dynamics, x, u, sw.dt, 256)
    ks = [1, 2, 4, 8]
    errs = [float((rk4_substeps(sw.dynamics, x, u, sw.dt, k) - fine).abs().max()) for k in ks]
    slope = np.polyfit(np.log(ks), np.log(errs), 1)[0]
    print(f"error of k substeps: {errs}, log-log slope {slope:.3f}")
    assert -4.4 < slope < -3.6, (slope, errs)
    assert min(errs) > 1e3 * torch.finfo(F64).eps  # above the rounding floor


# ---------------------------------------------------------------------- kernels == torch
@pytest.mark.parametrize("substeps", [1, 5])
@pytest.mark.parametrize("internal", [False, True])
@pytest.mark.parametrize("batch", [3, 16, 65])
def test_kernel_steps_equal_torch(substeps, internal, batch):
    """Per-sample (batch 3 and the serial kernel itself) and blocked (16, 65) steps, absolute
    and internal, against the torch reference."""
    sw, ref = _pair(5, substeps, batch)
    x, u = _states(sw, batch, batch + substeps, internal)
    step = (lambda s: s.step_internal) if internal else (lambda s: s.step)  # noqa: E731
    out = step(sw)(x, u)
    torch.testing.assert_close(out, step(ref)(x, u), rtol=1e-12, atol=1e-12)
    kern = sw.kernel
    serial = np.empty_like(x.numpy())
    _step_serial(x.numpy(), u.numpy(), kern.params[np.float64], kern.mu[np.float64],
                 kern.total_mass, kern.sub_dt, kern.substeps, serial, internal)
    torch.testing.assert_close(out, torch.from_numpy(serial), rtol=1e-13, atol=1e-13)


def test_float32_kernel_with_substeps_equals_torch():
    sw = Swimmer(5, substeps=5, dtype=torch.float32)
    ref = Swimmer(5, substeps=5, dtype=torch.float32, backend="torch")
    x, u = (t.float() for t in _states(sw, 40, 7))
    torch.testing.assert_close(sw.step(x, u), ref.step(x, u), rtol=2e-5, atol=2e-5)


@pytest.mark.parametrize("substeps", [1, 5])
@pytest.mark.parametrize("internal", [False, True])
@pytest.mark.parametrize("batch", [2, 9])
def test_complex_step_jacobians_through_substeps_equal_jacfwd(substeps, internal, batch):
    """Per-sample (2 samples) and blocked (9 samples, > 64 perturbed copies) complex steps."""
    sw, ref = _pair(4, substeps, 10 * batch + substeps)
    x, u = _states(sw, batch, batch, internal)
    n = x.shape[-1]
    if internal:
        xn, F_x, F_u = sw.step_internal_jacobians(x, u)
        fn = ref._step_internal_torch
    else:
        xn, F_x, F_u = sw.step_jacobians(x, u)
        fn = ref._step
    jac = torch.func.vmap(torch.func.jacfwd(lambda v: fn(v[None, :n], v[None, n:])[0]))(
        torch.cat((x, u), -1))
    torch.testing.assert_close(torch.cat((F_x, F_u), -1), jac, rtol=1e-10, atol=1e-10)
    torch.testing.assert_close(xn, fn(x, u), rtol=1e-12, atol=1e-12)


def test_torch_fallback_jacobians_keep_substeps():
    """A float32 swimmer without the kernel differentiates a float64 copy: same substeps."""
    sw = Swimmer(3, substeps=5, dtype=torch.float32, backend="torch")
    ref = Swimmer(3, substeps=5, backend="torch")
    x, u = (t.float().double() for t in _states(ref, 2, 4))  # representable in float32
    xn, _, _ = sw.step_jacobians(x.float(), u.float())
    torch.testing.assert_close(xn, ref.step(x, u), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("substeps", [1, 5])
@pytest.mark.parametrize("internal", [False, True])
def test_compiled_rollouts_and_clouds_with_substeps_equal_torch(substeps, internal):
    from rhddp.swimmer import hooks

    sw, ref = _pair(4, substeps, 50 + substeps)
    B, A, N = 3, 4, 5
    x0, _ = _states(sw, B, 1, internal)
    n, m = x0.shape[-1], sw.action_dim
    g = torch.Generator().manual_seed(2)
    X = x0[:, None].repeat(1, N + 1, 1) + 0.1 * torch.randn(B, N + 1, n, generator=g, dtype=F64)
    U_ff = torch.randn(B, A, N, m, generator=g, dtype=F64)
    K = 0.1 * torch.randn(B, N, m, n, generator=g, dtype=F64)
    step = ref._step_internal_torch if internal else ref._step
    Xh, Uh = hooks.policy_rollout(sw, x0, X, U_ff, K, internal=internal)
    x = x0[:, None].expand(B, A, n)
    for t in range(N):
        torch.testing.assert_close(Xh[:, :, t], x, rtol=1e-11, atol=1e-11)
        ut = U_ff[:, :, t] + ((x - X[:, None, t])[:, :, None, :] * K[:, None, t]).sum(-1)
        torch.testing.assert_close(Uh[:, :, t], ut, rtol=1e-11, atol=1e-11)
        x = step(x.reshape(-1, n), ut.reshape(-1, m)).reshape(B, A, n)
    torch.testing.assert_close(Xh[:, :, N], x, rtol=1e-11, atol=1e-11)

    p = 4
    offs = 0.01 * torch.randn(p, n + m, generator=g, dtype=F64)
    Uc = U_ff[:, 0]
    dY, rot = hooks.cloud_residuals(sw, X, Uc, offs, internal=internal)
    assert (rot is None) == (not internal)
    xs = (X[:, :-1, None] + offs[:, :n]).reshape(-1, n)
    us = (Uc[:, :, None] + offs[:, n:]).reshape(-1, m)
    want = step(xs, us).reshape(B, N, p, n) - X[:, 1:, None]
    torch.testing.assert_close(dY[..., 1:], want, rtol=1e-11, atol=1e-11)
    assert bool((dY[..., 0] == 1).all())


# ---------------------------------------------------------------------- validation, config
@pytest.mark.parametrize("bad,exc", [(0, ValueError), (-2, ValueError), (1.5, TypeError),
                                     (True, TypeError), ("5", TypeError)])
def test_bad_substeps_are_refused_by_name(bad, exc):
    with pytest.raises(exc, match="substeps"):
        Swimmer(3, substeps=bad)


def test_substeps_is_a_config_key_with_a_range_check():
    from hydra import compose, initialize_config_dir

    from experiments.config import ConfigError, make_swimmer, validate

    conf = str(__import__("pathlib").Path(__file__).resolve().parents[1] / "conf")
    with initialize_config_dir(version_base="1.3", config_dir=conf):
        spec = validate(compose("config", overrides=["swimmer.substeps=5"]))
        assert spec.swimmer.substeps == 5
        assert make_swimmer(spec.swimmer).substeps == 5
        with pytest.raises(ConfigError, match="swimmer.substeps"):
            validate(compose("config", overrides=["swimmer.substeps=0"]))


def test_a_library_built_with_substeps_refuses_another_count():
    from rhddp.library import TrajectoryLibrary
    from rhddp.swimmer.system import swimmer_metadata

    nz = internal_dim(3)
    meta5 = swimmer_metadata(Swimmer(3, substeps=5), cx=2.0, cu=0.04)
    lib = TrajectoryLibrary(z=torch.zeros(1, nz, dtype=F64), u=torch.zeros(1, 2, dtype=F64),
                            K=torch.zeros(1, 2, nz, dtype=F64), metadata=meta5)
    lib.check_compatible(meta5)
    with pytest.raises(ValueError, match="substeps"):
        lib.check_compatible(swimmer_metadata(Swimmer(3), cx=2.0, cu=0.04))
    old = {k: v for k, v in meta5.items() if k != "substeps"}  # a file from before substeps
    lib.check_compatible(old)


# ---------------------------------------------------------------------- the observation
def passive_blowups(equations: str, dt: float, substeps: int, *, starts: int = 50,
                    seconds: float = 4.0, seed: int = 0, energy_check: bool = True) -> int:
    """How many passive (zero-torque) 10-link swimmers blow up: random absolute angles
    ``U(−π, π)``, ``θ̇ ~ N(0, 8²)`` rad/s, seeded. A blow-up is a non-finite state or, with
    ``energy_check`` (valid for the exact equations: with zero torque the kinetic energy
    cannot rise), a kinetic energy above its start."""
    sw = Swimmer(10, dt=dt, substeps=substeps, equations=equations)
    g = torch.Generator().manual_seed(seed)
    x = sw.straight_state(batch_shape=(starts,))
    x[:, sw.ANG] = (2.0 * torch.rand(starts, 10, generator=g, dtype=F64) - 1.0) * math.pi
    x[:, sw.ANGVEL] = 8.0 * torch.randn(starts, 10, generator=g, dtype=F64)
    u = torch.zeros(starts, 9, dtype=F64)
    E0 = sw.kinetic_energy(x)
    blown = torch.zeros(starts, dtype=torch.bool)
    for _ in range(round(seconds / dt)):
        x = sw.step(x, u, check=False)
        bad = ~torch.isfinite(x).all(-1)
        if energy_check:
            bad |= ~(sw.kinetic_energy(x, check=False) <= E0)
        blown |= bad
        x = torch.where(blown[:, None], sw.straight_state(), x)  # frozen once blown up
    return int(blown.sum())


def test_substeps_stop_the_rk4_blowup_of_fast_passive_10_link_swimmers():
    """The issue: RK4 at dt = 0.05 blows up some fast passive 10-link swimmers (7 of 50 here),
    and 5 substeps of the same 0.05 s blow up none."""
    one, five = passive_blowups("exact", 0.05, 1), passive_blowups("exact", 0.05, 5)
    print(f"passive 10-link blow-ups of 50 at dt 0.05: substeps 1: {one}, substeps 5: {five}")
    assert one >= 3
    assert five == 0
