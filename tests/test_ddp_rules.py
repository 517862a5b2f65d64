"""Each decision rule of :func:`rhddp.ddp.solve` decides an outcome on its own.

The stages are called directly on hand-built iteration states, so that exactly one rule
separates the right outcome from the wrong one: the ratio test of actual vs. expected
improvement, the choice of the highest acceptable reward, positivity and finiteness of a step,
the floating-point convergence floor, the Levenberg-Marquardt schedule and its limit, the
convergence test on an undamped model only. The expected improvement's ``mu |k|^2`` term is
checked against the exact improvement of a regularized step on a linear-quadratic problem,
where the quadratic model is exact.
"""

from __future__ import annotations

import math

import pytest
import torch

from rhddp.ddp import DDPSettings, DDPStatus, LinearQuadraticProblem, solve
from rhddp.ddp.backward import backward_sweep
from rhddp.ddp.forward import line_search, rollout
from rhddp.ddp.qmodel import DerivativeModel, final_value
from rhddp.ddp.solver import (
    Iterate,
    Steps,
    accept_or_reject,
    converged,
    decrease_regularization,
    increase_regularization,
    initial_iterate,
)

F64 = torch.float64
ALPHAS = torch.tensor([1.0, 0.5, 0.25], dtype=F64)


def _iterate(B: int = 1, N: int = 2, n: int = 1, m: int = 1, *, J: float = 0.0,
             mu: float = 0.0, delta: float = 1.0) -> Iterate:
    """An iteration state of B running problems with zero nominal and objective J."""
    z = torch.zeros
    return Iterate(
        X=z(B, N + 1, n, dtype=F64), U=z(B, N, m, dtype=F64), J=torch.full((B,), J, dtype=F64),
        code=z(B, dtype=torch.long), mu=torch.full((B,), mu, dtype=F64),
        delta=torch.full((B,), delta, dtype=F64), k=z(B, N, m, dtype=F64),
        K=z(B, N, m, n, dtype=F64), Vt=z(B, N + 1, 1 + n, 1 + n, dtype=F64),
        iterations=z(B, dtype=torch.long), dV_full=z(B, dtype=F64),
        stale=z(B, dtype=torch.bool),
    )


def _steps(Jh, expected, finite=None, N: int = 2) -> Steps:
    """Candidate steps whose rollouts are constant, ``a + 1`` for step size index ``a``, so
    the chosen step can be read off the new nominal."""
    Jh = torch.tensor([Jh], dtype=F64)
    A = Jh.shape[1]
    mark = torch.arange(1.0, A + 1, dtype=F64).view(1, A, 1, 1)
    return Steps(Xh=mark.expand(1, A, N + 1, 1).clone(), Uh=mark.expand(1, A, N, 1).clone(),
                 Jh=Jh, finite=(torch.ones_like(Jh, dtype=torch.bool) if finite is None
                                else torch.tensor([finite])),
                 expected=torch.tensor([expected], dtype=F64))


def _decide(steps: Steps, st: DDPSettings, *, J: float = 0.0, dV: float = 1.0,
            mu: float = 0.0) -> tuple[Iterate, torch.Tensor, torch.Tensor]:
    s = _iterate(J=J, mu=mu)
    search = torch.ones(1, dtype=torch.bool)
    accepted, alpha, _, _ = accept_or_reject(s, steps, search, torch.tensor([dV], dtype=F64),
                                             ALPHAS, st)
    return s, accepted, alpha


def test_the_ratio_test_rejects_a_step_with_too_little_of_its_expected_improvement():
    # alpha = 1 has the highest reward but only 10 % of its expected improvement;
    # alpha = 0.5 gets 89 %: with accept_ratio = 0.5 only the second is acceptable.
    steps = _steps([1.0, 0.8, 0.1], [10.0, 0.9, 0.2])
    s, accepted, alpha = _decide(steps, DDPSettings(accept_ratio=0.5))
    assert bool(accepted) and float(alpha) == 0.5
    assert float(s.U[0, 0, 0]) == 2.0 and float(s.J) == 0.8  # the second rollout


def test_the_acceptable_step_with_the_highest_reward_is_taken_not_the_largest_alpha():
    steps = _steps([0.5, 0.9, 0.1], [0.5, 0.9, 0.1])
    _, accepted, alpha = _decide(steps, DDPSettings())
    assert bool(accepted) and float(alpha) == 0.5


@pytest.mark.parametrize("case", ["worse", "no change", "non-finite"])
def test_a_step_that_does_not_improve_or_is_not_finite_is_rejected(case):
    Jh = {"worse": [-1e-3, -2e-3, -3e-3], "no change": [0.0, 0.0, 0.0],
          "non-finite": [5.0, 5.0, 5.0]}[case]
    finite = [False, False, False] if case == "non-finite" else None
    # a negative expected improvement would let dJ >= accept_ratio * expected pass alone
    steps = _steps(Jh, [-1.0, -1.0, -1.0], finite)
    s, accepted, alpha = _decide(steps, DDPSettings(), dV=1.0)
    assert not bool(accepted) and float(alpha) == 0.0
    assert float(s.J) == 0.0 and bool((s.U == 0).all())  # the nominal is kept
    assert float(s.mu) > 0.0  # a rejected step grows mu


def test_a_rejected_step_below_the_rounding_floor_of_the_objective_is_convergence():
    eps = torch.finfo(F64).eps
    J = -100.0
    bad = _steps([J - 1.0] * 3, [1.0] * 3)
    floor = 100.0 * eps * (1.0 + abs(J))
    s, accepted, _ = _decide(bad, DDPSettings(), J=J, dV=0.5 * floor)
    assert not bool(accepted) and s.code.item() != 0
    assert DDPStatus.CONVERGED is _status(s)
    s, _, _ = _decide(bad, DDPSettings(), J=J, dV=2.0 * floor)  # above the floor: mu grows
    assert s.code.item() == 0 and float(s.mu) > 0.0


def _status(s: Iterate) -> DDPStatus:
    from rhddp.ddp.solver import _CODES

    return _CODES[s.code.item()]


def test_the_levenberg_marquardt_schedule_accelerates_and_stops_at_mu_max():
    st = DDPSettings(mu_min=1e-6, mu_max=1e3, mu_growth=2.0, mu_shrink=0.5)
    s = _iterate(mu=0.0)
    yes = torch.ones(1, dtype=torch.bool)
    increase_regularization(s, yes, st)  # from 0: mu_min, delta = growth
    assert float(s.mu) == 1e-6 and float(s.delta) == 2.0
    increase_regularization(s, yes, st)  # delta = delta * growth (accelerates)
    assert float(s.delta) == 4.0 and float(s.mu) == pytest.approx(4e-6)
    increase_regularization(s, yes, st)
    assert float(s.delta) == 8.0 and float(s.mu) == pytest.approx(3.2e-5)
    decrease_regularization(s, yes, st)  # delta = min(shrink, delta * shrink)
    assert float(s.delta) == 0.5 and float(s.mu) == pytest.approx(1.6e-5)
    decrease_regularization(s, yes, st)
    assert float(s.delta) == 0.25 and float(s.mu) == pytest.approx(4e-6)
    decrease_regularization(s, yes, st)  # 1e-6 is not > mu_min: set to 0
    assert float(s.mu) == 0.0
    s = _iterate(mu=600.0, delta=1.0)
    increase_regularization(s, yes, st)  # 1200 > mu_max
    assert _status(s) is DDPStatus.REGULARIZATION_LIMIT
    s = _iterate(mu=400.0, delta=1.0)
    increase_regularization(s, yes, st)  # 800 <= mu_max: still running
    assert s.code.item() == 0 and float(s.mu) == 800.0


def test_a_mask_leaves_the_other_problems_alone():
    st = DDPSettings()
    s = _iterate(B=2, mu=1.0)
    increase_regularization(s, torch.tensor([True, False]), st)
    assert float(s.mu[0]) > 1.0 and float(s.mu[1]) == 1.0


class _Sweep:
    def __init__(self, dV1, dV2):
        self.dV1 = torch.tensor([dV1], dtype=F64)
        self.dV2 = torch.tensor([dV2], dtype=F64)


@pytest.mark.parametrize("mu, stops", [(0.0, True), (1e-6, True), (1e-3, False)])
def test_convergence_is_declared_only_on_an_undamped_model(mu, stops):
    st = DDPSettings(mu_min=1e-6, tol_expected=1e-10, tol_control=1e-6)
    s = _iterate(mu=mu)
    small = converged(s, _Sweep(1e-14, 0.0), st)
    assert bool(small)
    assert (_status(s) is DDPStatus.CONVERGED) == stops


@pytest.mark.parametrize("which", ["expected", "control"])
def test_either_convergence_test_alone_keeps_the_problem_running(which):
    st = DDPSettings(tol_expected=1e-10, tol_control=1e-6)
    s = _iterate()
    dV1 = 1e-6 if which == "expected" else 1e-14  # 1e-6 > 1e-10 (1 + |J|)
    if which == "control":
        s.k[0, 0, 0] = 1e-3  # > 1e-6 (1 + max|U|)
    small = converged(s, _Sweep(dV1, 0.0), st)
    assert not bool(small) and s.code.item() == 0


def _lq(n: int = 3, m: int = 2, seed: int = 0) -> LinearQuadraticProblem:
    g = torch.Generator().manual_seed(seed)
    A = torch.eye(n, dtype=F64) + 0.1 * torch.randn(n, n, generator=g, dtype=F64)
    Bm = torch.randn(n, m, generator=g, dtype=F64)
    M = torch.randn(n, n, generator=g, dtype=F64)
    return LinearQuadraticProblem(A, Bm, M @ M.T + torch.eye(n, dtype=F64),
                                  torch.eye(m, dtype=F64),
                                  q=torch.randn(n, generator=g, dtype=F64))


@pytest.mark.parametrize("mu", [0.0, 0.5, 5.0])
def test_expected_improvement_of_a_regularized_step_is_exact_on_a_quadratic_problem(mu):
    """dV(alpha) = alpha dV1 + alpha^2/2 dV2 with dV2 = mu |k|^2 - |y|^2 is the exact change
    of the objective of the regularized policy's rollout when the model is exact (LQ); without
    the mu |k|^2 term it is wrong for every mu > 0."""
    problem = _lq()
    B, N = 2, 6
    g = torch.Generator().manual_seed(1)
    x0 = torch.randn(B, 3, generator=g, dtype=F64)
    U = torch.randn(B, N, 2, generator=g, dtype=F64)
    X, J, _ = rollout(problem, x0, U)
    model = DerivativeModel(problem, X, U)
    mu_t = torch.full((B,), mu, dtype=F64)
    sweep = backward_sweep(model, final_value(problem, X[:, -1]), mu_t, 3)
    assert bool(sweep.ok.all())
    # exact for every alpha when mu = 0; for mu > 0 at the full step (the regularized gains'
    # cross terms K^T Q_uu k + Q_ux^T k no longer cancel, and they scale with alpha)
    alphas = torch.tensor([1.0, 0.3] if mu == 0 else [1.0], dtype=F64)
    _, _, Jh, _ = line_search(problem, X, U, sweep.k, sweep.K, alphas)
    torch.testing.assert_close(Jh - J[:, None], sweep.expected(alphas), rtol=1e-9, atol=1e-10)
    if mu > 0:  # the mu term matters here
        without = alphas * sweep.dV1[:, None] + 0.5 * alphas**2 * (
            sweep.dV2 - mu * (sweep.k**2).sum((1, 2)))[:, None]
        assert not torch.allclose(Jh - J[:, None], without, rtol=1e-6, atol=1e-8)


class _SineActuated:
    """x' = x + 0.3 sin(u): the model of a step overestimates large steps."""

    state_dim, action_dim = 1, 1

    def step(self, x, u):
        return x + 0.3 * torch.sin(u)

    def reward(self, x, u):
        return -(x**2).sum(-1) - 0.01 * (u**2).sum(-1)

    def final_reward(self, x):
        return -(x**2).sum(-1)


def test_a_high_accept_ratio_binds_in_a_whole_solve():
    """On a non-quadratic problem every accepted step meets the ratio, and the ratio is what
    made the solver take steps it would otherwise not: without it (accept_ratio = 0) accepted
    steps fall below the ratio."""
    x0 = torch.ones(1, 1, dtype=F64)
    U0 = torch.full((1, 5, 1), 0.1, dtype=F64)

    def accepted_ratios(accept_ratio):
        h = solve(_SineActuated(), x0, U0, DDPSettings(accept_ratio=accept_ratio,
                                                       max_iterations=50)).history
        acc = h.accepted[:, 0]
        assert bool(acc.any())
        return h.actual[acc, 0] / h.expected[acc, 0], h.alpha[acc, 0]

    ratio, alpha = accepted_ratios(0.9)
    assert bool((ratio >= 0.9 - 1e-12).all()), ratio
    assert bool((alpha < 1.0).any())
    loose, _ = accepted_ratios(0.0)
    assert bool((loose < 0.9).any()), loose


def test_initial_iterate_stops_a_non_finite_start():
    problem = _lq()
    x0 = torch.tensor([[0.0, 0.0, 0.0], [math.nan, 0.0, 0.0]], dtype=F64)
    s = initial_iterate(problem, x0, torch.zeros(2, 4, 2, dtype=F64), DDPSettings())
    assert s.code[0].item() == 0
    assert _status(_one(s, 1)) is DDPStatus.NON_FINITE


def _one(s: Iterate, i: int) -> Iterate:
    t = _iterate()
    t.code = s.code[i : i + 1]
    return t


def test_mu_fallback_is_the_least_mu_an_increase_goes_to():
    """``mu_fallback``: an increase of the regularization (a failed sweep, a rejected step)
    goes to ``max(schedule, mu_fallback)`` per problem; problems not in the mask keep theirs,
    and ``mu_max`` still stops a problem."""
    st = DDPSettings(mu_min=1e-6, mu_growth=2.0, mu_max=100.0)
    s = _iterate(B=3)
    s.mu_fallback = torch.tensor([0.0, 5.0, 500.0], dtype=F64)
    increase_regularization(s, torch.tensor([True, True, True]), st)
    assert s.mu.tolist() == [1e-6, 5.0, 500.0] and s.delta.tolist() == [2.0, 2.0, 2.0]
    assert [_status_of(s, b) for b in range(3)] == [None, None, DDPStatus.REGULARIZATION_LIMIT]
    s = _iterate(B=2, mu=0.5)
    s.mu_fallback = torch.tensor([3.0, 3.0], dtype=F64)
    increase_regularization(s, torch.tensor([False, True]), st)
    assert s.mu.tolist() == [0.5, 3.0]  # 0.5 * 2 = 1 < 3: the fallback


def _status_of(s: Iterate, b: int):
    code = int(s.code[b])
    return None if code == 0 else list(DDPStatus)[code - 1]


def test_solve_with_a_zero_fallback_is_the_solve_without():
    """A fallback of 0 never binds (``max(mu, 0) = mu``): the same solve bitwise; and every
    problem still starts at ``mu_init``."""
    lq = _lq()
    x0 = torch.randn(3, 3, generator=torch.Generator().manual_seed(1), dtype=F64)
    U0 = torch.zeros(3, 4, 2, dtype=F64)
    st = DDPSettings(max_iterations=3)
    a = solve(lq, x0, U0, st)
    b = solve(lq, x0, U0, st, mu_fallback=torch.zeros(3, dtype=F64))
    c = solve(lq, x0, U0, st, mu_fallback=torch.full((3,), 7.0, dtype=F64))
    assert torch.equal(a.U, b.U) and torch.equal(a.history.mu, b.history.mu)
    assert torch.equal(c.history.mu[0], torch.zeros(3, dtype=F64))  # starts undamped


@pytest.mark.parametrize("bad", [torch.tensor([0.1, 0.2]), torch.tensor([[0.1]]),
                                 torch.tensor([-1.0]), torch.tensor([float("nan")]), 0.5])
def test_bad_mu_fallback_is_refused(bad):
    lq = _lq()
    with pytest.raises(ValueError, match="mu_fallback"):
        solve(lq, torch.zeros(1, 3, dtype=F64), torch.zeros(1, 2, 2, dtype=F64),
              DDPSettings(max_iterations=1),
              mu_fallback=bad if not isinstance(bad, torch.Tensor) else bad.to(F64))
