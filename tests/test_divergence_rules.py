"""Each divergence bound decides on its own, at its threshold, on the right state.

For every bound (torque, angular velocity, kinetic energy) a bound just below the value the
check sees stops the swimmer with that reason, and one just above does not; the angular
velocity and the energy are judged on the state *after* the step (a start whose value exceeds
the bound but decays below it within the step does not diverge); a divergence is recorded at
the step it happens. The same cases run through the closed loop (:func:`rhddp.simulate`), the
Gymnasium environment and the interaction app's check, which share one check
(:func:`rhddp.swimmer.divergence.check_divergence`).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from rhddp.controller import Control
from rhddp.interact import check_step
from rhddp.simulate import Divergence, FixedTargets, simulate
from rhddp.swimmer import Swimmer
from rhddp.swimmer.params import DivergenceBounds

EPS = 1e-9
BIG = DivergenceBounds(max_torque=1e9, max_angular_velocity=1e9, max_energy=1e9)
FIELD = {Divergence.TORQUE: "max_torque", Divergence.ANGULAR_VELOCITY: "max_angular_velocity",
         Divergence.ENERGY: "max_energy"}


class Constant:
    """A controller applying the same torques to every swimmer."""

    def __init__(self, u: torch.Tensor):
        self.u = u

    def __call__(self, z: torch.Tensor) -> Control:
        B = z.shape[0]
        return Control(u=self.u.expand(B, -1).clone(), index=torch.full((B,), -1))


@pytest.fixture(scope="module")
def case():
    """A 3-link swimmer, a spinning start, a torque, and what the check sees after one step."""
    sw = Swimmer(3)
    x0 = sw.straight_state(batch_shape=(1,))
    x0[:, sw.ANGVEL] = torch.tensor([1.5, -2.0, 3.0], dtype=sw.dtype)
    u = torch.tensor([[4.0, -7.0]], dtype=sw.dtype)
    x1 = sw.step(x0, u)
    seen = {Divergence.TORQUE: float(u.abs().max()),
            Divergence.ANGULAR_VELOCITY: float(x1[0, sw.ANGVEL].abs().max()),
            Divergence.ENERGY: float(sw.kinetic_energy(x1)[0])}
    return sw, x0, u, x1, seen


def _bounds(why: Divergence, value: float) -> DivergenceBounds:
    return dataclasses.replace(BIG, **{FIELD[why]: value})


def _simulate(sw, x0, u, bounds, steps=1):
    target = FixedTargets(sw.nose(x0)[0] + torch.tensor([5.0, 0.0], dtype=sw.dtype))
    return simulate(sw, Constant(u), x0, target, steps, bounds=bounds)


def _env_step(sw, x0, u, bounds):
    import gymnasium as gym

    import rhddp.envs  # noqa: F401  (registers rhddp/Swimmer-v0)

    env = gym.make("rhddp/Swimmer-v0", n_links=sw.n_links, max_torque=1e3, bounds=bounds)
    env.reset(seed=0, options={"state": x0[0].numpy(), "target": np.array([5.0, 0.0])})
    _, _, terminated, _, info = env.step(u[0].numpy())
    env.close()
    return terminated, Divergence(int(info["divergence_code"]))


@pytest.mark.parametrize("why", list(FIELD), ids=lambda w: w.name)
@pytest.mark.parametrize("side", ["below", "above"])
def test_each_bound_fires_just_past_its_threshold(case, why, side):
    sw, x0, u, x1, seen = case
    bound = seen[why] * (1 - EPS if side == "below" else 1 + EPS)
    bounds = _bounds(why, bound)
    expect = why if side == "below" else Divergence.NONE
    res = _simulate(sw, x0, u, bounds)
    assert Divergence(int(res.reason[0])) is expect
    assert int(res.diverged_step[0]) == (0 if side == "below" else -1)
    assert check_step(sw, u[0], x1[0], bounds) is expect
    terminated, code = _env_step(sw, x0, u, bounds)
    assert code is expect and terminated == (side == "below")


@pytest.mark.parametrize("why", [Divergence.ANGULAR_VELOCITY, Divergence.ENERGY],
                         ids=lambda w: w.name)
def test_velocity_and_energy_are_judged_after_the_step(why):
    """Zero torque: drag slows the start within the step. A bound between the start's value
    and the next state's does not stop the swimmer (checking the state before would)."""
    sw = Swimmer(3)
    x0 = sw.straight_state(batch_shape=(1,))
    x0[:, sw.ANGVEL] = torch.tensor([6.0, -6.0, 6.0], dtype=sw.dtype)
    u = torch.zeros(1, 2, dtype=sw.dtype)
    x1 = sw.step(x0, u)
    if why is Divergence.ANGULAR_VELOCITY:
        before, after = (float(x[0, sw.ANGVEL].abs().max()) for x in (x0, x1))
    else:
        before, after = (float(sw.kinetic_energy(x)[0]) for x in (x0, x1))
    assert after < before
    bounds = _bounds(why, 0.5 * (before + after))
    res = _simulate(sw, x0, u, bounds)
    assert Divergence(int(res.reason[0])) is Divergence.NONE
    assert check_step(sw, u[0], x1[0], bounds) is Divergence.NONE
    assert _env_step(sw, x0, u, bounds)[1] is Divergence.NONE


def test_a_divergence_is_recorded_at_the_step_it_happens():
    """Constant torque spins the swimmer up: with the bound at the angular velocity reached
    after step 3 (just below it), the swimmer is stopped at step 3, not before or after."""
    sw = Swimmer(3)
    x0 = sw.straight_state(batch_shape=(1,))
    u = torch.tensor([[3.0, -3.0]], dtype=sw.dtype)
    xs = [x0]
    for _ in range(6):
        xs.append(sw.step(xs[-1], u))
    w = [float(x[0, sw.ANGVEL].abs().max()) for x in xs[1:]]
    assert all(a < b for a, b in zip(w[:3], w[1:4], strict=True))  # still speeding up
    bounds = _bounds(Divergence.ANGULAR_VELOCITY, w[3] * (1 - EPS))
    res = _simulate(sw, x0, u, bounds, steps=6)
    assert Divergence(int(res.reason[0])) is Divergence.ANGULAR_VELOCITY
    assert int(res.diverged_step[0]) == 3
    assert bool(res.alive[0, 3]) and not bool(res.alive[0, 4:].any())


def test_a_non_finite_torque_outranks_every_bound(case):
    sw, x0, _, _, _ = case
    u = torch.tensor([[float("nan"), 1e6]], dtype=sw.dtype)
    res = _simulate(sw, x0, u, DivergenceBounds())
    assert Divergence(int(res.reason[0])) is Divergence.NON_FINITE
