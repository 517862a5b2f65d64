"""TrajectoryLibrary: nearest neighbour against a plain loop, save/load round trip, bad files.

Periodic angles (the wrapped metric, format-1 files, value-based choice): tests/test_periodic.py.
"""

from __future__ import annotations

import json
import math
import zipfile

import numpy as np
import pytest
import torch

from rhddp.library import FORMAT_VERSION, TrajectoryLibrary
from rhddp.swimmer import Swimmer
from rhddp.swimmer.coordinates import internal_dim
from rhddp.swimmer.params import CU, CX
from rhddp.swimmer.system import swimmer_metadata


def make_library(n_links=3, points=50, seed=0, scale=None) -> TrajectoryLibrary:
    g = torch.Generator().manual_seed(seed)
    nz, m = internal_dim(n_links), n_links - 1
    r = lambda *s: torch.randn(*s, generator=g, dtype=torch.float64)  # noqa: E731
    meta = swimmer_metadata(Swimmer(n_links), cx=CX, cu=CU)
    return TrajectoryLibrary(
        z=r(points, nz), u=r(points, m), K=r(points, m, nz), V0=r(points), Vz=r(points, nz),
        Vzz=r(points, nz, nz), trajectory=torch.arange(points) // 10, scale=scale,
        metadata=meta,
    )


def periodic_distance2(a, b, scale, period) -> float:
    """Squared distance of two points, one coordinate at a time in plain Python: each
    periodic coordinate (period > 0) takes the shorter way round its circle."""
    total = 0.0
    for x, y, s, p in zip(a.tolist(), b.tolist(), scale.tolist(), period.tolist(), strict=True):
        d = abs(x - y)
        if p > 0:
            d = math.fmod(d, p)
            d = min(d, p - d)
        total += (s * d) ** 2
    return total


def nearest_loop(lib: TrajectoryLibrary, q: torch.Tensor, metric: str = "raw") -> list[int]:
    period = lib.period if metric == "wrapped" else torch.zeros_like(lib.period)
    out = []
    for row in q:
        best, best_d = -1, float("inf")
        for j in range(len(lib)):
            dist = periodic_distance2(row, lib.z[j], lib.scale, period)
            if dist < best_d:
                best, best_d = j, dist
        out.append(best)
    return out


@pytest.mark.parametrize("metric", ["raw", "wrapped"])
@pytest.mark.parametrize("method", ["brute", "kdtree", "auto"])
def test_nearest_matches_plain_loop(method, metric):
    lib = make_library(points=80)
    q = torch.randn(30, lib.z.shape[1], generator=torch.Generator().manual_seed(1),
                    dtype=torch.float64)
    assert lib.nearest(q, method, metric=metric).tolist() == nearest_loop(lib, q, metric)


def test_kdtree_equals_brute_force_on_a_trajectory_like_library():
    """Clustered points along random walks (how library points lie), queries near them and
    far away: the KD-tree (sliding-midpoint splits) finds the same nearest points."""
    g = torch.Generator().manual_seed(5)
    nz = 23
    z = torch.cumsum(0.1 * torch.randn(30, 100, nz, generator=g, dtype=torch.float64), 1)
    lib = TrajectoryLibrary(z=z.reshape(-1, nz), u=torch.zeros(3000, 9, dtype=torch.float64),
                            K=torch.zeros(3000, 9, nz, dtype=torch.float64),
                            metadata={"n_links": 10})
    near = lib.z[torch.randint(0, 3000, (400,), generator=g)]
    q = torch.cat((near + 0.05 * torch.randn(400, nz, generator=g, dtype=torch.float64),
                   3.0 * torch.randn(100, nz, generator=g, dtype=torch.float64)))
    brute = lib.nearest(q, "brute")
    tree = lib.nearest(q, "kdtree")
    d = lambda idx: ((q - lib.z[idx]) ** 2).sum(-1)  # noqa: E731
    # the same nearest distances (brute force ranks by cdist, whose rounding differs from the
    # exact distances in a near-tie; an exact tie may pick another index)
    torch.testing.assert_close(d(tree), d(brute), rtol=1e-12, atol=0.0)
    assert (tree == brute).float().mean() > 0.99


@pytest.mark.parametrize("metric", ["raw", "wrapped"])
def test_nearest_scaled_metric_and_batch_shape(metric):
    scale = torch.linspace(0.1, 3.0, 9, dtype=torch.float64)
    lib = make_library(scale=scale)
    q = torch.randn(4, 5, 9, generator=torch.Generator().manual_seed(2), dtype=torch.float64)
    idx = lib.nearest(q, metric=metric)
    assert idx.shape == (4, 5)
    assert idx.flatten().tolist() == nearest_loop(lib, q.reshape(-1, 9), metric)
    # a stored point is its own nearest neighbour
    assert lib.nearest(lib.z[7]).item() == 7


def test_save_load_round_trip_exact(tmp_path):
    lib = make_library(scale=torch.full((9,), 0.5, dtype=torch.float64))
    path = lib.save(tmp_path / "lib.npz")
    back = TrajectoryLibrary.load(path, expect=swimmer_metadata(Swimmer(3), cx=CX, cu=CU))
    for name in ("z", "u", "K", "V0", "Vz", "Vzz", "trajectory", "scale", "period"):
        assert torch.equal(getattr(back, name), getattr(lib, name)), name
    assert back.metadata["n_links"] == 3
    assert back.metadata["format_version"] == FORMAT_VERSION == 2
    assert not list(tmp_path.glob(".*tmp")), "temporary file left behind"


def test_load_for_other_swimmer_fails(tmp_path):
    path = make_library(n_links=5).save(tmp_path / "five.npz")
    with pytest.raises(ValueError, match="n_links=5.*n_links=6"):
        TrajectoryLibrary.load(path, expect=swimmer_metadata(Swimmer(6), cx=CX, cu=CU))
    with pytest.raises(ValueError, match="cu"):
        TrajectoryLibrary.load(path, expect=swimmer_metadata(Swimmer(5), cx=CX, cu=0.1))


def test_truncated_and_foreign_files_fail_clearly(tmp_path):
    path = make_library().save(tmp_path / "lib.npz")
    data = path.read_bytes()
    (tmp_path / "cut.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="corrupt or truncated"):
        TrajectoryLibrary.load(tmp_path / "cut.npz")
    (tmp_path / "text.npz").write_text("not a library")
    with pytest.raises(ValueError, match="corrupt or truncated"):
        TrajectoryLibrary.load(tmp_path / "text.npz")
    with pytest.raises(FileNotFoundError, match="no library file"):
        TrajectoryLibrary.load(tmp_path / "missing.npz")


def test_wrong_version_or_missing_fields_fail(tmp_path):
    lib = make_library()
    arrays = {k: getattr(lib, k).numpy() for k in ("z", "u", "K", "V0", "Vz", "Vzz",
                                                     "trajectory", "scale")}
    meta = dict(lib.metadata, format_version=99, coordinates="internal")
    np.savez(tmp_path / "v99.npz", **arrays, metadata=np.array(json.dumps(meta)))
    with pytest.raises(ValueError, match="format_version 99"):
        TrajectoryLibrary.load(tmp_path / "v99.npz")
    del arrays["K"]
    meta["format_version"] = 1
    np.savez(tmp_path / "noK.npz", **arrays, metadata=np.array(json.dumps(meta)))
    with pytest.raises(ValueError, match="lacks \\['K'\\]"):
        TrajectoryLibrary.load(tmp_path / "noK.npz")
    # shape mismatch inside an otherwise valid archive
    arrays["K"] = np.zeros((3, 2, 9))
    np.savez(tmp_path / "badK.npz", **arrays, metadata=np.array(json.dumps(meta)))
    with pytest.raises(ValueError, match="field K must have shape"):
        TrajectoryLibrary.load(tmp_path / "badK.npz")
    assert zipfile.is_zipfile(tmp_path / "badK.npz")


def test_merge_and_subset():
    a, b = make_library(points=20, seed=0), make_library(points=30, seed=1)
    ab = a.merge(b)
    assert len(ab) == 50 and ab.n_trajectories == a.n_trajectories + b.n_trajectories
    assert torch.equal(ab.z[20:], b.z)
    assert torch.equal(ab.subset([0]).z, a.z[:10])
    with pytest.raises(ValueError, match="n_links"):
        a.merge(make_library(n_links=4))


def test_constructor_validates_shapes():
    lib = make_library()
    with pytest.raises(ValueError, match="field u must have shape"):
        TrajectoryLibrary(z=lib.z, u=lib.u[:, :1], K=lib.K, metadata=lib.metadata)
    with pytest.raises(ValueError, match="columns"):
        TrajectoryLibrary(z=lib.z[:, :5], u=lib.u, K=lib.K, metadata=lib.metadata)
    bad = lib.z.clone()
    bad[0, 0] = float("nan")
    with pytest.raises(ValueError, match="NaN"):
        TrajectoryLibrary(z=bad, u=lib.u, K=lib.K, metadata=lib.metadata)
