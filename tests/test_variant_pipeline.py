"""The RLPy/GRL variant as pipeline runs (``variant`` section, ``experiment=divergence_rlpy``):
the config's names agree with the library's, a variant run builds its swimmer with the
variant's equations and its receding settings with the variant's reward, its trajectories are
not the exact ones' (different store keys and different controls), a bad value is named, and
runs without the section hash as before it existed."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from experiments import config as C
from experiments.config import ConfigError, config_hash, receding_settings, run_swimmer, validate
from experiments.library_builder import trajectory_spec
from experiments.store import key_of

CONF = str(Path(C.__file__).resolve().parents[1] / "conf")
SMALL = ["swimmer.n_links=3", "library.size=1", "receding.horizon=10", "receding.steps=3",
         "runtime.store=null"]


def cfg(*overrides: str):
    with initialize_config_dir(version_base="1.3", config_dir=CONF):
        return compose("config", overrides=list(overrides))


def test_names_agree_with_the_library():
    from rhddp.swimmer.model import EQUATIONS
    from rhddp.swimmer.reward import REWARD_FORMS

    assert C.EQUATIONS == EQUATIONS and C.REWARD_FORMS == REWARD_FORMS


def test_the_preset_runs_the_variant():
    spec = validate(cfg("experiment=divergence_rlpy", *SMALL))
    assert (spec.variant.equations, spec.variant.reward_form) == ("rlpy", "rlpy")
    assert run_swimmer(spec).equations == "rlpy"
    assert receding_settings(spec).reward_form == "rlpy"
    plain = validate(cfg("experiment=divergence_study", *SMALL))
    assert plain.variant is None and run_swimmer(plain).equations == "exact"
    assert receding_settings(plain).reward_form == "paper"


def test_variant_trajectories_are_their_own():
    """The store keys of one task differ by equations and by reward; the built controls too
    (the libraries of the four variants share no trajectory)."""
    from experiments import pipeline as pl

    # horizon 40: at N = 10 standing still is the optimum, whatever the reward's form
    specs = {(eq, rw): validate(cfg("experiment=divergence_rlpy", f"variant.equations={eq}",
                                    f"variant.reward_form={rw}", *SMALL, "receding.horizon=40"))
             for eq in ("exact", "rlpy") for rw in ("paper", "rlpy")}
    x0, target = torch.zeros(10, dtype=torch.float64), torch.tensor([5.0, 0.0])
    keys = {v: key_of(trajectory_spec(run_swimmer(s), receding_settings(s), x0, target, 0))
            for v, s in specs.items()}
    assert len(set(keys.values())) == 4
    U = {v: pl.build(s, run_swimmer(s))[1].U for v, s in specs.items()}
    for a in U:
        for b in U:
            if a != b:
                assert not torch.allclose(U[a], U[b]), (a, b)


@pytest.mark.parametrize("override", ["variant.equations=grl", "variant.reward_form=com"])
def test_bad_values_are_named(override):
    key = override.split("=")[0]
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        validate(cfg("experiment=divergence_rlpy", override))


def test_runs_without_the_section_hash_as_before():
    c = cfg("experiment=divergence_study")
    bare = OmegaConf.create(OmegaConf.to_container(c, resolve=True))
    del bare["variant"]
    assert config_hash(c) == config_hash(bare)
    # a set section is in the hash, even with the values a null one stands for
    exact = cfg("experiment=divergence_rlpy", "variant.equations=exact",
                "variant.reward_form=paper")
    none = exact.copy()
    none.variant = None
    assert config_hash(exact) != config_hash(none)
