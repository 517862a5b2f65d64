"""Tests written for mutants of rhddp/controller.py and rhddp/library.py that the other tests
let live (docs/testing.md, "Mutation testing")."""

from __future__ import annotations

import math

import pytest
import torch

from rhddp.controller import apply_limits
from rhddp.settings import Limits
from rhddp.swimmer import internal_slices

D = 4  # links
F64 = torch.float64


def _z(rel_rates) -> torch.Tensor:
    """An internal state whose joints' relative angular velocities are ``rel_rates``."""
    z = torch.zeros(1, 2 * D + 3, dtype=F64)
    w = torch.cat((torch.zeros(1, dtype=F64), torch.cumsum(torch.tensor(rel_rates, dtype=F64), 0)))
    z[0, internal_slices(D)["ANGVEL"]] = w
    return z


def test_a_joint_exactly_at_the_angular_velocity_limit_keeps_its_torque():
    """The limit acts on joints that *exceed* it (docs/design.md §5): a relative rate equal
    to the limit, pumping or not, leaves every torque unchanged."""
    u = torch.tensor([[-1.0, 1.0, 0.5]], dtype=F64)
    out = apply_limits(u, _z([2.0, 2.0, -2.0]), Limits(angular_velocity=2.0), D)
    assert torch.equal(out, u)


@pytest.mark.parametrize("torque", [0.1, 1e-3])
def test_a_small_braking_torque_beyond_the_limit_is_kept(torque):
    """Beyond the limit only a torque that speeds the joint up (``τ_j θ̂̇_j < 0``) is zeroed;
    a braking one is kept however small ``τ_j θ̂̇_j > 0`` is."""
    u = torch.tensor([[torque, -torque, 0.0]], dtype=F64)
    out = apply_limits(u, _z([3.0, -3.0, 0.0]), Limits(angular_velocity=2.0), D)
    assert torch.equal(out, u)


# ---------------------------------------------------------------- library.py
def test_the_wrapped_difference_lies_in_the_half_open_interval():
    """``wrap`` maps into ``(−p/2, p/2]`` (docs/design.md §5) also where rounding puts the
    remainder on ``p`` itself: just above ``p/2`` (and just below ``−p/2``) the result is
    inside the interval, within an ulp of the boundary (the same angle)."""
    from rhddp.library import wrapped_difference

    for p in (2 * math.pi, 0.5):
        half = p / 2
        d = torch.tensor([math.nextafter(half, math.inf), half, -half,
                          math.nextafter(-half, -math.inf)], dtype=F64)
        w = wrapped_difference(d, torch.zeros(4, dtype=F64), p)
        assert bool((w > -half).all() and (w <= half).all()), (p, w)
        # each is the same angle as d: a whole number of periods away
        turns = (d - w) / p
        torch.testing.assert_close(turns, turns.round(), rtol=0, atol=1e-12)


def test_a_period_below_one_is_still_periodic():
    """Any positive period wraps (``period > 0``): 0.5 on one column, 0 (plain) on another."""
    from rhddp.library import wrapped_difference

    period = torch.tensor([0.5, 0.0], dtype=F64)
    a = torch.tensor([1.1, 1.1], dtype=F64)
    w = wrapped_difference(a, torch.zeros(2, dtype=F64), period)
    torch.testing.assert_close(w, torch.tensor([0.1, 1.1], dtype=F64), rtol=0, atol=1e-15)


@pytest.mark.parametrize("points, method", [(2000, "brute"), (2001, "kdtree")])
def test_auto_searches_by_brute_force_up_to_2000_points(monkeypatch, points, method):
    """docs/design.md §5: libraries of up to 2000 points use the batched distances, larger
    ones the k-d tree."""
    from test_library import make_library

    lib = make_library(points=points)
    used = []
    for name in ("brute", "kdtree"):
        real = getattr(lib, f"_nearest_{name}")
        monkeypatch.setattr(lib, f"_nearest_{name}",
                            lambda *a, _n=name, _f=real: used.append(_n) or _f(*a))
    lib.nearest(lib.z[:3], method="auto")
    assert used == [method]


@pytest.mark.parametrize("method", ["brute", "kdtree"])
def test_equal_predicted_values_leave_the_nearest_of_the_k(method):
    """``k > 1`` keeps the highest predicted value among the k nearest, nearest first: with
    every value model zero (all predictions equal) that is the nearest point itself."""
    from test_library import make_library

    lib = make_library(points=60, seed=3)
    lib.V0.zero_(), lib.Vz.zero_(), lib.Vzz.zero_()
    g = torch.Generator().manual_seed(4)
    q = lib.z[:20] + 0.3 * torch.randn(20, lib.z.shape[1], generator=g, dtype=F64)
    assert torch.equal(lib.nearest(q, method, k=5), lib.nearest(q, method, k=1))
