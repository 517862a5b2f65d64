"""The blocked (SIMD) RK4 kernel against the one-swimmer-at-a-time kernel and against torch,
across block boundaries and for blocks padded to 16 columns (batches of 10 to 15, tails), both
float types, with NaN propagation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rhddp.swimmer import Swimmer
from rhddp.swimmer.coordinates import internal_dim
from rhddp.swimmer.kernel import _BLOCK, _BLOCKED_MIN_BATCH, _step_serial


def _swimmers(n_links: int, g: torch.Generator) -> tuple[Swimmer, Swimmer]:
    """A swimmer with random link lengths and masses (kernels) and its torch twin."""
    lengths = 0.5 + torch.rand(n_links, generator=g, dtype=torch.float64)
    masses = 0.5 + torch.rand(n_links, generator=g, dtype=torch.float64)
    return (Swimmer(n_links, link_length=lengths, link_mass=masses),
            Swimmer(n_links, link_length=lengths, link_mass=masses, backend="torch"))


def _per_sample(sw: Swimmer, x: torch.Tensor, u: torch.Tensor, internal: bool) -> torch.Tensor:
    """The one-swimmer-at-a-time kernel's steps of a float64 batch."""
    kern = sw.kernel
    out = np.empty_like(x.numpy())
    _step_serial(x.numpy(), u.numpy(), kern.params[np.float64], kern.mu[np.float64],
                 kern.total_mass, kern.sub_dt, kern.substeps, out, internal)
    return torch.from_numpy(out)


@pytest.mark.parametrize("n_links", [2, 3, 5, 10])
@pytest.mark.parametrize("batch", [_BLOCKED_MIN_BATCH, 11, 16, _BLOCK - 1, _BLOCK, _BLOCK + 1,
                                   2 * _BLOCK + 3])
def test_blocked_step_equals_per_sample_kernel_and_torch(n_links, batch):
    g = torch.Generator().manual_seed(n_links * 1000 + batch)
    sw, ref = _swimmers(n_links, g)
    x = torch.randn(batch, sw.state_dim, generator=g, dtype=torch.float64)
    x[:, sw.ANG] *= 4.0  # angles in every quadrant of the polynomial sincos
    u = torch.randn(batch, sw.action_dim, generator=g, dtype=torch.float64)
    blocked = sw.step(x, u)
    torch.testing.assert_close(blocked, _per_sample(sw, x, u, False), rtol=1e-13, atol=1e-13)
    torch.testing.assert_close(blocked, ref.step(x, u), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("internal", [False, True])
def test_blocked_step_float32_and_nan_rows(internal):
    """float32 blocks (absolute or internal states) against torch, and a non-finite input
    row stays in its own row."""
    sw = Swimmer(5, dtype=torch.float32)
    ref = Swimmer(5, dtype=torch.float32, backend="torch")
    step = (lambda s: s.step_internal) if internal else (lambda s: s.step)  # noqa: E731
    n = 2 * 5 + 3 if internal else sw.state_dim
    g = torch.Generator().manual_seed(int(internal))
    x = torch.randn(100, n, generator=g).float()
    u = torch.randn(100, sw.action_dim, generator=g).float()
    torch.testing.assert_close(step(sw)(x, u), step(ref)(x, u), rtol=2e-5, atol=2e-5)
    x[7, 3] = float("nan")
    out = step(sw)(x, u, check=False)
    assert bool(torch.isnan(out[7]).any())
    assert bool(torch.isfinite(out[torch.arange(100) != 7]).all())


@pytest.mark.parametrize("n_links", [2, 3, 5, 10])
@pytest.mark.parametrize("batch", [11, 16, _BLOCK + 1, 2 * _BLOCK + 3])
def test_blocked_internal_step_equals_per_sample_kernel_and_torch(n_links, batch):
    """The blocked internal-coordinate step (placement, RK4, map back in SIMD blocks) against
    the per-sample kernel and the torch composition from_internal -> step -> to_internal."""
    g = torch.Generator().manual_seed(n_links * 100 + batch)
    sw, ref = _swimmers(n_links, g)
    nz = internal_dim(n_links)
    z = torch.randn(batch, nz, generator=g, dtype=torch.float64)
    z[:, :2] *= 5.0  # targets metres away
    z[:, 2 : n_links + 1] *= 2.0  # relative angles in every quadrant
    u = torch.randn(batch, sw.action_dim, generator=g, dtype=torch.float64)
    blocked = sw.step_internal(z, u)
    torch.testing.assert_close(blocked, _per_sample(sw, z, u, True), rtol=1e-13, atol=1e-13)
    torch.testing.assert_close(blocked, ref.step_internal(z, u), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("internal", [False, True])
@pytest.mark.parametrize("n_links,batch", [(3, 12), (5, 9), (10, 5)])
def test_blocked_complex_step_jacobians(n_links, batch, internal):
    """The blocked complex-step Jacobians (B (n+m) perturbed copies, 128 per block, blocks not
    aligned with samples) equal the per-sample complex-step kernel and torch's jacfwd."""
    from rhddp.swimmer.kernel import _jac_range

    g = torch.Generator().manual_seed(n_links + 10 * batch)
    sw = Swimmer(n_links, link_length=0.5 + torch.rand(n_links, generator=g,
                                                        dtype=torch.float64))
    n = 2 * n_links + (3 if internal else 4)
    x = torch.randn(batch, n, generator=g, dtype=torch.float64)
    x[:, :2] *= 4.0
    u = torch.randn(batch, n_links - 1, generator=g, dtype=torch.float64)
    assert batch * (n + n_links - 1) >= _BLOCK  # the blocked path
    if internal:
        xn, F_x, F_u = sw.step_internal_jacobians(x, u)
    else:
        xn, F_x, F_u = sw.step_jacobians(x, u)
    kern = sw.kernel
    F_ref = np.empty((batch, n, n + n_links - 1))
    X_ref = np.empty((batch, n))
    _jac_range(x.numpy(), u.numpy(), kern.params[np.float64], kern.mu[np.float64],
               kern.total_mass, kern.sub_dt, kern.substeps, 1e-30, F_ref, X_ref, internal,
               0, batch)
    assert torch.equal(torch.cat((F_x, F_u), -1), torch.from_numpy(F_ref))
    assert torch.equal(xn, torch.from_numpy(X_ref))
    ref = Swimmer(n_links, link_length=sw.link_length, backend="torch")
    fn = ref._step_internal_torch if internal else ref._step
    jac = torch.func.vmap(torch.func.jacfwd(lambda v: fn(v[None, :n], v[None, n:])[0]))(
        torch.cat((x, u), -1))
    torch.testing.assert_close(torch.cat((F_x, F_u), -1), jac, rtol=1e-10, atol=1e-10)
