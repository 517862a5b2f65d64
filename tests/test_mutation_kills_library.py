"""Tests written for mutants of rhddp/controller.py and rhddp/library.py that the other tests
let live (docs/testing.md, "Mutation testing")."""

from __future__ import annotations

import math
import os
import stat
from pathlib import Path

import numpy as np
import pytest
import torch

from rhddp.settings import Limits
from rhddp.swimmer import internal_slices
from rhddp.swimmer.system import apply_limits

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


@pytest.mark.parametrize("points, metric, k, method", [
    (2000, "raw", 1, "brute"), (2001, "raw", 1, "kdtree"), (2000, "wrapped", 2, "brute"),
    (2001, "wrapped", 2, "kdtree"), (100000, "wrapped", 1, "brute"),
    (100001, "folded", 1, "kdtree")])
def test_auto_searches_by_brute_force_up_to_its_limits(monkeypatch, points, metric, k, method):
    """docs/design.md §5: the torch search up to 2000 points, the compiled one (a wrapped
    metric, k = 1) up to 100000, the k-d tree above."""
    from test_library import make_library

    lib = make_library(points=points)
    used = []
    for name in ("brute", "kdtree"):
        real = getattr(lib, f"_nearest_{name}")
        monkeypatch.setattr(lib, f"_nearest_{name}",
                            lambda *a, _n=name, _f=real: used.append(_n) or _f(*a))
    lib.nearest(lib.z[:3], method="auto", metric=metric, k=k)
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


# ---------------------------------------------------------------- library.py: metadata, files
METADATA_KEYS = {"n_links", "link_length", "link_mass", "kn", "kt", "dt", "substeps", "cx", "cu"}


def _lib(points=12, **kw):
    from test_library import make_library

    return make_library(points=points, **kw)


def test_metadata_names_every_parameter_and_each_mismatch_is_refused():
    """swimmer_metadata: the swimmer's geometry, drag, dt, substeps and the reward weights under
    these names (docs/design.md §5); check_compatible refuses a change of any one of them,
    naming it, and ignores keys either side lacks."""
    from rhddp.swimmer import Swimmer
    from rhddp.swimmer.system import swimmer_metadata

    sw = Swimmer(3)
    meta = swimmer_metadata(sw, cx=1.5, cu=0.25)
    assert set(meta) == METADATA_KEYS
    lib = _lib()
    lib.metadata = dict(meta)
    lib.check_compatible(dict(meta))
    changed = {"link_length": [2.0, 1.0, 1.0], "link_mass": [1.0, 1.0, 3.0], "kn": 9.0,
               "kt": 0.05, "dt": 0.02, "substeps": 7, "cx": 1.0, "cu": 0.5, "n_links": 4}
    for key, value in changed.items():
        with pytest.raises(ValueError, match=rf"\b{key}="):
            lib.check_compatible(dict(meta, **{key: value}))
    lib.check_compatible({"kn": meta["kn"]})  # keys it lacks are not compared
    lib.metadata = {"n_links": 3}
    lib.check_compatible(dict(meta))


def test_check_metric_refuses_bools_and_non_integers():
    from rhddp.library import check_metric

    for bad in (True, False, 2.0, 0):
        with pytest.raises(ValueError, match="k"):
            check_metric("raw", bad)
    check_metric("raw", np.int64(2))


def test_the_constructor_requires_positive_scales_and_keeps_z_dtype():
    from test_library import make_library

    for scale in (0.0, -1.0):
        s = torch.ones(9, dtype=F64)
        s[4] = scale
        with pytest.raises(ValueError, match="scale"):
            make_library(scale=s)
    lib = _lib()
    lib2 = type(lib)(z=lib.z, u=lib.u, K=lib.K, period=lib.period.float(),
                     metadata=lib.metadata)
    assert lib2.period.dtype == F64 and lib2.trajectory.dtype == torch.long


def test_merge_keeps_every_field_and_numbers_trajectories_on():
    scale = torch.linspace(0.5, 2.0, 9, dtype=F64)
    period = torch.tensor([0, 0, 1.5, 2.5, 0, 0, 0, 0, 0], dtype=F64)

    def lib(points, seed):
        base = _lib(points=points, seed=seed)
        return type(base)(z=base.z, u=base.u, K=base.K, V0=base.V0, Vz=base.Vz, Vzz=base.Vzz,
                          trajectory=base.trajectory, scale=scale, period=period,
                          metadata=base.metadata)

    a, b = lib(12, 1), lib(8, 2)
    m = a.merge(b)
    for name in ("z", "u", "K", "V0", "Vz", "Vzz"):
        torch.testing.assert_close(getattr(m, name),
                                   torch.cat((getattr(a, name), getattr(b, name))), msg=name)
    assert m.trajectory.tolist() == a.trajectory.tolist() + (b.trajectory + 2).tolist()
    assert torch.equal(m.scale, a.scale) and torch.equal(m.period, a.period)
    empty = a.subset([])
    assert len(empty) == 0 and empty.merge(b).trajectory.tolist() == b.trajectory.tolist()


def test_subset_keeps_every_field_of_the_chosen_trajectories():
    lib = _lib(points=30, scale=torch.linspace(0.5, 2.0, 9, dtype=F64))
    s = lib.subset([2, 0])
    keep = (lib.trajectory == 0) | (lib.trajectory == 2)
    for name in ("z", "u", "K", "V0", "Vz", "Vzz", "trajectory"):
        assert torch.equal(getattr(s, name), getattr(lib, name)[keep]), name
    assert torch.equal(s.scale, lib.scale) and torch.equal(s.period, lib.period)


def test_difference_defaults_to_the_wrapped_metric():
    lib = _lib()
    z = lib.z[:4] + 2 * math.pi
    j = torch.arange(4)
    assert torch.equal(lib.difference(z, j), lib.difference(z, j, "wrapped"))
    assert not torch.equal(lib.difference(z, j), lib.difference(z, j, "raw"))


def test_queries_of_a_one_point_library_and_of_another_dtype():
    lib = _lib(points=12)
    one = lib.subset([0])
    one = type(lib)(z=one.z[:1], u=one.u[:1], K=one.K[:1], metadata=one.metadata)
    assert one.nearest(lib.z[:3]).tolist() == [0, 0, 0]
    q = lib.z[:5] + 0.01
    for method in ("brute", "kdtree"):
        assert torch.equal(lib.nearest(q.float(), method), lib.nearest(q, method))


def test_wrapped_difference_and_nearest_ignore_the_default_device():
    from rhddp.library import wrapped_difference

    lib = _lib()
    a, b = lib.z[:3] + 7.0, lib.z[3:6]
    expected = wrapped_difference(a, b, 2 * math.pi), lib.nearest(a, "brute")
    with torch.device("meta"):
        got = wrapped_difference(a, b, 2 * math.pi), lib.nearest(a, "brute")
    assert all(torch.equal(x, y) for x, y in zip(got, expected, strict=True))


@pytest.mark.parametrize("method", ["brute", "kdtree"])
def test_a_period_below_one_or_none_at_all_in_the_search(method):
    """Periods of 0.5 (below one) and libraries without any periodic coordinate, searched
    with the wrapped metric: the plain loop's answers."""
    from test_library import nearest_loop

    lib = _lib(points=40)
    g = torch.Generator().manual_seed(5)
    q = lib.z[:10] + 0.05 * torch.randn(10, 9, generator=g, dtype=F64)
    q[:, 2] += 5.0  # ten periods of 0.5: the same angle, far in plain distance
    period = torch.tensor([0.0, 0.0, 0.5, 0.5, 0, 0, 0, 0, 0], dtype=F64)
    p = type(lib)(z=lib.z, u=lib.u, K=lib.K, period=period, metadata=lib.metadata)
    got = p.nearest(q, method, metric="wrapped").tolist()
    assert got == nearest_loop(p, q, "wrapped") == list(range(10))
    assert nearest_loop(p, q, "raw") != got  # unwrapped, the shift would decide
    flat = type(lib)(z=lib.z, u=lib.u, K=lib.K, period=torch.zeros(9, dtype=F64),
                     metadata=lib.metadata)
    assert flat.nearest(q, method, metric="wrapped").tolist() == nearest_loop(flat, q, "raw")


def test_the_kdtree_folds_a_point_rounded_onto_its_box_back_to_zero():
    """A stored relative angle a hair below 0 wraps to the box size itself in floating point;
    it is the point at 0, nearest to a query at 0 (the brute force's answer)."""
    lib = _lib(points=3)
    z = torch.zeros(3, 9, dtype=F64)
    z[0, 2] = -1e-17  # REL_ANG column
    z[1, 3], z[2, 4] = 0.5, -0.5
    p = type(lib)(z=z, u=lib.u, K=lib.K, metadata=lib.metadata)
    q = torch.zeros(1, 9, dtype=F64)
    assert p.nearest(q, "kdtree").tolist() == p.nearest(q, "brute").tolist() == [0]


def test_save_writes_a_hidden_temp_file_beside_the_target_with_the_usual_mode(tmp_path,
                                                                              monkeypatch):
    """Atomic save: the temp file is ``.<name>.*.tmp`` in the target's folder (a rename
    within one folder), parent folders are made, and the file gets ``0o666 & ~umask``."""
    import rhddp.library as library

    seen = []
    real = library.tempfile.mkstemp

    def spy(**kw):
        fd, tmp = real(**kw)
        seen.append(Path(tmp))
        return fd, tmp

    monkeypatch.setattr(library.tempfile, "mkstemp", spy)
    path = tmp_path / "a" / "b" / "lib.npz"
    _lib().save(path)
    (tmp,) = seen
    assert tmp.parent == path.parent and tmp.name.startswith(".lib.npz.")
    assert tmp.name.endswith(".tmp") and not tmp.exists()
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask


def test_a_failed_save_leaves_no_temp_file_and_raises_the_failure(tmp_path, monkeypatch):
    import rhddp.library as library

    def fail(*a, **kw):
        raise OSError("disk full")

    monkeypatch.setattr(library.np, "savez", fail)
    with pytest.raises(OSError, match="disk full"):
        _lib().save(tmp_path / "lib.npz")
    assert list(tmp_path.iterdir()) == []


def test_load_names_a_missing_metadata_entry_and_honours_dtype(tmp_path):
    path = tmp_path / "nometa.npz"
    np.savez(path, z=np.zeros((1, 9)))
    with pytest.raises(ValueError, match=r"lacks \['metadata'\]") as err:
        type(_lib()).load(path)
    assert "corrupt" not in str(err.value)  # a missing entry is not called a damaged file
    lib = _lib()
    lib.trajectory[:] = 2**24 + 1  # not a float32
    lib.save(tmp_path / "lib.npz")
    back = type(lib).load(tmp_path / "lib.npz", dtype=torch.float32)
    assert back.z.dtype == torch.float32 and back.trajectory.tolist() == [2**24 + 1] * 12


# ---------------------------------------------------------------- controller.py
def test_the_library_controller_applies_its_limits():
    """``LibraryController(limits=...)``: its torques are those of the unlimited controller
    passed through apply_limits at the same states."""
    from rhddp.controller import LibraryController

    lib = _lib(points=20)
    g = torch.Generator().manual_seed(9)
    z = lib.z[:8] + torch.randn(8, 9, generator=g, dtype=F64)
    z[:, internal_slices(3)["ANGVEL"]] *= 4.0
    limits = Limits(torque=0.5, angular_velocity=1.0)
    free = LibraryController(lib)(z)
    out = LibraryController(lib, limits)(z)
    assert torch.equal(out.index, free.index)
    assert torch.equal(out.u, apply_limits(free.u, z, limits, 3))
    assert not torch.equal(out.u, free.u)

