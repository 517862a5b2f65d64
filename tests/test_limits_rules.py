"""The controller's hard limits (:func:`rhddp.controller.apply_limits`) decide at their
thresholds: a joint torque that would add energy to a joint whose relative angular velocity
exceeds the limit is zeroed, just below the limit or when it brakes it is left alone; a torque
beyond the torque limit is clipped to it, one within is unchanged. Ground truth for the first:
the power a joint torque puts into its joint, ``τ_j (θ̇_j − θ̇_{j+1})`` (docs/design.md §2),
is never positive beyond the limit after the limits act."""

from __future__ import annotations

import pytest
import torch

from rhddp.settings import Limits
from rhddp.swimmer import internal_slices
from rhddp.swimmer.system import apply_limits

D = 4  # links
EPS = 1e-9


def _z(rel_rates):
    """An internal state whose joints' relative angular velocities are ``rel_rates``."""
    z = torch.zeros(1, 2 * D + 3, dtype=torch.float64)
    w = torch.cat((torch.zeros(1, dtype=torch.float64),
                   torch.cumsum(torch.tensor(rel_rates, dtype=torch.float64), 0)))
    z[0, internal_slices(D)["ANGVEL"]] = w
    return z


@pytest.mark.parametrize("rate, torque, zeroed", [
    (2.0 + EPS, -1.0, True),    # beyond the limit, pumping (τ·rate < 0): zeroed
    (2.0 - EPS, -1.0, False),   # just within: untouched
    (2.0 + EPS, +1.0, False),   # beyond, braking: untouched
    (-(2.0 + EPS), +1.0, True),
    (-(2.0 - EPS), +1.0, False),
])
def test_angular_velocity_limit_at_its_threshold(rate, torque, zeroed):
    z = _z([rate, 0.0, 0.0])
    u = torch.tensor([[torque, 0.5, -0.5]], dtype=torch.float64)
    out = apply_limits(u, z, Limits(angular_velocity=2.0), D)
    assert (float(out[0, 0]) == 0.0) is zeroed
    torch.testing.assert_close(out[0, 1:], u[0, 1:], rtol=0, atol=0)  # the other joints


def test_no_joint_beyond_the_limit_gains_energy():
    g = torch.Generator().manual_seed(0)
    z = torch.zeros(256, 2 * D + 3, dtype=torch.float64)
    z[:, internal_slices(D)["ANGVEL"]] = 4 * torch.randn(256, D, generator=g, dtype=torch.float64)
    u = 3 * torch.randn(256, D - 1, generator=g, dtype=torch.float64)
    out = apply_limits(u, z, Limits(angular_velocity=2.0), D)
    w = z[:, internal_slices(D)["ANGVEL"]]
    power = out * (w[:, :-1] - w[:, 1:])  # τ_j (θ̇_j − θ̇_{j+1})
    beyond = (w[:, 1:] - w[:, :-1]).abs() > 2.0
    assert bool(beyond.any()) and bool((power[beyond] <= 0).all())
    assert torch.equal(out[~beyond], u[~beyond])


@pytest.mark.parametrize("torque, expect", [(10.0 + 1e-6, 10.0), (10.0 - 1e-6, 10.0 - 1e-6),
                                            (-(10.0 + 1e-6), -10.0), (-3.0, -3.0)])
def test_torque_limit_at_its_threshold(torque, expect):
    u = torch.tensor([[torque, 0.0, 0.0]], dtype=torch.float64)
    out = apply_limits(u, _z([0.0, 0.0, 0.0]), Limits(torque=10.0), D)
    assert float(out[0, 0]) == expect


def test_no_limits_change_nothing():
    u = torch.tensor([[50.0, -50.0, 1.0]], dtype=torch.float64)
    z = _z([9.0, -9.0, 0.0])
    assert torch.equal(apply_limits(u, z, Limits(), D), u)
    assert torch.equal(apply_limits(u, z, None, D), u)


def test_the_dropped_predictive_rules_of_rhddp_limit_rules():
    """The two rejected angular-velocity rules (docs/studies/divergence.md) do what
    rhddp/swimmer/limit_rules.py says: ``scaled`` only shrinks the torques and
    keeps every joint's next relative velocity within the limit (to the linearisation's
    accuracy); ``lookahead`` zeroes exactly the torques that the step would take past the
    limit."""
    from rhddp.swimmer import Swimmer
    from rhddp.swimmer.coordinates import internal_dim, internal_slices
    from rhddp.swimmer.limit_rules import lookahead, scaled

    sw = Swimmer(3)
    s = internal_slices(3)["ANGVEL"]
    z = torch.zeros(2, internal_dim(3), dtype=torch.float64)
    z[:, 0] = 3.0  # target 3 m ahead, at rest
    u = torch.tensor([[0.01, -0.01], [50.0, -50.0]], dtype=torch.float64)
    out = scaled(sw, z, u, 2.0)
    assert torch.allclose(out[0], u[0])  # small torques: nothing to scale
    a = out[1] / u[1]
    assert 0 < float(a[0]) < 1 and torch.allclose(a[0], a[1])  # one factor for the vector
    w = sw.step_internal(z, out)[:, s]
    assert float((w[:, 1:] - w[:, :-1]).abs().max()) <= 2.0 * 1.05
    la = lookahead(sw, z, u, 2.0)
    assert torch.equal(la[0], u[0])
    w = sw.step_internal(z, u)[1, s]
    past = (w[1:] - w[:-1]).abs() > 2.0
    assert bool(past.any()) and torch.equal(la[1] == 0, past)
