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


@pytest.mark.parametrize("limited", [False, True])
def test_a_trajectory_is_the_same_alone_and_in_larger_batches(limited):
    """Batches of 4 and 7 (a BLAS ``(B, d) @ (d,)`` product in the nose changed its last bits
    from B = 4 on), and under the angular-velocity limit, where a problem whose limited plant
    leaves its plan has its model rebuilt while the others' are shifted (docs/design.md §5
    "Task seeds")."""
    sw = rhddp.Swimmer(5)
    st = rhddp.RecedingSettings(steps=12, seed=0)
    limits = rhddp.Limits(angular_velocity=2.0) if limited else None
    x0, tg, seeds = library_tasks(sw, 6, st, seed=10_000)  # the base and 6 rest starts
    batch = rhddp.receding_horizon(sw, x0, tg, st, limits=limits, task_seeds=seeds)
    four = rhddp.receding_horizon(sw, x0[3:], tg[3:], st, limits=limits, task_seeds=seeds[3:])
    for i in (1, 5):
        alone = rhddp.receding_horizon(sw, x0[i:i + 1], tg[i:i + 1], st, limits=limits,
                                       task_seeds=seeds[i:i + 1])
        for f in FIELDS:
            assert torch.equal(getattr(batch, f)[i], getattr(alone, f)[0]), (i, f)
    for j in range(4):
        for f in FIELDS:
            assert torch.equal(getattr(four, f)[j], getattr(batch, f)[3 + j]), (j, f)
