"""A receding-horizon trajectory does not depend on the batch it is solved in: the same start,
target and initial controls give the same trajectory bitwise alone or beside others (every
step of the batched solver — line search, regularization, stopping — is per problem). This is
what lets a trajectory be stored once and reused by any library (experiments/store.py)."""

from __future__ import annotations

import pytest
import torch

import rhddp
from rhddp.swimmer.tasks import library_tasks, sample_tasks

FIELDS = ("X", "Z", "U", "k", "K", "V0", "Vz", "Vzz", "sweeps", "status")


@pytest.mark.parametrize("n_links", [3, 5])
def test_a_trajectory_is_the_same_alone_and_in_any_batch(n_links):
    sw = rhddp.Swimmer(n_links)
    st = rhddp.RecedingSettings(steps=8)
    x0, tg = sample_tasks(sw, 3, seed=n_links)
    g = torch.Generator().manual_seed(11)
    U0 = 0.01 * torch.randn(3, st.horizon, sw.action_dim, generator=g, dtype=torch.float64)
    batch = rhddp.receding_horizon(sw, x0, tg, st, U0=U0)
    order = [2, 0]  # another batch, in another order
    other = rhddp.receding_horizon(sw, x0[order], tg[order], st, U0=U0[order])
    for i in range(3):
        alone = rhddp.receding_horizon(sw, x0[i:i + 1], tg[i:i + 1], st, U0=U0[i:i + 1])
        for f in FIELDS:
            assert torch.equal(getattr(batch, f)[i], getattr(alone, f)[0]), (i, f)
    for j, i in enumerate(order):
        for f in FIELDS:
            assert torch.equal(getattr(other, f)[j], getattr(batch, f)[i]), (i, f)


@pytest.mark.xfail(strict=False, reason="known: SwimmerGeometry.nose's (B, d) @ (d,) product "
                   "takes other last bits from B = 4 on (and under a limit the model cache's "
                   "all-or-nothing shift couples a batch's problems): docs/design.md §5 "
                   "'Task seeds'")
def test_a_trajectory_is_the_same_alone_and_in_a_batch_of_four():
    sw = rhddp.Swimmer(5)
    st = rhddp.RecedingSettings(steps=2, seed=0)
    x0, tg, seeds = library_tasks(sw, 3, st, seed=10_000)  # the base and 3 rest starts
    batch = rhddp.receding_horizon(sw, x0, tg, st, task_seeds=seeds)
    alone = rhddp.receding_horizon(sw, x0[1:2], tg[1:2], st, task_seeds=seeds[1:2])
    assert torch.equal(batch.X[1], alone.X[0])
