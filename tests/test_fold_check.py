"""The fold check's policy variants (analysis.studies.divergence.fold_check, the diagnostic
behind the folded metric's default; ``evaluate.fold_from``, ``evaluate.fold``): each
variant's ``dz`` against hand-worked values, the controller applying it, bad values named, and
the study page's table against the check's files."""

from __future__ import annotations

import math
import re

import pytest
import torch
from test_periodic import coiled_library

from rhddp.controller import LibraryController
from rhddp.library import FOLDS, folded_difference, wrapped_difference
from rhddp.swimmer.coordinates import internal_slices

F64 = torch.float64


def test_the_fold_and_the_clip_change_only_the_angle_part_of_dz():
    """The fold check's policy variants (``evaluate.fold_from``, ``evaluate.fold``) as the
    library computes them, against hand-worked values; the search is the same."""
    d = 4
    lib = coiled_library(d, trajectories=3, points=20)
    rel = internal_slices(d)["REL_ANG"]
    j = torch.arange(0, len(lib), 4)
    z = lib.z[j].clone()
    offsets = torch.tensor([0.3, 2.0, -2.9], dtype=F64)  # inside, beyond c·π, near -π
    z[:, rel] += offsets
    z[:, 0] += 5.0  # a non-periodic coordinate far off: untouched by every variant
    w = wrapped_difference(z, lib.z[j], lib.period)
    fo = lib.difference(z, j, "folded", fold_from=0.5)
    torch.testing.assert_close(fo, folded_difference(z, lib.z[j], lib.period, 0.5))
    # by hand: 0.3 stays, 2.0 -> (π/2)(π - 2)/(π/2), -2.9 -> -(π - 2.9)
    torch.testing.assert_close(fo[0, rel], torch.tensor([0.3, math.pi - 2.0, -(math.pi - 2.9)],
                                                        dtype=F64), rtol=0, atol=1e-12)
    cl = lib.difference(z, j, "folded", fold_from=0.5, fold="clip")
    torch.testing.assert_close(cl[0, rel], torch.tensor([0.3, math.pi / 2, -math.pi / 2],
                                                        dtype=F64), rtol=0, atol=1e-12)
    for dz in (fo, cl):
        torch.testing.assert_close(dz[:, 0], w[:, 0], rtol=0, atol=0)
        assert torch.equal(dz[:, rel.stop:], w[:, rel.stop:])
    # the default is the fold from FOLD_FROM
    assert torch.equal(lib.difference(z, j), folded_difference(z, lib.z[j], lib.period))
    # the controller applies its fold to the policy; the search is the library's own
    q = z + 0.01
    for fold in FOLDS:
        c = LibraryController(lib, fold_from=0.5, fold=fold)
        out = c(q)
        assert torch.equal(out.index, lib.nearest(q, metric="wrapped"))
        dz = lib.difference(q, out.index, "folded", fold_from=0.5, fold=fold)
        policy = lib.u[out.index] + (lib.K[out.index] @ dz[..., None])[..., 0]
        torch.testing.assert_close(out.u, policy)
    for bad in ({"fold": "sine"}, {"fold_from": 1.0}, {"fold_from": 0.0}):
        with pytest.raises(ValueError, match="fold"):
            LibraryController(lib, **bad)
    with pytest.raises(ValueError, match="fold must be one of"):
        folded_difference(z, lib.z[j], lib.period, 0.5, "sine")


def test_the_pipeline_names_and_the_librarys_agree():
    from experiments import config as C
    from rhddp.library import FOLD_FROM

    assert C.FOLDS == FOLDS and C.FOLD_FROM == FOLD_FROM
    assert C.LATER_KEYS[("evaluate", "fold_from")] == FOLD_FROM
    assert C.LATER_KEYS[("evaluate", "fold")] == FOLDS[0]


def test_the_study_page_quotes_the_fold_check_files():
    """The table of docs/studies/divergence.md's fold paragraph against the JSON files it
    links."""
    import json
    from pathlib import Path

    repo = Path(__file__).resolve().parents[1]
    runs = {}
    runs.update(json.loads((repo / "docs" / "results" / "fold_check_d10_s0.json").read_text())[
        "variants"])
    rows = {"wrapped": "wrapped", "folded from 0.75π": "folded:0.75",
            "folded from 0.6π (the default)": "folded:0.6", "folded from 0.5π": "folded:0.5",
            "clipped at ±0.75π": "clipped:0.75", "clipped at ±0.5π": "clipped:0.5"}
    page = (repo / "docs" / "studies" / "divergence.md").read_text()
    seen = 0
    for line in page.splitlines():
        m = re.match(r"\s*\| (.+?) \| (\d+) \| (\d+) \| ([\d.]+) % \|$", line)
        if not m:
            continue
        label = next((v for k, v in rows.items() if m.group(1).startswith(k)), None)
        if label is None:
            continue
        r = runs[label]
        assert int(m.group(2)) == r["none"]["diverged"], line
        assert int(m.group(3)) == r["angular velocity 2 rad/s"]["diverged"], line
        assert float(m.group(4)) == round(100 * r["none"]["by_size"]["21"]["reached_fraction"],
                                          1), line
        seen += 1
    assert seen == len(rows)
