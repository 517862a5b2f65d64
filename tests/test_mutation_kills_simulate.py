"""Tests written for mutants of rhddp/swimmer/divergence.py and rhddp/simulate.py that the
other tests let live (docs/testing.md, "Mutation testing").

The divergence rules (docs/design.md §5, :func:`rhddp.swimmer.divergence.check_divergence`):
a bound is *exceeded* (``>``, a value equal to it is not a divergence), every torque and
every link's angular velocity counts, and rows are judged independently.
"""

from __future__ import annotations

import math

import torch

from rhddp.simulate import Divergence, DivergenceBounds
from rhddp.swimmer import Swimmer
from rhddp.swimmer.divergence import check_divergence

BIG = 1e9


def _state(sw: Swimmer, angvel=(0.0, 0.0, 0.0), vel=(0.0, 0.0)) -> torch.Tensor:
    x = sw.straight_state(batch_shape=(1,))
    x[0, sw.ANGVEL] = torch.tensor(angvel, dtype=sw.dtype)
    x[0, sw.VEL] = torch.tensor(vel, dtype=sw.dtype)
    return x


def _code(sw, u, x, **bounds) -> Divergence:
    b = DivergenceBounds(**{"max_torque": BIG, "max_angular_velocity": BIG, "max_energy": BIG,
                            **bounds})
    return Divergence(int(check_divergence(sw, u, x, b)[0]))


def test_a_value_equal_to_its_bound_is_not_a_divergence():
    """Each bound at exactly the value the check sees: NONE; one ulp below it: that bound's
    reason."""
    sw = Swimmer(3)
    u = torch.tensor([[0.0, -7.0]], dtype=sw.dtype)
    x = _state(sw, angvel=(0.0, 2.5, -1.0), vel=(0.3, 0.0))
    energy = float(sw.kinetic_energy(x)[0])
    cases = {"max_torque": (7.0, Divergence.TORQUE),
             "max_angular_velocity": (2.5, Divergence.ANGULAR_VELOCITY),
             "max_energy": (energy, Divergence.ENERGY)}
    for name, (value, why) in cases.items():
        assert _code(sw, u, x, **{name: value}) is Divergence.NONE, name
        assert _code(sw, u, x, **{name: math.nextafter(value, 0.0)}) is why, name


def test_every_torque_and_every_angular_velocity_counts():
    """Only the first joint's torque beyond the bound, only the first link's angular velocity
    beyond it: each is a divergence; position and velocity columns are not angular
    velocities, and zero angular velocities are within any positive bound."""
    sw = Swimmer(3)
    zero_u = torch.zeros(1, 2, dtype=sw.dtype)
    assert _code(sw, torch.tensor([[-11.0, 0.0]], dtype=sw.dtype), None,
                 max_torque=10.0) is Divergence.TORQUE
    assert _code(sw, zero_u, _state(sw, angvel=(3.0, 0.0, 0.0)),
                 max_angular_velocity=2.0) is Divergence.ANGULAR_VELOCITY
    fast = _state(sw, vel=(5.0, -5.0))
    fast[0, :2] = 40.0  # far away and moving fast, but not rotating
    assert _code(sw, zero_u, fast, max_angular_velocity=2.0) is Divergence.NONE
    assert _code(sw, zero_u, _state(sw), max_angular_velocity=0.5) is Divergence.NONE


def test_rows_are_judged_independently():
    """A batch of (torque, energy, angular velocity, none) rows: after a row stopped by a
    torque rule the next rows still get their own state rules."""
    sw = Swimmer(3)
    x = torch.cat([_state(sw), _state(sw, vel=(20.0, 0.0)), _state(sw, angvel=(0.0, 0.0, 6.0)),
                   _state(sw)])
    u = torch.zeros(4, 2, dtype=sw.dtype)
    u[0, 1] = 11.0
    b = DivergenceBounds(max_torque=10.0, max_angular_velocity=5.0, max_energy=50.0)
    T, E, W, N = Divergence.TORQUE, Divergence.ENERGY, Divergence.ANGULAR_VELOCITY, Divergence.NONE
    assert check_divergence(sw, u, x, b).tolist() == [T, E, W, N]


def test_codes_have_the_broadcast_batch_shape_of_torques_and_states():
    """Codes ``(...,)``: one step unbatched is a 0-d tensor, a (2, 3) batch gives (2, 3) codes
    in place, and three torque rows against one next state broadcast to three codes."""
    sw = Swimmer(3)
    b = DivergenceBounds(max_torque=10.0, max_angular_velocity=5.0, max_energy=BIG)
    x = _state(sw)[0]
    u = torch.zeros(2, dtype=sw.dtype)
    assert check_divergence(sw, u, x, b).shape == ()
    U = torch.zeros(2, 3, 2, dtype=sw.dtype)
    U[1, 2, 0] = 11.0
    X = x.expand(2, 3, -1).clone()
    X[0, 1, sw.ANGVEL] = 6.0
    T, W, N = Divergence.TORQUE, Divergence.ANGULAR_VELOCITY, Divergence.NONE
    assert check_divergence(sw, U, X, b).tolist() == [[N, W, N], [N, N, T]]
    three = torch.tensor([[0.0, 0.0], [0.0, -11.0], [11.0, 0.0]], dtype=sw.dtype)
    assert check_divergence(sw, three, x, b).tolist() == [N, T, T]
