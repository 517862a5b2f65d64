"""Tests written for mutants of rhddp/swimmer/divergence.py and rhddp/simulate.py that the
other tests let live (docs/testing.md, "Mutation testing").

The divergence rules (docs/design.md §5, :func:`rhddp.swimmer.divergence.check_divergence`):
a bound is *exceeded* (``>``, a value equal to it is not a divergence), every torque and
every link's angular velocity counts, and rows are judged independently.
"""

from __future__ import annotations

import math
import re

import pytest
import torch

from rhddp.controller import Control
from rhddp.simulate import (
    Divergence,
    FixedTargets,
    JumpingTargets,
    MovingTargets,
    SimulationResult,
    simulate,
)
from rhddp.swimmer import Swimmer
from rhddp.swimmer.divergence import check_divergence
from rhddp.swimmer.params import DivergenceBounds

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


# ---------------------------------------------------------------- simulate.py


class _Push:
    """Torques ``u`` (in ``dtype``) for every swimmer; swimmer 1's grow tenfold each step."""

    def __init__(self, u, dtype=torch.float64):
        self.u, self.dtype, self.t = u, dtype, 0

    def __call__(self, z):
        u = self.u.expand(z.shape[0], -1).clone()
        u[1:] *= 10.0**self.t
        self.t += 1
        return Control(u=u.to(self.dtype), index=torch.arange(z.shape[0]))


def test_the_records_of_a_simulation():
    """Shapes ``(B, T+1, n)`` / ``(B, T, ...)``, the start recorded at step 0, the targets
    recorded at every step even once every swimmer has stopped, and a stopped swimmer's
    index -1 from its divergence on."""
    sw = Swimmer(3)
    x0 = sw.straight_state(batch_shape=(2,))
    x0[:, 0] = torch.tensor([1.0, -2.0], dtype=sw.dtype)
    target = FixedTargets(torch.tensor([4.0, 1.0], dtype=sw.dtype))
    b = DivergenceBounds(max_torque=50.0, max_angular_velocity=BIG, max_energy=BIG)
    res = simulate(sw, _Push(torch.tensor([[0.5, -0.5]], dtype=sw.dtype)), x0, target, 4,
                   bounds=b)
    assert res.states.shape == (2, 5, sw.state_dim) and res.noses.shape == (2, 5, 2)
    assert res.actions.shape == (2, 4, 2) and res.rewards.shape == res.index.shape == (2, 4)
    assert torch.equal(res.states[:, 0], x0) and torch.equal(res.noses[:, 0], sw.nose(x0))
    assert res.reason.tolist() == [Divergence.NONE, Divergence.TORQUE]  # 0.5 * 10^2 = 50 is not
    assert res.diverged_step.tolist() == [-1, 3]                         # past 50; 500 at step 3
    assert res.index.tolist() == [[0, 0, 0, 0], [1, 1, 1, -1]]
    assert bool((res.targets == torch.tensor([4.0, 1.0], dtype=sw.dtype)).all())
    res = simulate(sw, _Push(torch.tensor([[1e9, 0.0]], dtype=sw.dtype)), x0, target, 3,
                   bounds=b)  # both stop at step 0
    assert not bool(res.alive.any())
    assert bool((res.targets == torch.tensor([4.0, 1.0], dtype=sw.dtype)).all())


def test_zero_steps_and_a_misnamed_start():
    sw = Swimmer(3)
    x0 = sw.straight_state(batch_shape=(2,))
    target = FixedTargets(torch.zeros(2, dtype=sw.dtype))
    res = simulate(sw, _Push(torch.zeros(1, 2, dtype=sw.dtype)), x0, target, 0)
    assert res.states.shape == (2, 1, sw.state_dim) and res.actions.shape == (2, 0, 2)
    with pytest.raises(ValueError, match=r"\bx0\b"):
        simulate(sw, _Push(torch.zeros(1, 2, dtype=sw.dtype)), x0[:, :-1], target, 1)


def test_torques_and_targets_of_another_dtype_are_cast_to_the_swimmers():
    """A float32 controller and float32 targets drive a float64 swimmer as their float64
    values would."""
    sw = Swimmer(3)
    x0 = sw.straight_state(batch_shape=(2,))
    u = torch.tensor([[0.25, -0.5]])

    class F32Targets:
        def __call__(self, t, x, nose):
            return torch.tensor([[3.0, 1.0]], dtype=torch.float32).expand(x.shape[0], 2)

    got = simulate(sw, _Push(u, torch.float32), x0, F32Targets(), 3)
    ref = simulate(sw, _Push(u.double()), x0, FixedTargets(torch.tensor([3.0, 1.0],
                                                                        dtype=sw.dtype)), 3)
    for name in ("states", "actions", "rewards", "targets"):
        a, b = getattr(got, name), getattr(ref, name)
        assert a.dtype == torch.float64 and torch.equal(a, b), name


def test_target_schedules_in_the_swimmers_dtype_and_their_change_steps():
    sw = Swimmer(3, dtype=torch.float32)
    x = sw.straight_state(batch_shape=(3,))
    nose = sw.nose(x)
    fixed = FixedTargets(torch.tensor([1.0, 2.0], dtype=torch.float64))
    moving = MovingTargets(torch.tensor([1.0, -1.0], dtype=torch.float64), radius=2.0,
                           speed=0.5, dt=0.1)
    jumping = JumpingTargets(torch.tensor([0.0, 1.0], dtype=torch.float64), (2,), batch=3)
    for schedule in (fixed, moving, jumping):
        for t in range(3):
            out = schedule(t, x, nose)
            assert out.dtype == torch.float32 and out.shape == (3, 2), (schedule, t)
    assert fixed.change_steps() == [0] and moving.change_steps() == [0]
    assert jumping.change_steps() == [0, 2]


def test_a_moving_target_goes_round_its_circle_at_its_speed():
    """``centre + radius (cos ωt, sin ωt)`` with ``ω t = speed / radius · t dt``."""
    sw = Swimmer(3)
    x = sw.straight_state(batch_shape=(2,))
    moving = MovingTargets(torch.tensor([1.0, -1.0], dtype=sw.dtype), radius=2.0, speed=0.5,
                           dt=0.1)
    for t in (0, 1, 7):
        w = 0.5 / 2.0 * t * 0.1
        expected = torch.tensor([1.0 + 2.0 * math.cos(w), -1.0 + 2.0 * math.sin(w)],
                                dtype=sw.dtype)
        torch.testing.assert_close(moving(t, x, sw.nose(x)), expected.expand(2, 2),
                                   rtol=0, atol=1e-15)


def test_jumping_targets_follow_their_seeded_draws_and_restart_with_the_episode():
    """JumpingTargets' docstring: at each jump the target is ``r`` from the nose at ``φ`` from
    link 1's direction ``θ_1`` (the direction opposite the nose's heading), with
    ``r ~ U(radius)`` then ``φ ~ U(−angle, angle)`` drawn in float64 from ``seed`` at
    construction; a new episode (t = 0) starts from the initial target again."""
    sw = Swimmer(3)
    x = sw.straight_state(batch_shape=(2,))
    x[:, sw.ANG] = torch.tensor([[0.3, 1.1, -0.4], [-2.0, 0.5, 0.9]], dtype=sw.dtype)  # bent
    nose = sw.nose(x)
    initial = torch.tensor([5.0, 5.0], dtype=sw.dtype)
    s = JumpingTargets(initial, (1, 3), batch=2, seed=11, radius=(2.0, 5.0), angle=0.5)
    g = torch.Generator().manual_seed(11)
    r = torch.empty(2, 2, dtype=torch.float64).uniform_(2.0, 5.0, generator=g)
    phi = torch.empty(2, 2, dtype=torch.float64).uniform_(-0.5, 0.5, generator=g)
    assert bool((phi > 0).any() and (phi < 0).any())
    assert torch.equal(s(0, x, nose), initial.expand(2, 2))
    for t, j in ((1, 0), (3, 1)):
        heading = x[:, 2] + phi[:, j]
        expected = nose + r[:, j, None] * torch.stack((heading.cos(), heading.sin()), -1)
        torch.testing.assert_close(s(t, x, nose), expected, rtol=0, atol=1e-15)
    assert torch.equal(s(0, x, nose), initial.expand(2, 2))  # the next episode


def _result(B=2, T=4, d=3, **kw) -> SimulationResult:
    n = 4 + 2 * d
    base = dict(states=torch.zeros(B, T + 1, n, dtype=torch.float64),
                internal=torch.zeros(B, T, 2 * d + 3, dtype=torch.float64),
                actions=torch.zeros(B, T, d - 1, dtype=torch.float64),
                rewards=torch.zeros(B, T, dtype=torch.float64),
                targets=torch.zeros(B, T, 2, dtype=torch.float64),
                index=torch.zeros(B, T, dtype=torch.long),
                alive=torch.ones(B, T, dtype=torch.bool),
                reason=torch.zeros(B, dtype=torch.long),
                diverged_step=torch.full((B,), -1, dtype=torch.long),
                noses=torch.zeros(B, T + 1, 2, dtype=torch.float64), dt=0.25, change_steps=[0])
    base.update(kw)
    return SimulationResult(**base)


def test_the_metrics_of_a_hand_made_episode():
    """Swimmer 0 reaches the target (distance exactly 0.3, the default radius, counts) at
    step 2 after the last change at step 1 and ends at the CoM velocity (3, 4); swimmer 1
    diverges at step 0 (time 0, not "never"), its rewards after that do not count."""
    d, T = 3, 4
    states = torch.zeros(2, T + 1, 4 + 2 * d, dtype=torch.float64)
    states[0, -1, 2 + d : 4 + d] = torch.tensor([3.0, 4.0])
    states[0, -1, 4 + d :] = 12.0  # angular velocities: not part of the CoM speed
    states[1, -2, 2 + d : 4 + d] = 7.0  # not the last state
    noses = torch.zeros(2, T + 1, 2, dtype=torch.float64)
    targets = torch.zeros(2, T, 2, dtype=torch.float64)
    targets[0, :, 0] = torch.tensor([0.1, 1.0, 0.9, 0.3], dtype=torch.float64)
    targets[1, :, 0] = 2.0
    targets[0, 0, 0] = 0.1  # within, but before the last change: not counted
    alive = torch.ones(2, T, dtype=torch.bool)
    alive[1] = torch.tensor([True, False, False, False])
    rewards = torch.tensor([[-1.0, -2.0, -3.0, -4.0], [-5.0, -6.0, -7.0, -8.0]],
                           dtype=torch.float64)
    res = _result(states=states, noses=noses, targets=targets, alive=alive, rewards=rewards,
                  reason=torch.tensor([0, int(Divergence.TORQUE)]),
                  diverged_step=torch.tensor([-1, 0]), change_steps=[0, 1, 9])
    m = res.metrics()
    assert m["final_distance"].tolist() == [0.3, 2.0]
    assert m["final_speed"].tolist() == [5.0, 0.0]
    assert m["time_to_target"][0] == 3 * 0.25 and math.isnan(m["time_to_target"][1])
    assert m["total_reward"].tolist() == [-10.0, -5.0]
    assert m["diverged"].tolist() == [False, True]
    assert math.isnan(m["diverged_time"][0]) and m["diverged_time"][1] == 0.0
    assert m["time_to_target"][0] == res.metrics(reach_radius=0.3)["time_to_target"][0]
    assert math.isnan(res.metrics(reach_radius=0.29)["time_to_target"][0])


def test_metrics_of_an_episode_without_steps():
    """``simulate(..., 0)`` is allowed; its metrics are NaN distances and times, zero rewards
    (this used to fail: ``argmax`` of an empty reach record)."""
    m = _result(T=0).metrics()
    assert m["final_distance"].shape == (2,) and bool(m["final_distance"].isnan().all())
    assert bool(m["time_to_target"].isnan().all()) and m["total_reward"].tolist() == [0.0, 0.0]


@pytest.mark.parametrize("progress, shown", [(True, True), (False, False), (None, False)])
def test_the_progress_bar_shows_when_asked_and_never_stays(capsys, progress, shown):
    """``progress=True``: a "simulate" bar on stderr, cleared at the end (``leave=False``: the
    output ends in a carriage return, not a finished bar's newline); False: none; None: only
    on a terminal (pytest's captured stderr is none). The default is False."""
    sw = Swimmer(3)
    x0 = sw.straight_state(batch_shape=(1,))
    target = FixedTargets(torch.zeros(2, dtype=sw.dtype))
    simulate(sw, _Push(torch.zeros(1, 2, dtype=sw.dtype)), x0, target, 2, progress=progress)
    err = capsys.readouterr().err
    assert bool(re.search(r"(?<![A-Za-z])simulate: ", err)) is shown, err
    if shown:
        assert err.endswith("\r") and not err.endswith("\n"), repr(err[-40:])
    simulate(sw, _Push(torch.zeros(1, 2, dtype=sw.dtype)), x0, target, 2)
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("T, change_steps, reached", [
    (4, [], True), (4, [0, 4], True), (1, [0, 1], True), (4, [0, 2], False)])
def test_time_to_target_counts_from_the_last_change_before_the_end(T, change_steps, reached):
    """The clock starts at the latest change step before the episode's end (0 without any): a
    change at or after the last step does not restart it. The target is within reach after
    step 0 only: reached one step after a start at 0, never after a start at 2."""
    targets = torch.full((2, T, 2), 5.0, dtype=torch.float64)
    targets[:, 0] = 0.0
    m = _result(T=T, targets=targets, change_steps=change_steps).metrics()
    if reached:
        assert m["time_to_target"].tolist() == [0.25, 0.25]
    else:
        assert bool(m["time_to_target"].isnan().all())


def test_the_recorded_rewards_internal_states_and_indices():
    """Rewards are eq. (8) of each step's state, torque and target with the given weights,
    the internal states are those of ``to_internal``, a controller without library indices
    leaves them -1, and a schedule without ``change_steps`` changes at step 0 only."""
    from rhddp.swimmer.coordinates import to_internal
    from rhddp.swimmer.reward import swimmer_reward

    sw = Swimmer(3)
    x0 = sw.straight_state(batch_shape=(2,))

    class NoIndex:
        def __call__(self, z):
            return Control(u=torch.full((z.shape[0], 2), 0.75, dtype=z.dtype),
                           index=torch.empty(0, dtype=torch.long))

    class Plain:  # no change_steps
        def __call__(self, t, x, nose):
            return torch.tensor([[2.0, 1.0]], dtype=x.dtype).expand(x.shape[0], 2)

    res = simulate(sw, NoIndex(), x0, Plain(), 3, cx=0.7, cu=0.3)
    assert res.change_steps == [0] and bool((res.index == -1).all())
    for t in range(3):
        x, u, tg = res.states[:, t], res.actions[:, t], res.targets[:, t]
        torch.testing.assert_close(res.rewards[:, t], swimmer_reward(sw, x, u, tg, 0.7, 0.3),
                                   rtol=1e-14, atol=0)
        torch.testing.assert_close(res.internal[:, t], to_internal(sw, x, tg), rtol=1e-14,
                                   atol=1e-15)


def test_the_torque_check_uses_the_given_bounds():
    """A torque of 150 N m is within a bound of 1000 (the default bound is 100)."""
    sw = Swimmer(3)
    x0 = sw.straight_state(batch_shape=(1,))
    b = DivergenceBounds(max_torque=1e3, max_angular_velocity=BIG, max_energy=BIG)
    res = simulate(sw, _Push(torch.tensor([[150.0, 0.0]], dtype=sw.dtype)), x0,
                   FixedTargets(torch.zeros(2, dtype=sw.dtype)), 1, bounds=b)
    assert res.reason.tolist() == [Divergence.NONE]


def test_targets_are_cast_to_the_swimmers_dtype_before_use():
    """A float64 schedule driving a float32 swimmer acts as its float32 values: 0.1 is not
    a float32, so using it uncast would give other internal states and rewards."""
    sw = Swimmer(3, dtype=torch.float32)
    x0 = sw.straight_state(batch_shape=(1,))

    class F64Targets:
        def __init__(self, dtype):
            self.dtype = dtype

        def __call__(self, t, x, nose):
            return torch.tensor([[0.1, 3.3]], dtype=torch.float64).to(self.dtype)

    u = torch.tensor([[0.25, -0.5]])
    got = simulate(sw, _Push(u, torch.float32), x0, F64Targets(torch.float64), 2)
    ref = simulate(sw, _Push(u, torch.float32), x0, F64Targets(torch.float32), 2)
    for name in ("internal", "rewards", "targets", "states"):
        a, b = getattr(got, name), getattr(ref, name)
        assert a.dtype == torch.float32 and torch.equal(a, b), name
