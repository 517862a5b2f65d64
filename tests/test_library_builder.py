"""experiments.library_builder, the one library builder of the pipeline, the interaction app,
the divergence study and the env benchmark: each of its ways of building gives bitwise the
library its callers built before they shared it (the ground truth: the library's own
build_library, receding_horizon and refine_library called as those callers called them)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from experiments import library_builder
from experiments.config import LibraryConfig
from rhddp.receding import RecedingSettings, receding_horizon
from rhddp.swimmer import Swimmer
from rhddp.swimmer.system import swimmer_metadata
from rhddp.swimmer.tasks import base_task, build_library, rest_seeds, sample_tasks

ST = RecedingSettings(horizon=12, steps=6)


@pytest.fixture(scope="module")
def sw():
    return Swimmer(3)


def _same(a, b) -> None:
    for name in ("z", "u", "K", "V0", "Vz", "Vzz", "trajectory"):
        assert torch.equal(getattr(a, name), getattr(b, name)), name


def test_build_is_build_library_with_the_section_and_names_how_it_was_built(sw):
    section = LibraryConfig(size=3, seed=4, distance=[1.0, 4.0])
    lib, res = library_builder.build(sw, section, ST)
    ref, ref_res = build_library(sw, 3, ST, seed=4, distance=(1.0, 4.0))
    _same(lib, ref)
    assert torch.equal(res.X, ref_res.X)
    assert lib.metadata["size"] == 3 and lib.metadata["refined"] == 0
    assert lib.metadata["q_model"] == "collocation" and lib.metadata["receding_seed"] == 0


def test_build_refuses_to_refine_without_training_episodes(sw):
    section = LibraryConfig(size=5, refine_fraction=0.5, refine_episodes=4)
    with pytest.raises(ValueError, match="training episodes"):
        library_builder.build(sw, section, ST)


def test_pool_with_one_base_is_build_librarys_batch(sw):
    """A pool of one base ahead and the extras of a library of ``size`` is the library
    build_library draws (the same tasks in the same batch)."""
    section = LibraryConfig(size=3, seed=2)
    lib, res = library_builder.pool(sw, section, ST, [0.0])
    ref, ref_res = build_library(sw, 3, ST, seed=2)
    _same(lib, ref)
    assert lib.metadata == swimmer_metadata(sw, cx=ST.cx, cu=ST.cu)


def test_pool_puts_every_base_first_then_the_shared_extras(sw):
    section = LibraryConfig(size=3, seed=1)
    angles = [0.0, math.pi]
    _, res = library_builder.pool(sw, section, ST, angles)
    bases = [base_task(sw, library_builder.BASE_DISTANCE, a) for a in angles]
    xs, ts = sample_tasks(sw, 2, seed=1, distance=(2.0, 8.0))
    ref = receding_horizon(sw, torch.cat([x for x, _ in bases] + [xs]),
                           torch.cat([t for _, t in bases] + [ts]), ST,
                           task_seeds=[ST.seed] * 2 + rest_seeds(1, 2))
    assert res.X.shape[0] == 4 and torch.equal(res.X, ref.X)


def test_refine_nested_grows_one_step_at_a_time_from_the_step_libraries(sw):
    """Step r refines the library of the base, the first n_rest rest starts and the refined
    runs so far; the runs come back in step order, steps that add none are skipped."""
    pooled, _ = library_builder.pool(sw, LibraryConfig(size=3, seed=0), ST, [0.0])
    g = torch.Generator().manual_seed(0)
    x0 = sw.straight_state(batch_shape=(4,))
    from rhddp.simulate import FixedTargets

    targets = sw.nose(x0) + 3.0 * torch.randn(4, 2, generator=g, dtype=torch.float64)
    episodes = lambda r: (x0, FixedTargets(targets), 12)  # noqa: E731
    runs = library_builder.refine_nested(sw, pooled, 0, 1, [(0, 0), (1, 1), (2, 2)],
                                         episodes, ST, metric="wrapped")
    assert runs is not None and runs.X.shape[0] == 2
    none = library_builder.refine_nested(sw, pooled, 0, 1, [(2, 0)], episodes, ST,
                                         metric="wrapped")
    assert none is None
    # the first step's run is the one refine_library finds on the base and one rest start
    from rhddp.controller import LibraryController
    from rhddp.refine import refine_library

    seed = int(np.random.SeedSequence([0, 0, 1]).generate_state(1)[0])
    _, first, _ = refine_library(sw, pooled.subset([0, 1]), [1], lambda _k: episodes(1), ST,
                                 controller=lambda lb: LibraryController(lb, metric="wrapped"),
                                 seed=seed)
    assert torch.equal(runs.X[:1], first.X)


def test_load_or_build_builds_once_then_reads_the_file(sw, tmp_path):
    calls = []

    def make():
        calls.append(1)
        return build_library(sw, 1, dataclasses.replace(ST, steps=3))[0]

    path = tmp_path / "cache" / "lib.npz"
    a, built_a = library_builder.load_or_build(path, make)
    b, built_b = library_builder.load_or_build(path, make,
                                               expect=swimmer_metadata(sw, cx=ST.cx, cu=ST.cu))
    assert (built_a, built_b) == (True, False) and len(calls) == 1 and path.is_file()
    _same(a, b)
    c, built_c = library_builder.load_or_build(None, make)
    assert built_c and len(calls) == 2
