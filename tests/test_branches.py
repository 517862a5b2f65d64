"""Branch trajectories (docs/design.md §5, "Branch trajectories"): library extras that start on
earlier trajectories, swimming, with a new target.

Ground truths: a branch start is exactly a plant state of the source batch at a step in the
allowed range (compared with ``result.X`` itself), its target lies at the drawn distance from
that state's nose; a library with branches holds the same rest-start trajectories as one
without (the first batch is unchanged) plus the branches, each starting where the source was.
"""

from __future__ import annotations

import pytest
import torch

from experiments.config import ConfigError, LibraryConfig
from experiments.schema import branch_count
from rhddp.receding import RecedingSettings, concat_results, receding_horizon
from rhddp.settings import Limits
from rhddp.swimmer import Swimmer
from rhddp.swimmer.tasks import (
    base_task,
    branch_min_step,
    branch_seeds,
    branch_starts,
    branch_tasks,
    build_library,
    sample_tasks,
)

ST = RecedingSettings(horizon=12, steps=6)


@pytest.fixture(scope="module")
def source():
    sw = Swimmer(3)
    x0, tg = sample_tasks(sw, 3, seed=4)
    return sw, receding_horizon(sw, x0, tg, ST)


def test_branch_starts_are_states_of_the_source_runs(source):
    sw, res = source
    x, tg = branch_tasks(sw, res.X, 40, seed=1, distance=(2.0, 3.0), min_step=2)
    assert x.shape == (40, sw.state_dim) and tg.shape == (40, 2)
    X = res.X[:, 2:ST.steps]  # the allowed steps: [min_step, T)
    flat = X.reshape(-1, sw.state_dim)
    # every start is bit-for-bit one of the allowed states, never a state before min_step or
    # the last one (which has no kept model)
    hit = (x[:, None, :] == flat[None]).all(-1)
    assert bool(hit.any(1).all())
    early = res.X[:, :2].reshape(-1, sw.state_dim)
    assert not bool((x[:, None, :] == early[None]).all(-1).any())
    last = res.X[:, ST.steps]
    assert not bool((x[:, None, :] == last[None]).all(-1).any())
    r = (tg - sw.nose(x)).norm(dim=-1)
    assert bool(((r >= 2.0) & (r <= 3.0)).all())
    # the starts are swimming: not all at rest like sample_tasks' starts
    assert float(x[:, sw.n_links + 2:].abs().max()) > 1e-3


def test_branch_tasks_are_seeded(source):
    sw, res = source
    a, b, c = (branch_tasks(sw, res.X, 5, seed=s, min_step=1) for s in (3, 3, 4))
    assert torch.equal(a[0], b[0]) and torch.equal(a[1], b[1])
    assert not torch.equal(a[1], c[1])


@pytest.mark.parametrize("kw, message", [
    ({"count": -1}, "count must be"),
    ({"min_step": 6}, r"min_step must be an int in \[0, 6\)"),
    ({"min_step": -1}, "min_step must be"),
])
def test_branch_tasks_reject_bad_arguments(source, kw, message):
    sw, res = source
    args = {"count": 2, "seed": 0, **kw}
    with pytest.raises(ValueError, match=message):
        branch_tasks(sw, res.X, args.pop("count"), **args)


def test_branch_tasks_reject_states_that_are_not_runs(source):
    sw, res = source
    with pytest.raises(ValueError, match=r"states must be a \(B, S, n\) tensor"):
        branch_tasks(sw, res.X[0], 2, seed=0, min_step=1)


def test_library_with_branches_keeps_the_rest_starts_and_adds_branches():
    sw = Swimmer(3)
    plain, rp = build_library(sw, 3, ST, limits=Limits(), seed=5, refine=None)
    lib, res = build_library(sw, 5, ST, limits=Limits(), seed=5, branches=2, min_step=1,
                               refine=None)
    assert res.X.shape[0] == 5 and lib.n_trajectories == 5
    assert len(lib) == 5 * ST.steps and lib.metadata["branches"] == 2
    # the first batch (base + size - 1 - branches rest starts) is the library without branches
    torch.testing.assert_close(res.X[:3], rp.X, rtol=0, atol=0)
    torch.testing.assert_close(lib.z[: len(plain)], plain.z, rtol=0, atol=0)
    # each branch starts where one of the first batch's rest starts was (not the base), at a
    # step >= 1
    src = rp.X[1:, 1:ST.steps].reshape(-1, sw.state_dim)
    assert bool((res.X[3:, 0][:, None] == src[None]).all(-1).any(1).all())
    # and is a receding-horizon run of its own from there
    again = receding_horizon(sw, res.X[3:, 0], res.targets[3:], ST,
                             task_seeds=branch_seeds(5, 2))
    torch.testing.assert_close(res.U[3:], again.U, rtol=0, atol=0)


def test_build_library_rejects_bad_branches():
    sw = Swimmer(3)
    for bad in (3, -1, True, 1.5):
        with pytest.raises(ValueError, match="branches must be an int in"):
            build_library(sw, 3, ST, branches=bad, refine=None)
    with pytest.raises(ValueError, match="min_step must be in"):
        build_library(sw, 3, ST, branches=1, min_step=ST.steps, refine=None)


def test_concat_results_rejects_different_lengths(source):
    sw, res = source
    x0, tg = base_task(sw)
    other = receding_horizon(sw, x0, tg, RecedingSettings(horizon=12, steps=4))
    with pytest.raises(ValueError, match="6 and 4 receding steps"):
        concat_results(res, other)


@pytest.mark.parametrize("bad", [1.5, -0.1, float("nan"), True])
def test_config_rejects_a_branch_fraction_outside_0_1(bad):
    with pytest.raises(ConfigError, match=r"library.branch_fraction must be a number in \[0, 1\]"):
        LibraryConfig(size=6, branch_fraction=bad)


@pytest.mark.parametrize("size, fraction, count", [
    (1, 0.5, 0), (2, 0.5, 0), (3, 0.5, 1), (6, 0.5, 2), (21, 0.5, 10), (41, 0.5, 20),
    (21, 0.0, 0), (21, 1.0, 20), (11, 0.3, 3)])
def test_branch_count(size, fraction, count):
    assert branch_count(size, fraction) == count


def test_default_min_step_fits_short_runs():
    assert branch_min_step(150) == 20 and branch_min_step(24) == 12 and branch_min_step(1) == 0
    sw = Swimmer(3)
    lib, res = build_library(sw, 3, ST, seed=1, branches=1, refine=None)  # 6 steps: from step 3
    src = res.X[1:2, 3:ST.steps].reshape(-1, sw.state_dim)
    assert bool((res.X[2, 0] == src).all(-1).any())


def test_branch_starts_are_prefix_closed(source):
    """Branch j starts on one of the first j + 1 runs, and more branches begin with fewer."""
    sw, res = source
    x5, t5 = branch_starts(sw, res.X, 5, seed=2, min_step=1)
    x3, t3 = branch_starts(sw, res.X, 3, seed=2, min_step=1)
    assert torch.equal(x5[:3], x3) and torch.equal(t5[:3], t3)
    for j in range(5):
        allowed = res.X[: j + 1, 1:ST.steps].reshape(-1, sw.state_dim)
        assert bool((x5[j] == allowed).all(-1).any()), j
    # branch 0 can only start on run 0
    assert bool((x5[0] == res.X[0, 1:ST.steps]).all(-1).any())


def test_the_pipeline_builds_its_default_share_of_branches():
    from analysis.jobs import compose_config
    from experiments.config import make_swimmer, validate
    from experiments.pipeline import build

    spec = validate(compose_config("run", ["experiment=tiny", "library.size=5",
                                           "receding.steps=6", "library.branch_fraction=0.5"]))
    lib, res = build(spec, make_swimmer(spec.swimmer))
    assert lib.metadata["branches"] == 2 and res.X.shape[0] == 5
    off = validate(compose_config("run", ["experiment=tiny", "library.size=5",
                                          "receding.steps=6"]))
    assert off.library.branch_fraction == 0.0  # the default: every extra at rest
    assert build(off, make_swimmer(off.swimmer))[0].metadata["branches"] == 0


def test_the_interaction_config_checks_its_branch_fraction():
    from experiments.interact.config import InteractLibraryConfig

    assert InteractLibraryConfig().branch_fraction == 0.0
    with pytest.raises(ConfigError, match="library.branch_fraction must be a number in"):
        InteractLibraryConfig(branch_fraction=2.0)
