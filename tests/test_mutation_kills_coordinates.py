"""Tests written for mutants of rhddp/swimmer/coordinates.py that the other tests let live
(docs/testing.md, "Mutation testing")."""

from __future__ import annotations

import math

import torch

from rhddp.swimmer import Swimmer
from rhddp.swimmer.coordinates import from_internal, internal_dim, to_internal

F64 = torch.float64


def test_check_false_does_not_validate():
    """``check=False`` skips validation (the closed loop's fast path): a non-finite state or
    internal state is mapped, NaN in NaN out, instead of raising."""
    sw = Swimmer(3)
    x = sw.straight_state(batch_shape=(2,))
    x[1, 0] = math.nan
    z = to_internal(sw, x, torch.zeros(2, 2, dtype=F64), check=False)
    assert bool(torch.isfinite(z[0]).all()) and bool(torch.isnan(z[1, :2]).all())
    zz = torch.zeros(2, internal_dim(3), dtype=F64)
    zz[1, 2] = math.nan
    x2, _ = from_internal(sw, zz, check=False)
    assert bool(torch.isfinite(x2[0]).all()) and bool(torch.isnan(x2[1]).any())


def test_a_pose_given_as_a_list_is_taken_in_the_swimmers_dtype():
    """pose [0.1, 0.2, 0.3] (not float32 numbers) places the swimmer exactly as the float64
    tensor of the same values, with or without checks."""
    sw = Swimmer(3)
    g = torch.Generator().manual_seed(0)
    z = torch.randn(internal_dim(3), generator=g, dtype=F64)
    for check in (True, False):
        a = from_internal(sw, z, [0.1, 0.2, 0.3], check=check)
        b = from_internal(sw, z, torch.tensor([0.1, 0.2, 0.3], dtype=F64), check=check)
        for u, v in zip(a, b, strict=True):
            assert u.dtype == F64 and torch.equal(u, v)


def test_internal_and_pose_batches_broadcast_both_ways():
    """One internal state with four poses gives four swimmers; a (2, 3) batch of internal
    states with three poses broadcasts along the last batch axis."""
    sw = Swimmer(3)
    g = torch.Generator().manual_seed(1)
    z = torch.randn(internal_dim(3), generator=g, dtype=F64)
    poses = torch.randn(4, 3, generator=g, dtype=F64)
    x, target = from_internal(sw, z, poses)
    assert x.shape == (4, sw.state_dim) and target.shape == (4, 2)
    torch.testing.assert_close(to_internal(sw, x, target), z.expand(4, -1), rtol=1e-12,
                               atol=1e-12)
    zs = torch.randn(2, 3, internal_dim(3), generator=g, dtype=F64)
    x, target = from_internal(sw, zs, poses[:3])
    assert x.shape == (2, 3, sw.state_dim)
    torch.testing.assert_close(to_internal(sw, x, target), zs, rtol=1e-12, atol=1e-12)

