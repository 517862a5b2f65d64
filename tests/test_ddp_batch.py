"""Batch semantics: B problems together == one at a time; per-problem status; no crash."""

from __future__ import annotations

import math

import pytest
import torch
from reference_ddp import Cliff, Unicycle

from rhddp.ddp import DDPSettings, DDPStatus, solve

DT = torch.float64


def _unicycles(B: int):
    g = torch.Generator().manual_seed(7)
    goals = 2.0 * torch.rand(B, 2, generator=g, dtype=DT) - 1.0
    x0 = 0.3 * torch.randn(B, 4, generator=g, dtype=DT)
    U0 = 0.1 * torch.randn(B, 15, 2, generator=g, dtype=DT)
    return goals, x0, U0


@pytest.mark.parametrize("q_model", ["derivatives", "collocation"])
def test_batch_equals_one_at_a_time(q_model: str) -> None:
    B = 4
    goals, x0, U0 = _unicycles(B)
    st = DDPSettings(q_model=q_model, max_iterations=60, collocation_scale=1e-2)
    together = solve(Unicycle(goals), x0, U0, st)  # per-problem goals (B, 2)
    for b in range(B):
        alone = solve(Unicycle(goals[b]), x0[b : b + 1], U0[b : b + 1], st)
        assert alone.status[0] is together.status[b]
        assert int(alone.iterations[0]) == int(together.iterations[b])
        for name in ("X", "U", "k", "K", "V0", "Vx", "Vxx", "total_reward"):
            torch.testing.assert_close(
                getattr(together, name)[b], getattr(alone, name)[0], atol=1e-10, rtol=1e-10
            )
        h_all, h_one = together.history, alone.history
        I = h_one.reward.shape[0]
        torch.testing.assert_close(h_all.reward[:I, b], h_one.reward[:, 0], atol=1e-10, rtol=0)
        torch.testing.assert_close(h_all.mu[:I, b], h_one.mu[:, 0])
        torch.testing.assert_close(h_all.alpha[:I, b], h_one.alpha[:, 0])
    assert all(s is DDPStatus.CONVERGED for s in together.status)


def test_stopped_problems_do_not_change() -> None:
    B = 4
    goals, x0, U0 = _unicycles(B)
    res = solve(Unicycle(goals), x0, U0, DDPSettings(max_iterations=100))
    h = res.history
    assert len(set(res.iterations.tolist())) > 1  # they stop at different iterations
    for b in range(B):
        it = int(res.iterations[b])
        assert h.running[:it, b].all() and not h.running[it:, b].any()
        assert (h.reward[it:, b] == res.total_reward[b]).all()
        assert not h.accepted[it:, b].any()
        # rule 5: the reward never decreases, and accepted steps were predicted to improve
        assert (h.reward[1:, b] >= h.reward[:-1, b]).all()
        assert (h.expected[h.accepted[:, b], b] > 0).all()


def test_non_finite_problems_are_reported_and_kept() -> None:
    """x0 = 0: NaN region only beyond x = 3 (line search must avoid it); x0 = 3: infinite
    slope at the start (non-finite derivatives); x0 = 4: NaN from the first step."""
    x0 = torch.tensor([[0.0], [3.0], [4.0]], dtype=DT)
    U0 = torch.zeros(3, 5, 1, dtype=DT)
    st = DDPSettings(max_iterations=30)
    res = solve(Cliff(), x0, U0, st)
    assert res.status[0] in (DDPStatus.MAX_ITERATIONS, DDPStatus.REGULARIZATION_LIMIT)
    assert res.status[1] is DDPStatus.NON_FINITE
    assert res.status[2] is DDPStatus.NON_FINITE
    assert bool(torch.isfinite(res.X[0]).all()) and math.isfinite(float(res.total_reward[0]))
    assert float(res.total_reward[0]) > float(res.initial_reward[0])
    assert (res.X[0, :-1] <= 3.0).all()
    # the last good iterate is kept: problem 1 never moved
    torch.testing.assert_close(res.U[1], U0[1])
    assert bool(torch.isfinite(res.X[1]).all()) and int(res.iterations[1]) == 0
    assert int(res.iterations[2]) == 0 and not math.isfinite(float(res.total_reward[2]))
    # and the finite problem is solved exactly as if it were alone
    alone = solve(Cliff(), x0[:1], U0[:1], st)
    torch.testing.assert_close(alone.U[0], res.U[0], atol=1e-12, rtol=0)
    assert alone.status[0] is res.status[0]


def test_line_search_rejects_non_finite_rollouts() -> None:
    res = solve(Cliff(), torch.zeros(1, 1, dtype=DT), torch.zeros(1, 5, 1, dtype=DT),
                DDPSettings(max_iterations=30))  # fmt: skip
    h = res.history
    # a full step would cross x = 3 at some point: smaller steps were taken instead
    assert (h.alpha[h.accepted] < 1.0).any()
    assert torch.isfinite(h.reward).all()


def test_zero_iterations_returns_the_model_at_the_initial_guess() -> None:
    goals, x0, U0 = _unicycles(2)
    res = solve(Unicycle(goals), x0, U0, DDPSettings(max_iterations=0))
    assert res.status == [DDPStatus.MAX_ITERATIONS] * 2
    torch.testing.assert_close(res.U, U0)
    assert res.iterations.tolist() == [0, 0]
    assert (res.expected_improvement > 0).all()
    assert res.history.reward.shape == (0, 2)


def test_settings_are_validated() -> None:
    with pytest.raises(ValueError, match="q_model"):
        DDPSettings(q_model="finite differences")
    with pytest.raises(ValueError, match="mu_shrink"):
        DDPSettings(mu_growth=0.5)
    with pytest.raises(TypeError):
        DDPSettings("derivatives")  # keyword fields only
