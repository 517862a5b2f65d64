"""The library controller's gain cap (docs/design.md §5, "Gain cap"): no point's gain acts with
a spectral norm above ``gain_cap`` times the library's median, in the API
(:class:`rhddp.controller.LibraryController`, :meth:`rhddp.library.TrajectoryLibrary.
gain_factors`) and the pipeline (``evaluate.gain_cap``).

Ground truths: gains built with known spectral norms (a scaled matrix of norm 1), the policy
``u_j + c K_j dz`` written out by hand, and a closed loop whose one planted outlier gain
commands a torque beyond the divergence bound."""

from __future__ import annotations

import math

import pytest
import torch
from omegaconf import OmegaConf
from test_library import make_library
from test_study_checks import cfg

from experiments import config as C
from experiments.config import ConfigError, config_hash, validate
from rhddp.controller import LibraryController
from rhddp.library import GAIN_CAP
from rhddp.simulate import FixedTargets, simulate
from rhddp.swimmer import Swimmer

F64 = torch.float64


def _library_with_norms(norms, n_links=3, seed=0):
    """A library whose point ``j`` has the gain ``norms[j] · E`` with ``|E|₂ = 1``."""
    lib = make_library(n_links=n_links, points=len(norms), seed=seed)
    m, nz = lib.K.shape[1:]
    E = torch.zeros(m, nz, dtype=F64)
    E[0, 0], E[1, 3] = 0.6, 0.8  # orthogonal rows, made of spectral norm 1 below
    E = E / torch.linalg.matrix_norm(E, ord=2)
    lib.K = torch.tensor(norms, dtype=F64)[:, None, None] * E
    return lib, E


def test_the_pipeline_restates_the_library_default():
    assert C.GAIN_CAP == GAIN_CAP == 5.0
    assert LibraryController(make_library()).gain_cap == GAIN_CAP


def test_factors_bring_outliers_down_to_the_cap_times_the_median():
    lib, _ = _library_with_norms([1.0, 2.0, 3.0, 4.0, 5.0, 100.0, 31.0])  # median 4
    f = lib.gain_factors(5.0)
    expected = torch.tensor([1, 1, 1, 1, 1, 20 / 100, 20 / 31], dtype=F64)
    torch.testing.assert_close(f, expected)
    capped = torch.linalg.matrix_norm(lib.K * f[:, None, None], ord=2)
    torch.testing.assert_close(capped, torch.tensor([1, 2, 3, 4, 5, 20, 20], dtype=F64))
    assert torch.equal(lib.gain_factors(None), torch.ones(7, dtype=F64))
    assert torch.equal(lib.gain_factors(100.0), torch.ones(7, dtype=F64))


def test_a_library_of_open_loop_points_is_left_as_it_is():
    """Median gain 0 (most points without feedback): no cap, the few gains kept."""
    lib, _ = _library_with_norms([0.0, 0.0, 0.0, 7.0])
    assert torch.equal(lib.gain_factors(10.0), torch.ones(4, dtype=F64))


def test_the_controller_scales_only_the_feedback_of_the_capped_point():
    lib, E = _library_with_norms([1.0, 1.0, 1.0, 1.0, 50.0])
    g = torch.Generator().manual_seed(3)
    dz = 1e-3 * torch.randn(5, lib.z.shape[1], generator=g, dtype=F64)
    z = lib.z + dz  # each query next to its own point
    capped = LibraryController(lib, metric="raw")(z)
    plain = LibraryController(lib, metric="raw", gain_cap=None)(z)
    assert capped.index.tolist() == plain.index.tolist() == [0, 1, 2, 3, 4]
    c = torch.tensor([1, 1, 1, 1, GAIN_CAP / 50], dtype=F64)  # the default cap
    by_hand = lib.u + c[:, None] * (lib.K @ dz[..., None])[..., 0]
    torch.testing.assert_close(capped.u, by_hand)
    torch.testing.assert_close(plain.u, lib.u + (lib.K @ dz[..., None])[..., 0])
    assert torch.equal(capped.u[:4], plain.u[:4]) and not torch.equal(capped.u[4], plain.u[4])


@pytest.mark.parametrize("bad", [0.5, 0.0, -3.0, math.nan, math.inf, True, "10"])
def test_a_bad_cap_is_refused_naming_it(bad):
    with pytest.raises(ValueError, match="gain cap"):
        LibraryController(make_library(), gain_cap=bad)
    with pytest.raises(ValueError, match="gain cap"):
        make_library().gain_factors(bad)


def test_a_planted_outlier_gain_diverges_without_the_cap_and_not_with_it():
    """Three links, straight at rest, target 3 m away; nine library points along the target
    offset's first coordinate, 2 apart, the query 0.5 from point 4. Every gain is small but
    point 4's, 1000 times the others: uncapped, its feedback commands 500 N m at once, past
    the 100 N m divergence bound; capped at the default 5 times the median it commands
    2.5 N m and the torques stay bounded for 40 steps."""
    from rhddp.system import as_system

    sw = Swimmer(3)
    coords = as_system(sw).coordinates
    x0 = torch.zeros(1, sw.state_dim, dtype=F64)
    target = torch.tensor([[3.0, 0.0]], dtype=F64)
    zq = coords.to_stored(x0, target)[0]
    lib = make_library(n_links=3, points=9, seed=1)
    e0 = torch.zeros_like(zq)
    e0[0] = 1.0
    lib.z = zq - 0.5 * e0 + 2.0 * (torch.arange(9, dtype=F64) - 4)[:, None] * e0
    lib.u = torch.zeros_like(lib.u)
    lib.K = torch.zeros_like(lib.K)
    lib.K[:, :, 0] = 1.0  # |K_j|₂ = sqrt(2)
    lib.K[4, :, 0] = 1000.0
    first = LibraryController(lib, metric="raw", gain_cap=None)(zq[None])
    assert int(first.index) == 4
    torch.testing.assert_close(first.u, torch.full((1, 2), 500.0, dtype=F64))
    # capped at GAIN_CAP times the median: c = GAIN_CAP / 1000 of the 1000 · 0.5
    torch.testing.assert_close(LibraryController(lib, metric="raw")(zq[None]).u,
                               torch.full((1, 2), 0.5 * GAIN_CAP, dtype=F64))
    free = simulate(sw, LibraryController(lib, metric="raw", gain_cap=None), x0,
                    FixedTargets(target), 40)
    capped = simulate(sw, LibraryController(lib, metric="raw"), x0, FixedTargets(target), 40)
    assert bool(free.diverged.all()) and int(free.diverged_step[0]) == 0
    assert not bool(capped.diverged.any())
    assert float(capped.actions.abs().max()) < 100.0


def test_the_pipeline_key_is_checked_and_passed_to_the_controller():
    from experiments import pipeline as pl

    with pytest.raises(ConfigError, match=r"evaluate\.gain_cap"):
        validate(cfg("experiment=tiny", "evaluate.gain_cap=0.5"))
    spec = validate(cfg("experiment=tiny", "evaluate.gain_cap=4"))
    assert spec.evaluate.gain_cap == 4.0
    ctl = pl._controller(spec, Swimmer(spec.swimmer.n_links), make_library(
        n_links=spec.swimmer.n_links))
    assert ctl.gain_cap == 4.0
    off = validate(cfg("experiment=tiny", "evaluate.gain_cap=null"))
    assert off.evaluate.gain_cap is None
    assert validate(cfg("experiment=tiny")).evaluate.gain_cap == GAIN_CAP


def test_runs_before_the_key_hash_and_read_as_uncapped(tmp_path):
    """The study's presets pin ``gain_cap: null``: their runs keep their hashes (the key left
    out at its old value) and a saved config without the key reads as null, not today's
    default."""
    from experiments.readers import run_config

    c = cfg("experiment=divergence_study")
    assert c.evaluate.gain_cap is None
    bare = OmegaConf.create(OmegaConf.to_container(c, resolve=True))
    del bare.evaluate["gain_cap"]
    assert config_hash(c) == config_hash(bare)
    assert config_hash(cfg("experiment=divergence_study", "evaluate.gain_cap=10")) != \
        config_hash(c)
    OmegaConf.save(bare, tmp_path / "config.yaml")
    assert run_config(tmp_path).evaluate.gain_cap is None


# ---------------------------------------------------------------- the study's reading of it
def test_the_growth_study_keeps_capped_runs_apart_and_the_cap_study_reproduces_a_run(tmp_path):
    """A tiny study run with ``evaluate.gain_cap=10`` is the kind ``plain_capped``, one with
    the default cap of 5 ``plain_cap5``, never pooled with the uncapped run of the same
    library; analysis.studies.gain_cap's uncapped re-simulation of the uncapped run gives
    that run's own episodes table, its cap-10 re-simulation the capped run's, and the cap-5
    run re-simulated with its own cap (``kinds=``) itself; its outlier count is the store's
    gains of the current result version counted by hand."""
    import numpy as np
    from test_study_limit_checks import _run

    from analysis.studies import gain_cap, library_growth
    from experiments.readers import read_runs

    grow = ["library.refine_fraction=0.5", "library.refine_episodes=8", "library.grow=[2,3]",
            "library.size=3", "library.seed=1"]
    runs = {cap: _run(tmp_path, "library_growth", *grow, f"evaluate.gain_cap={cap}")
            for cap in ("null", "10", "5")}
    eps = {cap: read_runs([r]) for cap, r in runs.items()}
    got = library_growth.table(tmp_path, 3, seeds=(1,))
    by_kind = {r["kind"]: r for r in got["rows"]}
    assert set(by_kind) == {"plain", "plain_capped", "plain_cap5"}
    for cap, kind in (("null", "plain"), ("10", "plain_capped"), ("5", "plain_cap5")):
        assert by_kind[kind]["episodes"] == len(eps[cap])
        assert by_kind[kind]["reached"] == int(np.isfinite(eps[cap].time_to_target).sum())
    rows = gain_cap.caps(tmp_path, 3, {3}, (1,), [None, 10.0])
    assert [(r["kind"], r["cap"]) for r in rows] == [("plain", None), ("plain", 10.0)]
    for r, cap in zip(rows, ("null", "10"), strict=True):
        assert r["episodes"] == len(eps[cap])
        assert r["reached"] == int(np.isfinite(eps[cap].time_to_target).sum())
        assert r["diverged"] == int(eps[cap].diverged.sum())
    (own,) = gain_cap.caps(tmp_path, 3, {3}, (1,), [5.0], kinds=("plain_cap5",))
    assert own["kind"] == "plain_cap5" and own["episodes"] == len(eps["5"])
    assert own["reached"] == int(np.isfinite(eps["5"].time_to_target).sum())
    assert own["diverged"] == int(eps["5"].diverged.sum())
    # outliers: by hand over the store's entries
    norms = []
    for npz in sorted((tmp_path / "store").glob("objects/*/*.npz")):
        with np.load(npz) as z:
            if "K" in z and "status" in z:
                n = np.linalg.norm(z["K"], ord=2, axis=(1, 2))
                norms.append(n / np.median(n))
    (row,) = gain_cap.outliers(tmp_path / "store", 3)
    assert row["trajectories"] == len(norms) > 0
    rel = np.concatenate(norms)
    for o in row["outliers"]:
        assert o["points"] == int((rel > o["factor"]).sum())
    assert "| plain | none | 3 | 10 |" in gain_cap.markdown({"outliers": [row], "caps": rows})
    # entries of another result version are not counted
    assert gain_cap.outliers(tmp_path / "store", 3, version=1) == []
