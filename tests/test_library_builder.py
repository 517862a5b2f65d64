"""experiments.library_builder, the one library builder of the pipeline (and so of the
divergence study) and the interaction app: each of its ways of building gives bitwise the
library its callers built before they shared it (the ground truth: the library's own
build_library, receding_horizon and refine_library called as those callers called them)."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from experiments import library_builder
from experiments.config import LibraryConfig
from rhddp.receding import RecedingSettings
from rhddp.settings import Limits
from rhddp.swimmer import Swimmer
from rhddp.swimmer.system import swimmer_metadata
from rhddp.swimmer.tasks import build_library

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
    ref, ref_res = build_library(sw, 3, ST, limits=Limits(), seed=4, distance=(1.0, 4.0),
                                  refine=None)
    _same(lib, ref)
    assert torch.equal(res.X, ref_res.X)
    assert lib.metadata["size"] == 3 and lib.metadata["refined"] == 0
    assert lib.metadata["q_model"] == "collocation" and lib.metadata["receding_seed"] == 0


def test_build_refuses_to_refine_without_training_episodes(sw):
    section = LibraryConfig(size=5, refine_fraction=0.5, refine_episodes=4)
    with pytest.raises(ValueError, match="training episodes"):
        library_builder.build(sw, section, ST)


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
