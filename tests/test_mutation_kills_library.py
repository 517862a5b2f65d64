"""Tests written for mutants of rhddp/controller.py and rhddp/library.py that the other tests
let live (docs/testing.md, "Mutation testing")."""

from __future__ import annotations

import pytest
import torch

from rhddp.controller import apply_limits
from rhddp.settings import Limits
from rhddp.swimmer import internal_slices

D = 4  # links
F64 = torch.float64


def _z(rel_rates) -> torch.Tensor:
    """An internal state whose joints' relative angular velocities are ``rel_rates``."""
    z = torch.zeros(1, 2 * D + 3, dtype=F64)
    w = torch.cat((torch.zeros(1, dtype=F64), torch.cumsum(torch.tensor(rel_rates, dtype=F64), 0)))
    z[0, internal_slices(D)["ANGVEL"]] = w
    return z


def test_a_joint_exactly_at_the_angular_velocity_limit_keeps_its_torque():
    """The limit acts on joints that *exceed* it (docs/design.md §5): a relative rate equal
    to the limit, pumping or not, leaves every torque unchanged."""
    u = torch.tensor([[-1.0, 1.0, 0.5]], dtype=F64)
    out = apply_limits(u, _z([2.0, 2.0, -2.0]), Limits(angular_velocity=2.0), D)
    assert torch.equal(out, u)


@pytest.mark.parametrize("torque", [0.1, 1e-3])
def test_a_small_braking_torque_beyond_the_limit_is_kept(torque):
    """Beyond the limit only a torque that speeds the joint up (``τ_j θ̂̇_j < 0``) is zeroed;
    a braking one is kept however small ``τ_j θ̂̇_j > 0`` is."""
    u = torch.tensor([[torque, -torque, 0.0]], dtype=F64)
    out = apply_limits(u, _z([3.0, -3.0, 0.0]), Limits(angular_velocity=2.0), D)
    assert torch.equal(out, u)
