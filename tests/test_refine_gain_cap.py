"""Refinement with a gain cap (docs/design.md §5, "Growing a library" and "Gain cap"):
``RefineSettings(gain_cap=κ)`` runs each growth step's training episodes with the library
controller capped at ``κ`` (None, the default: the stored gains as they are); the pipeline's
``library.refine_gain_cap`` is the same, a store key of its own.

Ground truths: the pipeline's library is ``build_library``'s (itself the ladder composed by
hand with a capped :class:`LibraryController` choosing the starts, in
tests/test_refine_limits.py), built without a store; the default configuration's hash from
before the key existed."""

from __future__ import annotations

import math

import pytest
import torch
from omegaconf import OmegaConf
from test_study_checks import TINY, cfg

from experiments import pipeline as pl
from experiments.config import ConfigError, config_hash, receding_settings, run_swimmer, validate
from rhddp.settings import Limits, RefineSettings
from rhddp.swimmer.tasks import build_library

CAP = 1.0  # the tightest cap: every gain above the library's median brought down to it


def test_the_default_refines_with_the_stored_gains():
    assert RefineSettings().gain_cap is None
    assert validate(cfg(*TINY)).library.refine_gain_cap is None


@pytest.mark.parametrize("bad", [0.5, 0.0, -1.0, math.nan, math.inf, True, "5"])
def test_a_bad_refine_gain_cap_is_named(bad):
    with pytest.raises(ValueError, match="refine gain_cap must be None or a finite number"):
        RefineSettings(gain_cap=bad)


def test_a_bad_pipeline_refine_gain_cap_is_named():
    with pytest.raises(ConfigError, match=r"library\.refine_gain_cap"):
        validate(cfg(*TINY, "library.refine_gain_cap=0.5"))


def test_refine_gain_cap_hashes_as_before_it_when_null():
    c = cfg("experiment=divergence_study", "limits=angular_velocity")
    bare = OmegaConf.create(OmegaConf.to_container(c, resolve=True))
    del bare.library["refine_gain_cap"]
    assert config_hash(c) == config_hash(bare)
    assert config_hash(cfg("experiment=divergence_study", "library.refine_gain_cap=5")) != \
        config_hash(cfg("experiment=divergence_study"))


def test_the_pipelines_refine_gain_cap_is_build_librarys(tmp_path):
    over = ("library.size=11", "library.grow=[3,6]", f"library.refine_gain_cap={CAP}")
    spec = validate(cfg(*TINY, "runtime.store=null", *over))
    sw = run_swimmer(spec)
    lib, res = pl.build(spec, sw)
    ref_lib, ref = build_library(
        sw, 11, receding_settings(spec), limits=Limits(), seed=spec.library.seed,
        refine=RefineSettings(grow=(3, 6), episodes=spec.library.refine_episodes,
                              gain_cap=CAP),
        episodes=pl.refine_episodes(spec, sw, spec.library.seed))
    assert torch.equal(res.X, ref.X) and torch.equal(lib.z, ref_lib.z)
    # through a store, its steps under keys of their own: the uncapped build after it is the
    # one built without a store
    store = f"runtime.store={tmp_path / 'store'}"
    capped = validate(cfg(*TINY, store, *over))
    _, stored = pl.build(capped, sw)
    assert torch.equal(stored.X, res.X)
    _, plain = pl.build(validate(cfg(*TINY, store, *over[:2])), sw)
    _, fresh = pl.build(validate(cfg(*TINY, "runtime.store=null", *over[:2])), sw)
    assert torch.equal(plain.X, fresh.X) and not torch.equal(plain.X, res.X)
