"""Closed-loop simulation: per-swimmer divergence detection, target schedules, metrics."""

from __future__ import annotations

import math

import pytest
import torch

from rhddp.controller import Control
from rhddp.simulate import Divergence, FixedTargets, JumpingTargets, MovingTargets, simulate
from rhddp.swimmer import Swimmer
from rhddp.swimmer.divergence import check_divergence
from rhddp.swimmer.params import DivergenceBounds


class Scripted:
    """Swimmer 0: zero torque; 1: NaN from step 3; 2: huge torque from step 5; 3: a steady
    torque that spins the joints up past the angular-velocity bound."""

    def __init__(self, m):
        self.m, self.t = m, 0

    def __call__(self, z):
        u = torch.zeros(z.shape[0], self.m, dtype=z.dtype)
        if self.t >= 3:
            u[1] = math.nan
        if self.t >= 5:
            u[2] = 1e6
        u[3] = 20.0
        self.t += 1
        return Control(u=u, index=torch.zeros(z.shape[0], dtype=torch.long))


def test_divergence_is_detected_per_swimmer_and_others_go_on():
    sw = Swimmer(3)
    x0 = sw.straight_state(batch_shape=(4,))
    bounds = DivergenceBounds(max_torque=100.0, max_angular_velocity=5.0, max_energy=1e6)
    res = simulate(sw, Scripted(2), x0, FixedTargets(torch.tensor([-3.0, 0.0],
                   dtype=torch.float64)), 40, bounds=bounds)
    reasons = [Divergence(int(r)) for r in res.reason]
    assert reasons[:3] == [Divergence.NONE, Divergence.NON_FINITE, Divergence.TORQUE]
    assert reasons[3] == Divergence.ANGULAR_VELOCITY
    assert res.diverged_step[:3].tolist() == [-1, 3, 5]
    assert res.alive[0].all() and res.alive[1, :3].all() and not res.alive[1, 3:].any()
    assert bool(torch.isfinite(res.states).all()), "frozen states must stay finite"
    # swimmer 0 at rest with zero torque stays put
    torch.testing.assert_close(res.states[0, -1], x0[0])
    m = res.metrics()
    assert m["diverged"].tolist() == [False, True, True, True]
    assert math.isnan(m["diverged_time"][0]) and m["diverged_time"][1] == pytest.approx(0.15)
    assert res.reasons()[1] == "non-finite state or torque"


def test_the_divergence_check_takes_the_first_failing_rule():
    """check_divergence (shared by simulate, the envs and the interaction app): rules 1-5 in
    order of precedence, row by row; without a next state only the torque rules."""
    sw = Swimmer(3)
    b = DivergenceBounds(max_torque=10.0, max_angular_velocity=5.0, max_energy=50.0)
    x = sw.straight_state(batch_shape=(7,))
    u = torch.zeros(7, 2, dtype=torch.float64)
    u[1, 0], u[2, 1] = math.inf, -11.0          # non-finite torque; torque bound
    u[3, 0], x[3, 0] = math.nan, math.nan       # both non-finite: one code
    x[4, 1] = math.nan                          # non-finite state
    x[5, sw.ANGVEL] = torch.tensor([0.0, -6.0, 0.0], dtype=torch.float64)
    x[6, sw.VEL] = 20.0                         # energy only
    x[2, sw.ANGVEL] = 9.0                       # torque rule comes first
    N, F, T, W, E = (int(v) for v in Divergence)
    assert check_divergence(sw, u, x, b).tolist() == [N, F, T, F, F, W, E]
    assert check_divergence(sw, u, None, b).tolist() == [N, F, T, F, N, N, N]
    assert int(check_divergence(sw, u[5], x[5], b)) == W  # unbatched
    assert check_divergence(sw, u[:1], x[:1]).tolist() == [N]  # default bounds


def test_jumping_targets_are_seeded_and_relative_to_the_swimmer():
    sw = Swimmer(3)
    x = sw.straight_state(batch_shape=(5,))
    nose = sw.nose(x)
    init = torch.tensor([-5.0, 0.0], dtype=torch.float64)
    a = JumpingTargets(init, (2,), batch=5, seed=7, radius=(2.0, 3.0), angle=0.1)
    b = JumpingTargets(init, (2,), batch=5, seed=7, radius=(2.0, 3.0), angle=0.1)
    ta = [a(t, x, nose) for t in range(4)]
    tb = [b(t, x, nose) for t in range(4)]
    for u, v in zip(ta, tb, strict=True):
        assert torch.equal(u, v)
    assert torch.equal(ta[0], init.expand(5, 2)) and torch.equal(ta[1], ta[0])
    r = torch.linalg.vector_norm(ta[2] - nose, dim=-1)
    assert bool(((r >= 2.0) & (r <= 3.0)).all())
    # angle 0.1 around "behind": the nose points along −x, so behind is +x
    assert bool((ta[2][:, 0] > nose[:, 0]).all())
    assert torch.equal(ta[3], ta[2])
    assert a.change_steps() == [0, 2]


def test_moving_targets_move_at_the_given_speed():
    sw = Swimmer(3)
    x = sw.straight_state(batch_shape=(1,))
    mt = MovingTargets(torch.zeros(2, dtype=torch.float64), radius=2.0, speed=0.2, dt=sw.dt)
    p0, p1 = mt(0, x, sw.nose(x)), mt(1, x, sw.nose(x))
    assert torch.linalg.vector_norm(p1 - p0).item() == pytest.approx(0.2 * sw.dt, rel=1e-3)


def test_time_to_target_counts_from_the_last_change():
    sw = Swimmer(3)
    x0 = sw.straight_state(batch_shape=(1,))
    nose = sw.nose(x0)

    class Zero:
        def __call__(self, z):
            return Control(u=torch.zeros(1, 2, dtype=z.dtype), index=torch.zeros(1).long())

    # the target sits on the nose after a jump at step 4 (radius 0): reached right away
    jt = JumpingTargets(nose[0] + 10, (4,), batch=1, seed=0, radius=(0.0, 0.0))
    res = simulate(sw, Zero(), x0, jt, 10)
    m = res.metrics(reach_radius=0.3)
    assert m["time_to_target"].item() == pytest.approx(1 * sw.dt)
    assert m["final_distance"].item() == pytest.approx(0.0, abs=1e-12)


def test_bad_arguments():
    sw = Swimmer(3)
    with pytest.raises(ValueError, match="steps"):
        simulate(sw, None, sw.straight_state(batch_shape=(1,)), None, -1)
    with pytest.raises(ValueError, match="x0 must have shape"):
        simulate(sw, None, sw.straight_state(), None, 1)
