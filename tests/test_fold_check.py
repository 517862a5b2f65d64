"""analysis.studies.divergence.fold_check's policy variants (the diagnostic behind the folded
metric's default): each variant's ``dz`` against hand-worked values, and bad variants named in
the error."""

from __future__ import annotations

import math
import re

import pytest
import torch
from test_periodic import coiled_library

from analysis.studies.divergence.fold_check import parse_variant, variant_library
from rhddp.library import folded_difference, wrapped_difference
from rhddp.swimmer.coordinates import internal_slices

F64 = torch.float64


def test_parse_variant_accepts_the_three_kinds_and_names_a_bad_one():
    assert parse_variant("wrapped") == ("wrapped", None)
    assert parse_variant("folded:0.6") == ("folded", 0.6)
    assert parse_variant("clipped:0.25") == ("clipped", 0.25)
    for bad in ("folded", "wrapped:0.5", "sine:0.5", "folded:x", "clipped:1.5", "folded:0"):
        with pytest.raises(ValueError, match=re.escape(repr(bad))):
            parse_variant(bad)


def test_variant_libraries_change_only_the_angle_part_of_dz():
    d = 4
    lib = coiled_library(d, trajectories=3, points=20)
    rel = internal_slices(d)["REL_ANG"]
    j = torch.arange(0, len(lib), 4)
    z = lib.z[j].clone()
    offsets = torch.tensor([0.3, 2.0, -2.9], dtype=F64)  # inside, beyond c·π, near -π
    z[:, rel] += offsets
    z[:, 0] += 5.0  # a non-periodic coordinate far off: untouched by every variant
    w = wrapped_difference(z, lib.z[j], lib.period)
    assert variant_library(lib, "wrapped", None) is lib
    fo = variant_library(lib, "folded", 0.5).difference(z, j)
    torch.testing.assert_close(fo, folded_difference(z, lib.z[j], lib.period, 0.5))
    # by hand: 0.3 stays, 2.0 -> (π/2)(π - 2)/(π/2), -2.9 -> -(π - 2.9)
    torch.testing.assert_close(fo[0, rel], torch.tensor([0.3, math.pi - 2.0, -(math.pi - 2.9)],
                                                        dtype=F64), rtol=0, atol=1e-12)
    cl = variant_library(lib, "clipped", 0.5).difference(z, j)
    torch.testing.assert_close(cl[0, rel], torch.tensor([0.3, math.pi / 2, -math.pi / 2],
                                                        dtype=F64), rtol=0, atol=1e-12)
    for dz in (fo, cl):
        torch.testing.assert_close(dz[:, 0], w[:, 0], rtol=0, atol=0)
        assert torch.equal(dz[:, rel.stop:], w[:, rel.stop:])
    # the search is the library's own
    q = z + 0.01
    assert torch.equal(variant_library(lib, "clipped", 0.5).nearest(q, metric="wrapped"),
                       lib.nearest(q, metric="wrapped"))


def test_the_study_page_quotes_the_fold_check_files():
    """The table of docs/studies/divergence.md's fold paragraph against the JSON files it
    links."""
    import json
    from pathlib import Path

    repo = Path(__file__).resolve().parents[1]
    runs = {}
    for name in ("fold_check_d10_s0.json", "fold_check_d10_s0_base.json"):
        runs.update(json.loads((repo / "docs" / "results" / name).read_text())["variants"])
    rows = {"wrapped": "wrapped", "folded from 0.75π": "folded:0.75",
            "folded from 0.6π (the default)": "folded:0.6", "folded from 0.5π": "folded:0.5",
            "clipped at ±0.5π": "clipped:0.5"}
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
