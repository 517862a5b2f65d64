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
from test_ddp_rules import ALPHAS, F64, _decide, _iterate, _status, _steps, _Sweep

from rhddp.ddp import DDPSettings, DDPStatus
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
