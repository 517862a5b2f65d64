"""A second system runs the whole method (issue 28 item 2, docs/design.md §5): the cart-pole
swing-up (:mod:`rhddp.cartpole`) through receding horizon, a trajectory library built from
its runs, the library's nearest-neighbour controller and online MPC, from hanging.

Ground truths: the pole's angle from the upright (:func:`rhddp.cartpole.problem.angle_error`,
0 upright, π hanging) and the cart's offset from its target; MPC against the receding-horizon
run it repeats step for step (the same cold start, warm starts and re-solves: one problem's
run, test_mpc_swings_up_as_receding_horizon_does).
"""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

from rhddp.cartpole.problem import angle_error, hanging
from rhddp.cartpole.system import CartPoleBounds, CartPoleSystem
from rhddp.controller import LibraryController
from rhddp.library import TrajectoryLibrary
from rhddp.mpc import MPCController
from rhddp.receding import receding_horizon
from rhddp.refine import refine_library
from rhddp.settings import Limits, RecedingSettings
from rhddp.simulate import FixedTargets, simulate
from rhddp.system import Divergence, StoredCoordinates, System, as_system

F64 = torch.float64
#: A 2 s horizon (N = 40 at dt = 0.05) swings the 0.5 m pole up in about 1.5 s; 60 steps
#: leave 1.5 s at the top. The cold start's noise breaks the hanging rest's symmetry (there
#: every torque derivative of the reward vanishes, as at the swimmer's straight start).
SETTINGS = RecedingSettings(horizon=40, steps=60, init_noise=0.1)
TARGETS = torch.tensor([[0.0], [0.5]], dtype=F64)


@pytest.fixture(scope="module")
def cartpole():
    return CartPoleSystem()


@pytest.fixture(scope="module")
def runs(cartpole):
    return receding_horizon(cartpole, hanging(2), TARGETS, SETTINGS)


def test_the_cartpole_is_a_system(cartpole):
    assert isinstance(cartpole, System)
    assert isinstance(cartpole.coordinates, StoredCoordinates)
    assert as_system(cartpole) is cartpole
    x = torch.tensor([[0.7, 3.0, 0.2, -1.0]], dtype=F64)
    z = cartpole.coordinates.to_stored(x, torch.tensor([[0.5]], dtype=F64))
    torch.testing.assert_close(z, torch.tensor([[0.2, 3.0, 0.2, -1.0]], dtype=F64))
    # upright at rest over the target: distance 0; either way round the same
    up = torch.tensor([[0.0, 2 * math.pi, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]], dtype=F64)
    torch.testing.assert_close(cartpole.coordinates.distance(up), torch.zeros(2, dtype=F64))


def test_the_cartpole_divergence_codes(cartpole):
    u = torch.tensor([[1.0], [200.0], [math.nan], [1.0], [1.0]], dtype=F64)
    x = torch.zeros(5, 4, dtype=F64)
    x[3, 3] = 60.0  # beyond the pole-rate bound
    x[4, 0] = math.inf
    codes = cartpole.divergence(u, x, CartPoleBounds())
    assert codes.tolist() == [Divergence.NONE, Divergence.TORQUE, Divergence.NON_FINITE,
                              Divergence.ANGULAR_VELOCITY, Divergence.NON_FINITE]
    assert cartpole.divergence(u[:2]).tolist() == [Divergence.NONE, Divergence.TORQUE]
    with pytest.raises(ValueError, match="rates"):  # the cart-pole has no rate limit
        cartpole.apply_limits(u[:1], x[:1], Limits(angular_velocity=1.0))
    torch.testing.assert_close(cartpole.apply_limits(u[:2], x[:2], Limits(torque=5.0)),
                               torch.tensor([[1.0], [5.0]], dtype=F64))


def test_receding_horizon_swings_the_pole_up_over_each_target(runs):
    err = angle_error(runs.X[:, :, 1])
    assert bool((err[:, 0] == math.pi).all())  # from hanging
    assert float(err[:, -1].max()) < 0.02, err[:, -1]
    assert float(err[:, -15:].max()) < 0.1, err[:, -15:].amax(1)  # and stays up
    torch.testing.assert_close(runs.X[:, -1, :1], TARGETS, atol=0.05, rtol=0)
    assert not runs.stationary().any()
    # the stored states are the absolute ones relative to the target
    torch.testing.assert_close(runs.Z[..., 0], runs.X[..., 0] - TARGETS, rtol=0, atol=1e-12)


def test_the_library_controller_swings_up_and_holds_the_upright(cartpole, runs, tmp_path):
    """The library of the two runs (120 points) brings the pole up from hanging and holds it
    there, over the two targets it was built for and three it was not (the stored
    coordinates hold the cart's offset from its target). From hanging the nearest point is a
    run's first; near the top the nearest points are the runs' last, upright ones, whose
    gains ``K_j`` hold the pole up."""
    lib = runs.to_library(cartpole.coordinates.metadata(SETTINGS))
    path = lib.save(tmp_path / "cartpole.npz")
    lib = TrajectoryLibrary.load(path, expect=cartpole.coordinates.metadata(SETTINGS))
    assert len(lib) == 120 and lib.n_trajectories == 2 and lib.rates is None
    torch.testing.assert_close(lib.period, torch.tensor([0, 2 * math.pi, 0, 0], dtype=F64))
    targets = torch.tensor([[0.0], [0.5], [0.25], [-0.3], [1.0]], dtype=F64)
    sim = simulate(cartpole, LibraryController(lib), hanging(5), FixedTargets(targets), 120)
    assert not sim.diverged.any(), sim.reasons()
    err = angle_error(sim.states[:, :, 1])
    assert float(err[:, -40:].max()) < 0.01, err[:, -40:].amax(1)  # the last 2 s upright
    torch.testing.assert_close(sim.states[:, -1, :1], targets, atol=0.01, rtol=0)
    # the controller's points: the swing-up first, then the runs' upright ends
    first = lib.trajectory[sim.index[:, 0]]
    assert bool((sim.index[:, 0] == torch.tensor([0, 60])[first]).all())
    step = sim.index[:, -1] - 60 * lib.trajectory[sim.index[:, -1]]
    assert bool((step >= 40).all()), step
    # a full turn of the pole is the same stored state for the controller
    z = runs.Z[0, :5].clone()
    z2 = z.clone()
    z2[:, 1] += 2 * math.pi
    torch.testing.assert_close(LibraryController(lib)(z2).u, LibraryController(lib)(z).u)


def test_mpc_swings_up_as_receding_horizon_does(cartpole, runs):
    """Online MPC from hanging repeats, bitwise, the receding-horizon run of one problem
    toward the same target (the same cold start, warm starts and re-solves).

    Against the batch of 2 (``runs``) it is close, not equal: MPC's batch of 1 draws its
    cold-start noise as the first row of ``_cold_start``, the run's target 1 got the second
    row, and the two swing-ups converge to the same motion to about 3e-4 (and a batch of 1
    and of 2 differ by 9e-5 even from the same draw); hence ``atol=1e-3``."""
    steps = 45
    mpc = MPCController(cartpole, SETTINGS)
    sim = simulate(cartpole, mpc, hanging(1), FixedTargets(TARGETS[1]), steps)
    torch.testing.assert_close(sim.states[0], runs.X[1, : steps + 1], rtol=0, atol=1e-3)
    one = receding_horizon(cartpole, hanging(1), TARGETS[1], dataclasses.replace(
        SETTINGS, steps=steps))
    assert torch.equal(sim.states[0], one.X[0])
    err = angle_error(sim.states[0, :, 1])
    assert float(err[-5:].max()) < 0.1, err[-5:]
    assert mpc.last_sweeps is not None and int(mpc.last_sweeps[0]) >= 1


def test_refinement_grows_a_cartpole_library(cartpole, runs):
    """:func:`rhddp.refine.refine_library` on the cart-pole: one round of one trajectory,
    started at the worst training episode's last target change (the hanging start, where
    the cart's target jumps), joins the library as a third trajectory."""
    lib = runs.to_library(cartpole.coordinates.metadata(SETTINGS))
    st = RecedingSettings(horizon=40, steps=10, init_noise=0.1)

    def episodes(r):
        return hanging(3), FixedTargets(torch.tensor([[0.2], [-0.4], [0.8]], dtype=F64)), 30

    grown, added, log = refine_library(cartpole, lib, [1], episodes, st)
    assert len(grown) == len(lib) + 10 and grown.n_trajectories == 3
    assert added.X.shape == (1, 11, 4) and log[0].steps == [0]
    torch.testing.assert_close(grown.z[:len(lib)], lib.z, rtol=0, atol=0)
