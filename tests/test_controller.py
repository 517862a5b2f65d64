"""Library controller against a plain per-swimmer loop; torque and angular-velocity limits."""

from __future__ import annotations

import torch
from test_library import make_library

from rhddp.controller import LibraryController, Limits
from rhddp.swimmer.coordinates import internal_slices
from rhddp.swimmer.system import apply_limits


def test_library_controller_is_nearest_linear_policy():
    lib = make_library(points=40)
    g = torch.Generator().manual_seed(3)
    z = torch.randn(25, 9, generator=g, dtype=torch.float64)
    # the paper's plain differences (the wrapped default: tests/test_periodic.py)
    out = LibraryController(lib, metric="raw")(z)
    for b in range(25):
        j = int(torch.argmin(((lib.z - z[b]) ** 2).sum(-1)))
        assert out.index[b].item() == j
        torch.testing.assert_close(out.u[b], lib.u[j] + lib.K[j] @ (z[b] - lib.z[j]),
                                   rtol=1e-12, atol=1e-12)
    # at a stored point the policy returns the stored control
    torch.testing.assert_close(LibraryController(lib)(lib.z[:5]).u, lib.u[:5])


def test_torque_limit_clips():
    u = torch.tensor([[-5.0, 0.5], [3.0, -0.1]], dtype=torch.float64)
    z = torch.zeros(2, 9, dtype=torch.float64)
    out = apply_limits(u, z, Limits(torque=1.0), 3)
    assert torch.equal(out, torch.tensor([[-1.0, 0.5], [1.0, -0.1]], dtype=torch.float64))


def test_angular_velocity_limit_never_pumps_energy_beyond_the_limit():
    d = 4
    sl = internal_slices(d)["ANGVEL"]
    g = torch.Generator().manual_seed(0)
    z = torch.zeros(500, 2 * d + 3, dtype=torch.float64)
    z[:, sl] = 4 * torch.randn(500, d, generator=g, dtype=torch.float64)
    u = 3 * torch.randn(500, d - 1, generator=g, dtype=torch.float64)
    limit = 2.0
    out = apply_limits(u, z, Limits(angular_velocity=limit), d)
    rel = z[:, sl][:, 1:] - z[:, sl][:, :-1]
    over = rel.abs() > limit
    # joint power of torque j is -τ_j θ̂̇_j: never positive where the limit is exceeded
    assert bool(((-out * rel)[over] <= 0).all())
    # below the limit, and where the torque brakes, torques are untouched
    keep = ~over | (u * rel >= 0)
    assert torch.equal(out[keep], u[keep])
    assert bool((out[~keep] == 0).all()) and bool((~keep).any())
