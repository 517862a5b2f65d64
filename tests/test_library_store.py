"""Libraries as reusable, content-addressed trajectories (docs/design.md §5, "Task seeds"): every
task has its own noise seed, so the tasks drawn for more trajectories begin with those drawn
for fewer, a trajectory is the same bitwise whatever batch solves it, and a library built
through the trajectory store (experiments/store.py) is bitwise the library built without it,
computing only what no earlier build filed. The ground truth of each check is the same
library built directly, without the store."""

from __future__ import annotations

import dataclasses

import pytest
import torch

import rhddp
from experiments import library_builder
from experiments.config import LibraryConfig
from experiments.library_builder import StoreSolver, trajectory_spec
from experiments.store import TrajectoryStore, key_of
from rhddp.receding import task_noise
from rhddp.settings import Limits, grow_schedule
from rhddp.simulate import FixedTargets
from rhddp.swimmer.tasks import build_library, library_tasks, sample_tasks

ST = rhddp.RecedingSettings(horizon=12, steps=6)
FIELDS = ("X", "Z", "U", "targets", "k", "K", "V0", "Vz", "Vzz", "sweeps", "status",
          "distance")


def _same_runs(a, b, rows=None) -> None:
    for f in FIELDS:
        va = getattr(a, f)
        vb = getattr(b, f) if rows is None else getattr(b, f)[rows]
        assert va.dtype == vb.dtype and torch.equal(va, vb), f


@pytest.mark.parametrize("n_links", [3, 5])
def test_tasks_are_prefix_closed(n_links):
    sw = rhddp.Swimmer(n_links)
    x7, t7 = sample_tasks(sw, 7, seed=3)
    x2, t2 = sample_tasks(sw, 2, seed=3)
    assert torch.equal(x7[:2], x2) and torch.equal(t7[:2], t2)
    x_other, _ = sample_tasks(sw, 2, seed=4)
    assert not torch.equal(x_other, x2)  # the seed matters
    # starts at rest, straight-ish, targets 2-8 m from the nose
    assert torch.all(x7[:, sw.VEL] == 0) and torch.all(x7[:, sw.ANGVEL] == 0)
    dist = torch.linalg.vector_norm(t7 - sw.nose(x7), dim=-1)
    assert torch.all((dist >= 2.0) & (dist <= 8.0))


def test_libraries_of_one_seed_are_nested():
    sw = rhddp.Swimmer(3)
    _, small = build_library(sw, 3, ST, seed=1, refine=None)
    _, large = build_library(sw, 5, ST, seed=1, refine=None)
    _same_runs(small, large, slice(0, 3))


def test_one_run_with_the_settings_seed_is_the_batch_stream():
    """For one run the per-task noise is the batch stream it replaced, so single-trajectory
    libraries are unchanged."""
    sw = rhddp.Swimmer(3)
    st = dataclasses.replace(ST, seed=7)
    g = torch.Generator().manual_seed(7)
    ref = st.init_noise * torch.randn(1, st.horizon, sw.action_dim, generator=g,
                                      dtype=torch.float64)
    assert torch.equal(task_noise(sw, [7], st), ref)


def test_a_run_with_its_seed_is_the_same_alone_and_in_any_batch_restarts_included():
    """``init_noise=0``: the base task (a straight swimmer at rest aimed straight ahead) stands
    still from zero controls and is restarted from its own seeded noise
    (rhddp.receding._cold_solve); the rest starts are not. At N = 40: below N ~ 32 standing
    still is the 3-link optimum itself."""
    sw = rhddp.Swimmer(3)
    st = dataclasses.replace(ST, horizon=40, steps=3, init_noise=0.0)
    x0, tg, seeds = library_tasks(sw, 2, st, seed=2)
    batch = rhddp.receding_horizon(sw, x0, tg, st, task_seeds=seeds)
    assert batch.U[0].abs().max() > 1e-2  # the restart made the base swim
    for i in range(3):
        alone = rhddp.receding_horizon(sw, x0[i:i + 1], tg[i:i + 1], st, task_seeds=seeds[i:i + 1])
        _same_runs(alone, batch, slice(i, i + 1))
    order = [2, 0]
    other = rhddp.receding_horizon(sw, x0[order], tg[order], st,
                                   task_seeds=[seeds[i] for i in order])
    _same_runs(other, batch, order)


def test_task_seeds_are_checked():
    sw = rhddp.Swimmer(3)
    x0, tg, _ = library_tasks(sw, 1, ST, seed=0)
    for bad in ([1], [1, -1], [1, 2.5], [True, 1]):
        with pytest.raises(ValueError, match="task_seeds must be 2 ints"):
            rhddp.receding_horizon(sw, x0, tg, ST, task_seeds=bad)
    with pytest.raises(ValueError, match="U0 or task_seeds"):
        rhddp.receding_horizon(sw, x0, tg, ST, task_seeds=[1, 2],
                               U0=torch.zeros(2, ST.horizon, 2, dtype=torch.float64))


def test_the_key_names_everything_a_trajectory_depends_on_but_the_settings_seed():
    sw = rhddp.Swimmer(3)
    x0, tg, _ = library_tasks(sw, 1, ST, seed=0)
    key = lambda s=sw, st=ST, x=x0[1], t=tg[1], seed=5: key_of(  # noqa: E731
        trajectory_spec(s, st, x, t, seed))
    k = key()
    assert key(st=dataclasses.replace(ST, seed=99)) == k
    assert len({k, key(s=rhddp.Swimmer(3, substeps=2)), key(s=rhddp.Swimmer(4)),
                key(s=rhddp.Swimmer(3, backend="torch")),
                key(st=dataclasses.replace(ST, horizon=13)), key(x=x0[0]), key(t=tg[0]),
                key(seed=6)}) == 8


def test_a_library_through_the_store_is_the_library_without_it(tmp_path):
    sw = rhddp.Swimmer(3)
    _, ref = build_library(sw, 5, ST, limits=Limits(), seed=1, refine=None)
    first = StoreSolver(sw, ST, TrajectoryStore(tmp_path))
    _, small = build_library(sw, 3, ST, seed=1, refine=None, solve=first)
    assert first.computed == 3
    again = StoreSolver(sw, ST, TrajectoryStore(tmp_path))
    _, res = build_library(sw, 5, ST, seed=1, refine=None, solve=again)
    assert again.computed == 2  # the first three were filed by the smaller library
    _same_runs(res, ref)
    _same_runs(small, ref, slice(0, 3))
    assert TrajectoryStore(tmp_path).verify() == []


def _episodes(sw):
    def episodes(r):
        g = torch.Generator().manual_seed(100 + r)
        x0 = sw.straight_state(batch_shape=(6,))
        tg = sw.nose(x0) + 3.0 * torch.randn(6, 2, generator=g, dtype=torch.float64)
        return x0, FixedTargets(tg), 30

    return episodes


def test_grow_schedule_is_the_ladder_of_rest_starts_and_refined_trajectories():
    assert grow_schedule(41, [6, 11, 21, 41], 0.5) == [(6, 3, 2), (11, 6, 4), (21, 11, 9),
                                                       (41, 21, 19)]
    assert grow_schedule(21, [6, 11, 21, 41], 0.5) == [(6, 3, 2), (11, 6, 4), (21, 11, 9)]
    assert grow_schedule(15, [6, 11, 21], 0.5) == [(6, 3, 2), (11, 6, 4), (15, 8, 6)]
    assert grow_schedule(1, [6], 0.5) == [(1, 0, 0)]


def test_grown_libraries_are_nested_and_reuse_the_store(tmp_path):
    """The library of 5 grown through [3, 5] is inside the one of 7 grown through [3, 5, 7];
    built after it through the same store, the larger computes only its new trajectories and
    its first refinement steps are read, not simulated again."""
    sw = rhddp.Swimmer(3)
    section = LibraryConfig(size=5, seed=2, refine_fraction=0.5, refine_episodes=6,
                            grow=[3, 5, 7])
    spec = {"episodes": "test"}
    store = TrajectoryStore(tmp_path)
    small, rs = library_builder.build(sw, section, ST, episodes=_episodes(sw), store=store,
                                      episodes_spec=spec)
    large_section = dataclasses.replace(section, size=7)
    large, rl = library_builder.build(sw, large_section, ST, episodes=_episodes(sw),
                                      store=store, episodes_spec=spec)
    ref, rr = library_builder.build(sw, large_section, ST, episodes=_episodes(sw))
    assert small.n_trajectories == 5 and large.n_trajectories == 7
    assert rr.X.shape[0] == 7 and ref.metadata["refined"] == 3
    _same_runs(rl, rr)
    # the small library's base, rest starts 0-1 and refined 0-1 are the large one's (which
    # holds base, rest starts 0-2, then refined 0-2)
    _same_runs(rs, rr, [0, 1, 2, 4, 5])
    assert small.metadata["trajectories_computed"] == 5
    assert large.metadata["trajectories_computed"] == 2
    assert ref.metadata["trajectories_computed"] == 7


def test_grow_refuses_branches():
    with pytest.raises(Exception, match="branch_fraction=0"):
        LibraryConfig(size=9, grow=[5, 9], branch_fraction=0.5)
