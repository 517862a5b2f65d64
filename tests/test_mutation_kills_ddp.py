"""Tests written for mutants of rhddp/ddp/solver.py, backward.py and forward.py that the other
tests let live (docs/testing.md, "Mutation testing").

Each rule of :func:`rhddp.ddp.solve`'s docstring at its threshold: the values below are
powers of two (exact in floating point), so "at the threshold" is exact and the rule's
``<=`` / ``<`` / ``>`` is what decides. Thresholds written here from the docstring
(``dV <= tol_expected (1 + |J|)``, ``max|k| <= tol_control (1 + max|U|)``,
``dV <= 100 eps (1 + |J|)``, ``mu > mu_max`` stops, ``mu`` below ``mu_min`` becomes 0).
"""

from __future__ import annotations

import pytest
import torch
from test_ddp_rules import ALPHAS, F64, _decide, _iterate, _lq, _status, _steps, _Sweep

from rhddp.ddp import DDPSettings, DDPStatus, solve
from rhddp.ddp.backward import backward_sweep
from rhddp.ddp.forward import line_search, rollout
from rhddp.ddp.qmodel import DerivativeModel, final_value
from rhddp.ddp.solver import (
    Steps,
    accept_or_reject,
    converged,
    decrease_regularization,
    increase_regularization,
)

TOL = 2.0**-10


def _converged(dV1, dV2, *, J=0.0, k=0.0, U=0.0, mu=0.0):
    """``converged`` on one problem: (small, stopped as CONVERGED)."""
    st = DDPSettings(tol_expected=TOL, tol_control=TOL, mu_min=2.0**-20)
    s = _iterate(J=J, mu=mu)
    s.k[0, 0, 0], s.U[0, 1, 0] = k, U
    small = bool(converged(s, _Sweep(dV1, dV2), st))
    return small, _status(s) is DDPStatus.CONVERGED


@pytest.mark.parametrize("J", [0.0, -3.0])
def test_the_expected_improvement_test_is_at_most_tol_times_one_plus_abs_j(J):
    limit = TOL * (1.0 + abs(J))
    assert _converged(limit, 0.0, J=J) == (True, True)  # equal: converged
    assert _converged(limit * (1 + 2.0**-20), 0.0, J=J) == (False, False)
    assert _converged(0.75 * limit, 0.0, J=J) == (True, True)


@pytest.mark.parametrize("dV1, dV2", [(0.5, 1.0), (2.0, -2.0)])
def test_the_expected_improvement_is_dv1_plus_half_dv2(dV1, dV2):
    """dV = dV1 + dV2 / 2 exactly at the limit (in units of TOL) converges; a sum with another
    weight or sign on dV2 lands on the other side of it."""
    assert _converged(dV1 * TOL, dV2 * TOL) == (True, True)
    assert _converged((dV1 + 2.0**-20) * TOL, dV2 * TOL) == (False, False)


@pytest.mark.parametrize("U", [0.0, 3.0])
def test_the_control_test_is_at_most_tol_times_one_plus_max_abs_u(U):
    limit = TOL * (1.0 + U)
    assert _converged(0.0, 0.0, k=limit, U=U) == (True, True)
    assert _converged(0.0, 0.0, k=-limit, U=-U) == (True, True)  # magnitudes
    assert _converged(0.0, 0.0, k=limit * (1 + 2.0**-20), U=U) == (False, False)
    assert _converged(0.0, 0.0, k=0.75 * limit, U=U) == (True, True)


def test_mu_equal_to_mu_max_is_not_past_it():
    st = DDPSettings(mu_min=2.0**-20, mu_max=2.0**10, mu_growth=2.0, mu_shrink=0.5)
    s = _iterate(mu=2.0**9, delta=1.0)
    increase_regularization(s, torch.ones(1, dtype=torch.bool), st)
    assert float(s.mu) == 2.0**10 and s.code.item() == 0  # at mu_max: still running
    increase_regularization(s, torch.ones(1, dtype=torch.bool), st)
    assert _status(s) is DDPStatus.REGULARIZATION_LIMIT


def test_mu_shrunk_to_exactly_mu_min_becomes_zero():
    st = DDPSettings(mu_min=2.0**-10, mu_growth=2.0, mu_shrink=0.25)
    yes = torch.ones(1, dtype=torch.bool)
    s = _iterate(mu=2.0**-8, delta=1.0)
    decrease_regularization(s, yes, st)  # 2^-8 * 0.25 = mu_min: not above it
    assert float(s.mu) == 0.0 and float(s.delta) == 0.25
    s = _iterate(mu=2.0**-7, delta=1.0)
    decrease_regularization(s, yes, st)
    assert float(s.mu) == 2.0**-9


def test_a_step_with_exactly_accept_ratio_of_its_expected_improvement_is_accepted():
    steps = _steps([0.5, 0.25, 0.125], [2.0, 1.0, 0.5])
    _, accepted, alpha = _decide(steps, DDPSettings(accept_ratio=0.25))
    assert bool(accepted) and float(alpha) == 1.0
    steps = _steps([0.5, 0.25, 0.125], [4.0, 4.0, 4.0])  # each below a quarter
    _, accepted, _ = _decide(steps, DDPSettings(accept_ratio=0.25))
    assert not bool(accepted)


@pytest.mark.parametrize("J", [0.0, -100.0])
def test_the_rounding_floor_is_100_eps_times_one_plus_abs_j(J):
    """A rejected step: with dV at the floor the problem converges, just above it mu grows."""
    eps = torch.finfo(F64).eps
    floor = 100.0 * eps * (1.0 + abs(J))
    bad = _steps([J - 1.0] * 3, [1.0] * 3)
    s, accepted, _ = _decide(bad, DDPSettings(), J=J, dV=floor)
    assert not bool(accepted) and _status(s) is DDPStatus.CONVERGED
    s, _, _ = _decide(bad, DDPSettings(), J=J, dV=floor * (1 + 1e-3))
    assert s.code.item() == 0 and float(s.mu) > 0.0


def test_each_problem_takes_its_own_best_step():
    """Two problems decided together: each takes the acceptable step of its highest reward
    (alpha 0.5 for the first, 0.25 for the second), and the other's choice does not leak."""
    s = _iterate(B=2)
    A, N = 3, 2
    mark = torch.arange(1.0, A + 1, dtype=F64).view(1, A, 1, 1).expand(2, A, N + 1, 1)
    Jh = torch.tensor([[0.5, 0.9, 0.1], [0.2, 0.3, 0.8]], dtype=F64)
    steps = Steps(Xh=mark.clone(), Uh=mark[:, :, :N].clone(), Jh=Jh,
                  finite=torch.ones(2, A, dtype=torch.bool), expected=Jh.clone())
    search = torch.ones(2, dtype=torch.bool)
    accepted, alpha, actual, _ = accept_or_reject(s, steps, search, torch.ones(2, dtype=F64),
                                                  ALPHAS, DDPSettings())
    assert accepted.tolist() == [True, True] and alpha.tolist() == [0.5, 0.25]
    assert s.U[:, 0, 0].tolist() == [2.0, 3.0] and s.J.tolist() == [0.9, 0.8]
    assert actual.tolist() == [0.9, 0.8]


# ---------------------------------------------------------------- forward.py (line search)
class _Idle:
    """x' = x (the action does nothing); reward -(x_0)^2 ignores x_1 and u: a non-finite
    action or second state component leaves the reward finite."""

    state_dim, action_dim = 2, 1

    def __init__(self, blow_up: bool = False):
        self.blow_up = blow_up

    def step(self, x, u):
        if not self.blow_up:
            return x.clone()
        return torch.stack((x[..., 0], x[..., 1] * 1e300 + 1e300), -1)  # x_1 overflows

    def reward(self, x, u):
        return -x[..., 0] ** 2

    def final_reward(self, x):
        return -x[..., 0] ** 2


def test_a_rollout_is_finite_only_if_states_actions_and_reward_all_are():
    """The trajectory *and* its reward must be finite (forward.py): a NaN action that the
    dynamics and reward ignore, or a state component the reward ignores overflowing, both
    leave J finite and still mark the rollout non-finite."""

    x0 = torch.tensor([[0.5, 1.0]], dtype=F64)
    U = torch.zeros(1, 3, 1, dtype=F64)
    _, J, finite = rollout(_Idle(), x0, U)
    assert bool(finite) and bool(torch.isfinite(J))
    U[0, 1, 0] = float("nan")
    X, J, finite = rollout(_Idle(), x0, U)
    assert bool(torch.isfinite(X).all()) and bool(torch.isfinite(J)) and not bool(finite)
    X, J, finite = rollout(_Idle(blow_up=True), x0, torch.zeros(1, 3, 1, dtype=F64))
    assert not bool(torch.isfinite(X).all()) and bool(torch.isfinite(J)) and not bool(finite)


class _HookedLQ:
    """A linear problem with a :class:`~rhddp.ddp.problem.PolicyRollout` hook that records its
    arguments and returns marked rollouts (every entry 7), or declines (None)."""

    state_dim, action_dim = 1, 1

    def __init__(self, accept: bool):
        self.accept, self.calls = accept, []

    def step(self, x, u):
        return x + u

    def reward(self, x, u):
        return -(x**2).sum(-1) - (u**2).sum(-1)

    def final_reward(self, x):
        return -(x**2).sum(-1)

    def policy_rollout(self, X, U_ff, K):
        self.calls.append((X, U_ff, K))
        if not self.accept:
            return None
        B, A, N, m = U_ff.shape
        return (torch.full((B, A, N + 1, X.shape[-1]), 7.0, dtype=X.dtype),
                torch.full((B, A, N, m), 7.0, dtype=X.dtype))


@pytest.mark.parametrize("accept", [True, False])
def test_the_line_search_uses_the_problems_rollout_hook(accept):
    """A problem's own rollouts are used when it offers them (docs: PolicyRollout); it gets
    the nominal, the feed-forward controls ``U + alpha k`` and the gains; when it declines
    the torch rollout ``u = U + alpha k + K (x^ - x)`` runs."""
    p = _HookedLQ(accept)
    X = torch.tensor([[[1.0], [2.0], [3.0]]], dtype=F64)
    U = torch.tensor([[[1.0], [1.0]]], dtype=F64)
    k = torch.tensor([[[-0.5], [0.25]]], dtype=F64)
    K = torch.tensor([[[[-1.0]], [[-0.5]]]], dtype=F64)
    alphas = torch.tensor([1.0, 0.5], dtype=F64)
    Xh, Uh, J, finite = line_search(p, X, U, k, K, alphas)
    (gx, gU, gK), = p.calls
    assert torch.equal(gx, X) and torch.equal(gK, K)
    assert torch.equal(gU, torch.tensor([[[[0.5], [1.25]], [[0.75], [1.125]]]], dtype=F64))
    if accept:
        assert bool((Xh == 7.0).all()) and bool((Uh == 7.0).all())
        assert J.tolist() == [[-3 * 49.0 - 2 * 49.0] * 2]
    else:  # x^0 = 1, u^0 = U_ff^0 (x^0 = x_0), x^1 = 1 + u^0; u^1 = U_ff^1 - 0.5 (x^1 - 2)
        u1 = [1.25 - 0.5 * (1.5 - 2.0), 1.125 - 0.5 * (1.75 - 2.0)]
        assert Uh[0, :, 0, 0].tolist() == [0.5, 0.75] and Uh[0, :, 1, 0].tolist() == u1
        assert Xh[0, :, 2, 0].tolist() == [1.5 + u1[0], 1.75 + u1[1]]
    assert bool(finite.all())


# ---------------------------------------------------------------- backward.py
class _Fused:
    """A model with the :class:`~rhddp.ddp.backward.FusedSweep` capability whose compiled
    sweep is a marked result (info says which factorizations failed) and whose per-step
    terms must not be asked for."""

    def __init__(self, info):
        self.info = torch.tensor(info)
        self.r = torch.zeros(len(info), 1, dtype=F64)

    def fused_sweep(self, Vt_N, mu):
        B = Vt_N.shape[0]
        W = torch.full((B, 1, 1, 2), 0.5, dtype=F64)
        return W, torch.zeros(B, 2, 2, 2, dtype=F64), torch.full((B, 1, 1), 2.0, dtype=F64), \
            self.info

    def q_tilde(self, k, Vt):
        raise AssertionError("the torch sweep ran although the model has a fused sweep")


def test_a_model_with_a_fused_sweep_gets_it_by_default():

    mu = torch.tensor([0.0, 4.0], dtype=F64)
    sweep = backward_sweep(_Fused([0, 3]), torch.zeros(2, 2, 2, dtype=F64), mu, 1)
    assert sweep.ok.tolist() == [True, False]  # info 0: every factorization succeeded
    assert sweep.k.tolist() == [[[0.5]], [[0.5]]]
    assert sweep.dV1.tolist() == [4.0, 4.0]  # |y|^2
    assert sweep.dV2.tolist() == [-4.0, 4.0 * 0.25 - 4.0]  # mu |k|^2 - |y|^2


def test_the_torch_sweep_ignores_the_default_dtype_and_device():
    """The regularization ``mu I`` is built in the model's dtype on its device: a float32
    problem swept while torch's default dtype is float64 and its default device ``meta``
    gives the float32 result of the usual defaults."""

    p64 = _lq()
    f32 = {k: v.float() for k, v in vars(p64).items() if isinstance(v, torch.Tensor)}
    p = type(p64).__new__(type(p64))
    vars(p).update(vars(p64), **f32)
    g = torch.Generator().manual_seed(3)
    x0 = torch.randn(2, 3, generator=g)
    U = torch.randn(2, 4, 2, generator=g)
    X, _, _ = rollout(p, x0, U)
    model = DerivativeModel(p, X, U)
    Vt_N = final_value(p, X[:, -1])
    mu = torch.tensor([0.5, 2.0])
    expected = backward_sweep(model, Vt_N, mu, 3)
    default = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)
    try:
        with torch.device("meta"):
            got = backward_sweep(model, Vt_N, mu, 3)
    finally:
        torch.set_default_dtype(default)
    for name in ("k", "K", "Vt", "dV1", "dV2", "ok"):
        a, b = getattr(got, name), getattr(expected, name)
        assert a.dtype == b.dtype and a.device == b.device, name
        assert torch.equal(a, b), name


# ---------------------------------------------------------------- solver.py, rules 1-2
class _Curved:
    """x' = x + u/10, reward -x^2 + c_b u^2 / 2 per problem b, final -x^2: ``Q_uu`` is
    ``c_b`` minus a little, so a problem with ``c_b`` = 1 needs ``mu`` > ~1 for its sweep.
    Restrictable (``take``), so partial rebuilds are possible."""

    state_dim, action_dim = 1, 1

    def __init__(self, c):
        self.c = torch.as_tensor(c, dtype=F64)

    def step(self, x, u):
        return x + 0.1 * u

    def reward(self, x, u):
        c = self.c.view(-1, *([1] * (u.dim() - 2)))
        return -(x**2).sum(-1) + 0.5 * c * (u**2).sum(-1)

    def final_reward(self, x):
        return -(x**2).sum(-1)

    def take(self, idx):
        return _Curved(self.c[idx])


def _start(c, st):
    from rhddp.ddp.qmodel import model_context
    from rhddp.ddp.solver import build_or_reuse_model, initial_iterate

    p = _Curved(c)
    B = len(c)
    x0 = torch.linspace(0.5, 1.0, B, dtype=F64)[:, None]
    s = initial_iterate(p, x0, torch.zeros(B, 3, 1, dtype=F64), st)
    ctx = model_context(1, 1, st, F64, torch.device("cpu"))
    build_or_reuse_model(s, p, st, ctx, None)
    return p, s, ctx


def test_a_failed_factorization_is_retried_with_a_larger_mu_for_that_problem_only():
    """Rule 2: problem 1's ``mu I - Q_uu`` is not positive definite at ``mu = 0``; its sweep
    is repeated with growing ``mu`` until it succeeds (``mu`` > ~1), while problem 0, whose
    sweep succeeded, keeps ``mu = 0``."""
    from rhddp.ddp.solver import regularized_sweep

    st = DDPSettings(mu_min=2.0**-20, mu_growth=2.0)
    p, s, _ = _start([0.0, 1.0], st)
    sweep = regularized_sweep(s, p, st)
    assert sweep.ok.tolist() == [True, True] and s.code.tolist() == [0, 0]
    assert float(s.mu[0]) == 0.0 and float(s.mu[1]) > 0.9
    assert bool(torch.isfinite(s.k).all()) and bool((s.k != 0).all())
    # the retried problem's whole sweep is the one at its final mu
    once = backward_sweep(s.model, final_value(p, s.X[:, -1]), s.mu, 1)
    for name in ("k", "K", "Vt", "dV1", "dV2", "ok"):
        torch.testing.assert_close(getattr(sweep, name), getattr(once, name), rtol=1e-14,
                                   atol=0, msg=name)


def test_a_problem_that_cannot_be_regularized_stops_and_the_others_get_their_sweep():
    from rhddp.ddp.solver import regularized_sweep

    st = DDPSettings(mu_min=2.0**-20, mu_max=0.5, mu_growth=2.0)
    p, s, _ = _start([0.0, 1.0], st)
    sweep = regularized_sweep(s, p, st)
    assert sweep is not None and bool(sweep.ok[0])
    assert _status(_one(s, 1)) is DDPStatus.REGULARIZATION_LIMIT and s.code[0].item() == 0
    assert bool(torch.isfinite(s.k[0]).all()) and float(s.k[0].abs().max()) > 0
    res = solve(_Curved([1.0]), torch.ones(1, 1, dtype=F64), torch.zeros(1, 3, 1, dtype=F64),
                st)
    assert res.status == [DDPStatus.REGULARIZATION_LIMIT]


def _one(s, i):
    t = _iterate()
    t.code = s.code[i : i + 1]
    return t


def test_only_the_problems_whose_nominal_moved_are_rebuilt(monkeypatch):
    """Rule 1: with one of two nominals moved, the model is rebuilt for that problem alone
    (a batch of one, through ``take``), and its rows equal a model built in full at the new
    nominal; without ``take`` the whole batch is rebuilt."""
    import rhddp.ddp.solver as solver
    from rhddp.ddp.qmodel import build_model

    sizes = []

    def counting(problem, X, U, *args):
        sizes.append(X.shape[0])
        return build_model(problem, X, U, *args)

    st = DDPSettings()
    p, s, ctx = _start([0.0, 0.0], st)
    monkeypatch.setattr(solver, "build_model", counting)
    s.X = s.X.clone()
    s.X[0] += 0.25
    s.stale[:] = torch.tensor([True, False])
    solver.build_or_reuse_model(s, p, st, ctx, None)
    assert sizes == [1]
    full = build_model(p, s.X, s.U, st, ctx)
    for k in range(3):
        Vt = torch.eye(2, dtype=F64).expand(2, 2, 2)
        torch.testing.assert_close(s.model.q_tilde(k, Vt), full.q_tilde(k, Vt), rtol=0, atol=0)

    class NoTake:  # the same problem without ``take``
        state_dim, action_dim = 1, 1
        step, reward, final_reward = p.step, p.reward, p.final_reward

    sizes.clear()
    s.stale[:] = torch.tensor([True, False])
    solver.build_or_reuse_model(s, NoTake(), st, ctx, None)
    assert sizes == [2]


def test_a_rejected_problem_whose_model_is_stale_stays_stale():
    """``stale`` means the nominal moved since the model was built: accepting marks a
    problem stale, rejecting leaves the flag as it was."""
    s = _iterate(B=2)
    s.stale[:] = torch.tensor([True, False])
    Jh = torch.tensor([[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]], dtype=F64)
    A, N = 3, 2
    mark = torch.zeros(2, A, N + 1, 1, dtype=F64)
    steps = Steps(Xh=mark, Uh=mark[:, :, :N].clone(), Jh=Jh,
                  finite=torch.ones(2, A, dtype=torch.bool), expected=Jh.abs())
    accepted, *_ = accept_or_reject(s, steps, torch.ones(2, dtype=torch.bool),
                                    torch.ones(2, dtype=F64), ALPHAS, DDPSettings())
    assert accepted.tolist() == [False, True] and s.stale.tolist() == [True, True]


def test_accept_or_reject_ignores_the_default_device():
    """The row indices are made on the problems' device: deciding CPU problems while torch's
    default device is ``meta`` gives the decision of the usual defaults."""
    steps = _steps([0.5, 0.9, 0.1], [0.5, 0.9, 0.1])
    s = _iterate()
    search, dV = torch.ones(1, dtype=torch.bool), torch.ones(1, dtype=F64)
    with torch.device("meta"):
        accepted, alpha, actual, _ = accept_or_reject(s, steps, search, dV, ALPHAS,
                                                      DDPSettings())
    assert bool(accepted) and float(alpha) == 0.5 and float(actual) == 0.9
    assert s.J.device.type == "cpu" and float(s.U[0, 0, 0]) == 2.0


# ---------------------------------------------------------------- solver.py, solve()
def _lq_start(B=2, N=5, seed=0):
    g = torch.Generator().manual_seed(seed)
    return (_lq(), torch.randn(B, 3, generator=g, dtype=F64),
            torch.randn(B, N, 2, generator=g, dtype=F64))


def _sweep_at(p, x0, U, mu):
    """An independent sweep at the nominal rolled out from (x0, U)."""
    X, _, _ = rollout(p, x0, U)
    return backward_sweep(DerivativeModel(p, X, U), final_value(p, X[:, -1]), mu, x0.shape[-1])


def test_zero_iterations_report_the_full_steps_expected_improvement():
    """``max_iterations = 0``: the result's expected improvement is ``dV(1)`` of the sweep at
    the initial guess; the empty history has the dtypes of a full one (flags bool)."""
    p, x0, U0 = _lq_start()
    res = solve(p, x0, U0, DDPSettings(max_iterations=0, mu_init=0.5))
    sweep = _sweep_at(p, x0, U0, torch.full((2,), 0.5, dtype=F64))
    torch.testing.assert_close(res.expected_improvement,
                               sweep.expected(torch.ones(1, dtype=F64))[:, 0],
                               rtol=1e-12, atol=0)
    h = res.history
    assert h.accepted.shape == (0, 2) and h.accepted.dtype == torch.bool
    assert h.running.dtype == torch.bool
    assert h.reward.dtype == h.expected.dtype == h.mu.dtype == F64


class _Brittle:
    """x' = x + u while u = 0, NaN once u moves (autodiff sees the slope 1 at u = 0): every
    step of the line search is non-finite, so each iteration rejects."""

    state_dim, action_dim = 1, 1

    def step(self, x, u):
        return x + u * torch.where(u == 0, 1.0, torch.nan)

    def reward(self, x, u):
        return -(x**2).sum(-1) - (u**2).sum(-1)

    def final_reward(self, x):
        return -(x**2).sum(-1)


def test_a_rejected_iteration_records_the_full_steps_expected_improvement():
    """DDPHistory: ``expected`` is the model's improvement for alpha = 1 when no step was
    accepted, i.e. ``dV(1) = dV1 + dV2/2`` of that iteration's sweep."""
    p = _Brittle()
    x0, U0 = torch.ones(1, 1, dtype=F64), torch.zeros(1, 4, 1, dtype=F64)
    res = solve(p, x0, U0, DDPSettings(max_iterations=1))
    assert res.history.accepted.tolist() == [[False]]
    sweep = _sweep_at(p, x0, U0, torch.zeros(1, dtype=F64))
    assert float(sweep.dV2) != 0.0
    torch.testing.assert_close(res.history.expected[0],
                               sweep.expected(torch.ones(1, dtype=F64))[:, 0],
                               rtol=1e-12, atol=0)


def test_a_solve_ignores_the_default_device():
    """Every tensor of a solve is made on the problems' device: a CPU solve while torch's
    default device is ``meta`` (a search, then softening-only iterations at the optimum from
    a damped start) gives the result of the usual defaults, flags bool."""
    p, x0, U0 = _lq_start()
    st = DDPSettings(max_iterations=4)
    at_optimum = solve(p, x0, U0, DDPSettings()).U
    damped = DDPSettings(max_iterations=3, mu_init=1.0)
    expected = [solve(p, x0, U0, st), solve(p, x0, at_optimum, damped)]
    with torch.device("meta"):
        got = [solve(p, x0, U0, st), solve(p, x0, at_optimum, damped)]
    assert not bool(expected[1].history.accepted.any())  # softening only: nothing searched
    for a, b in zip(got, expected, strict=True):
        for name in ("U", "total_reward", "mu"):
            assert torch.equal(getattr(a, name), getattr(b, name)), name
        for name in ("accepted", "expected", "mu", "alpha"):
            x, y = getattr(a.history, name), getattr(b.history, name)
            assert x.device == y.device and x.dtype == y.dtype and torch.equal(x, y), name
        assert a.history.accepted.dtype == torch.bool


def test_a_solve_whose_problems_all_stopped_returns_their_result():
    """Problems that all stop in the line search (every step rejected until ``mu > mu_max``)
    or before the first iteration (non-finite start) still get a result with their status."""
    x0, U0 = torch.ones(2, 1, dtype=F64), torch.zeros(2, 4, 1, dtype=F64)
    res = solve(_Brittle(), x0, U0, DDPSettings(mu_max=1e-3, max_iterations=50))
    assert res.status == [DDPStatus.REGULARIZATION_LIMIT] * 2
    assert 1 <= int(res.iterations[0]) < 50 and float(res.mu[0]) > 1e-3
    res = solve(_Brittle(), torch.full((2, 1), torch.nan, dtype=F64), U0, DDPSettings())
    assert res.status == [DDPStatus.NON_FINITE] * 2 and res.iterations.tolist() == [0, 0]


def test_a_start_that_never_iterates_reports_a_full_sized_result():
    """Every problem non-finite at the start: no iteration runs, and the result still has the
    documented shapes and dtypes (k (B, N, m), K (B, N, m, n), value models (B, N+1, ...),
    iterations int64, mu float64), on the problems' device whatever the default device."""
    B, N = 2, 4
    x0, U0 = torch.full((B, 1), torch.nan, dtype=F64), torch.zeros(B, N, 1, dtype=F64)
    expected = solve(_Brittle(), x0, U0, DDPSettings())
    with torch.device("meta"):
        got = solve(_Brittle(), x0, U0, DDPSettings())
    for res in (expected, got):
        assert res.k.shape == (B, N, 1) and res.K.shape == (B, N, 1, 1)
        assert res.V0.shape == (B, N + 1) and res.Vxx.shape == (B, N + 1, 1, 1)
        assert res.iterations.dtype == torch.long and res.mu.dtype == F64
        assert res.iterations.device.type == res.mu.device.type == "cpu"
        assert res.iterations.tolist() == [0, 0]


def test_the_regularization_schedule_is_exact_in_float64():
    """Every step rejected: mu follows ``delta = max(g, delta g)``, ``mu = max(mu_min, mu
    delta)`` computed here in Python floats (float64), also for a growth factor that is not a
    float32 number."""
    st = DDPSettings(mu_min=1e-6, mu_growth=1.6, max_iterations=6)
    res = solve(_Brittle(), torch.ones(1, 1, dtype=F64), torch.zeros(1, 3, 1, dtype=F64), st)
    mu, delta, expected = 0.0, 1.0, []
    for _ in range(6):
        expected.append(mu)
        delta = max(1.6, delta * 1.6)
        mu = max(1e-6, mu * delta)
    assert res.history.mu[:, 0].tolist() == expected


def test_a_problem_whose_rewards_lose_the_batch_is_refused():
    """A reward of the wrong batch size (here summed over the batch) is a clear error naming
    the sizes, though the states keep their batch."""

    class Summed(_Brittle):
        def reward(self, x, u):
            return super().reward(x, u).sum(0)

        def final_reward(self, x):
            return super().final_reward(x).sum(0)

    with pytest.raises(ValueError, match="batch of 2"):
        solve(Summed(), torch.ones(2, 1, dtype=F64), torch.zeros(2, 3, 1, dtype=F64))
