"""Periodic relative angles (docs/design.md §5, issue 14 item 1): the wrapped metric of the
library's search, the policy's and the value model's ``z − z_j``, format-1 library files, the
value-based choice among the k nearest, the evaluate config's keys, and the environments'
observation options.

Ground truths: plain-Python periodic distances (tests/test_library.py), ``torch.cdist`` for
the raw metric, ``math.remainder`` for the wrapped difference.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch
from test_library import make_library, nearest_loop, periodic_distance2

from experiments.config import LIBRARY_METRICS, ConfigError, EvaluateConfig
from rhddp.controller import LibraryController
from rhddp.library import (
    FOLD_FROM,
    METRICS,
    TrajectoryLibrary,
    angle_period,
    folded_difference,
    wrapped_difference,
)
from rhddp.swimmer import Swimmer
from rhddp.swimmer.coordinates import internal_dim, internal_slices
from rhddp.swimmer.params import CU, CX
from rhddp.swimmer.system import swimmer_metadata

TWO_PI = 2 * math.pi
F64 = torch.float64


def _gen(seed):
    return torch.Generator().manual_seed(seed)


def coiled_library(n_links=5, trajectories=10, points=60, seed=0, scale=None):
    """Points along random walks whose relative angles drift well beyond ±π (coiled
    bodies, as in turn-around trajectories), with random local models."""
    g = _gen(seed)
    nz, m = internal_dim(n_links), n_links - 1
    steps = 0.15 * torch.randn(trajectories, points, nz, generator=g, dtype=F64)
    steps[..., internal_slices(n_links)["REL_ANG"]] += 0.1  # drift: up to ~6 rad
    z = torch.cumsum(steps, 1).reshape(-1, nz)
    P = len(z)
    r = lambda *s: torch.randn(*s, generator=g, dtype=F64)  # noqa: E731
    return TrajectoryLibrary(
        z=z, u=r(P, m), K=r(P, m, nz), V0=r(P), Vz=r(P, nz), Vzz=r(P, nz, nz),
        trajectory=torch.arange(P) // points, scale=scale,
        metadata=swimmer_metadata(Swimmer(n_links), cx=CX, cu=CU),
    )


# ---------------------------------------------------------------------- the helper
def test_wrapped_difference_against_math_remainder():
    g = _gen(0)
    a = 20 * torch.randn(500, 3, generator=g, dtype=F64)
    b = 20 * torch.randn(500, 3, generator=g, dtype=F64)
    period = torch.tensor([0.0, TWO_PI, 3.0], dtype=F64)
    w = wrapped_difference(a, b, period)
    assert torch.equal(w[:, 0], a[:, 0] - b[:, 0])  # not periodic: untouched
    for col, p in ((1, TWO_PI), (2, 3.0)):
        expect = [math.remainder(x, p) for x in (a[:, col] - b[:, col]).tolist()]
        torch.testing.assert_close(w[:, col], torch.tensor(expect, dtype=F64), rtol=0,
                                   atol=1e-12)
        assert bool((w[:, col] > -p / 2).all() and (w[:, col] <= p / 2).all())
    # the half-open interval: ±π both map to +π
    both = wrapped_difference(torch.tensor([math.pi, -math.pi, 3 * math.pi], dtype=F64), 0.0,
                              TWO_PI)
    assert both.tolist() == pytest.approx([math.pi] * 3, abs=1e-12)
    assert bool((both > 0).all())


def test_angle_period_marks_the_relative_angles():
    for d in (2, 3, 5, 10):
        p = angle_period(d)
        sl = internal_slices(d)["REL_ANG"]
        assert p.shape == (internal_dim(d),)
        assert bool((p[sl] == TWO_PI).all()) and int((p > 0).sum()) == d - 1
    assert torch.equal(make_library(n_links=4).period, angle_period(4))


# ---------------------------------------------------------------------- 2π twins
SHIFTS = {
    "one +2π": {0: 1},
    "one -2π": {1: -1},
    "several": {0: 1, 1: -2, 3: 1},
}


@pytest.mark.parametrize("shift", list(SHIFTS), ids=list(SHIFTS))
@pytest.mark.parametrize("scaled", [False, True], ids=["unit", "scaled"])
@pytest.mark.parametrize("method", ["brute", "kdtree"])
def test_a_2pi_shifted_twin_gets_the_same_neighbour_and_control(method, scaled, shift):
    d = 5
    scale = torch.linspace(0.3, 2.5, internal_dim(d), dtype=F64) if scaled else None
    lib = coiled_library(d, scale=scale)
    g = _gen(4)
    j = torch.randint(0, len(lib), (40,), generator=g)
    z = lib.z[j] + 0.02 * torch.randn(40, lib.z.shape[1], generator=g, dtype=F64)
    twin = z.clone()
    rel = internal_slices(d)["REL_ANG"].start
    for a, turns in SHIFTS[shift].items():
        twin[:, rel + a] += TWO_PI * turns
    assert torch.equal(lib.nearest(twin, method), lib.nearest(z, method))
    ctl = LibraryController(lib, method=method)
    out, out_twin = ctl(z), ctl(twin)
    assert torch.equal(out_twin.index, out.index)
    torch.testing.assert_close(out_twin.u, out.u, rtol=1e-10, atol=1e-10)
    # ... and a stored point's twin gets the stored control exactly (up to rounding)
    stored = lib.z[j].clone()
    stored[:, rel] -= TWO_PI
    torch.testing.assert_close(ctl(stored).u, lib.u[j], rtol=1e-10, atol=1e-10)
    # the raw metric is fooled by the same twins: the test can fail
    raw = LibraryController(lib, method=method, metric="raw")
    assert (raw(twin).index != raw(z).index).any()


def test_value_prediction_of_a_twin_is_the_same():
    from experiments.pipeline import library_value

    lib = coiled_library(3, trajectories=3, points=20)
    j = torch.arange(0, len(lib), 3)
    z = lib.z[j] + 0.05
    twin = z.clone()
    twin[:, internal_slices(3)["REL_ANG"]] += torch.tensor([TWO_PI, -2 * TWO_PI], dtype=F64)
    torch.testing.assert_close(lib.predict_value(twin, j), lib.predict_value(z, j),
                               rtol=1e-10, atol=1e-10)
    v, v_twin = library_value(lib, z[None], j[None]), library_value(lib, twin[None], j[None])
    np.testing.assert_allclose(v_twin, v, rtol=1e-10, atol=1e-10)
    # the raw value model reads the twin's coil as an error
    assert not np.allclose(library_value(lib, twin[None], j[None], "raw"), v)


# ---------------------------------------------------------------------- brute vs KD-tree
def test_wrapped_brute_force_and_kdtree_match_a_plain_loop():
    scale = torch.linspace(0.5, 2.0, internal_dim(5), dtype=F64)
    lib = coiled_library(5, trajectories=8, points=50, scale=scale)
    g = _gen(9)
    near = lib.z[torch.randint(0, len(lib), (30,), generator=g)]
    q = torch.cat((near + 0.1 * torch.randn(30, lib.z.shape[1], generator=g, dtype=F64),
                   4.0 * torch.randn(10, lib.z.shape[1], generator=g, dtype=F64)))
    truth = nearest_loop(lib, q, "wrapped")

    def dist(idx):
        return [periodic_distance2(q[b], lib.z[i], lib.scale, lib.period)
                for b, i in enumerate(idx.tolist())]

    for method in ("brute", "kdtree"):
        idx = lib.nearest(q, method)
        np.testing.assert_allclose(dist(idx), dist(torch.tensor(truth)), rtol=1e-12, atol=0)
        assert idx.tolist() == truth
    # the wrapped and the raw neighbours differ on this library
    assert lib.nearest(q, "brute", metric="raw").tolist() != truth


def test_wrapped_brute_force_equals_kdtree_on_a_large_clustered_library():
    lib = coiled_library(10, trajectories=30, points=100, seed=3,
                         scale=torch.linspace(0.5, 2.0, 23, dtype=F64))
    g = _gen(5)
    near = lib.z[torch.randint(0, len(lib), (300,), generator=g)]
    q = torch.cat((near + 0.05 * torch.randn(300, 23, generator=g, dtype=F64),
                   5.0 * torch.randn(100, 23, generator=g, dtype=F64)))
    brute, tree = lib.nearest(q, "brute"), lib.nearest(q, "kdtree")
    dz = lambda idx: lib.scale * wrapped_difference(q, lib.z[idx], lib.period)  # noqa: E731
    torch.testing.assert_close(dz(tree).square().sum(-1), dz(brute).square().sum(-1),
                               rtol=1e-12, atol=0.0)
    assert (tree == brute).float().mean() > 0.99
    assert lib.nearest(q, "auto").tolist() == tree.tolist()  # 3000 points: the KD-tree


# ---------------------------------------------------------------------- raw = old behaviour
@pytest.mark.parametrize("scaled", [False, True])
def test_raw_metric_reproduces_the_unwrapped_search_and_policy(scaled):
    from scipy.spatial import cKDTree

    scale = torch.linspace(0.2, 3.0, 13, dtype=F64) if scaled else None
    lib = coiled_library(5, scale=scale)
    q = 3.0 * torch.randn(200, 13, generator=_gen(1), dtype=F64)
    s = lib.scale
    old = torch.cdist(q * s, lib.z * s).argmin(-1)
    assert torch.equal(lib.nearest(q, "brute", metric="raw"), old)
    _, old_tree = cKDTree((lib.z * s).numpy(), balanced_tree=False).query((q * s).numpy())
    assert lib.nearest(q, "kdtree", metric="raw").tolist() == old_tree.tolist()
    out = LibraryController(lib, method="brute", metric="raw")(q)
    assert torch.equal(out.index, old)
    expect = lib.u[old] + (lib.K[old] @ (q - lib.z[old])[..., None])[..., 0]
    assert torch.equal(out.u, expect)


# ---------------------------------------------------------------------- format 1
def test_a_format_1_file_loads_with_the_derived_period_and_wraps(tmp_path):
    d = 4
    lib = coiled_library(d, trajectories=3, points=20)
    meta = dict(lib.metadata, format_version=1, coordinates="internal")
    old = {k: getattr(lib, k).numpy() for k in ("z", "u", "K", "V0", "Vz", "Vzz",
                                                "trajectory", "scale")}
    np.savez(tmp_path / "v1.npz", **old, metadata=np.array(json.dumps(meta)))
    back = TrajectoryLibrary.load(tmp_path / "v1.npz",
                                  expect=swimmer_metadata(Swimmer(d), cx=CX, cu=CU))
    assert torch.equal(back.period, angle_period(d)) and torch.equal(back.z, lib.z)
    twin = back.z[:8].clone()
    twin[:, internal_slices(d)["REL_ANG"]] += TWO_PI
    out = LibraryController(back)(twin)
    assert out.index.tolist() == list(range(8))
    torch.testing.assert_close(out.u, back.u[:8], rtol=1e-10, atol=1e-10)
    assert LibraryController(back, metric="raw")(twin).index.tolist() != list(range(8))
    # saving writes format 2, with the period
    again = TrajectoryLibrary.load(back.save(tmp_path / "v2.npz"))
    assert again.metadata["format_version"] == 2 and torch.equal(again.period, back.period)
    with np.load(tmp_path / "v2.npz") as data:
        assert "period" in data.files
    # format 2 needs its period
    meta["format_version"] = 2
    np.savez(tmp_path / "v2_noperiod.npz", **old, metadata=np.array(json.dumps(meta)))
    with pytest.raises(ValueError, match="lacks \\['period'\\]"):
        TrajectoryLibrary.load(tmp_path / "v2_noperiod.npz")


def test_period_is_validated_and_kept_by_merge_and_subset():
    lib = make_library(points=20)
    with pytest.raises(ValueError, match="period must be >= 0"):
        TrajectoryLibrary(z=lib.z, u=lib.u, K=lib.K, period=-lib.period, metadata=lib.metadata)
    with pytest.raises(ValueError, match="field period must have shape"):
        TrajectoryLibrary(z=lib.z, u=lib.u, K=lib.K, period=lib.period[:3],
                          metadata=lib.metadata)
    flat = TrajectoryLibrary(z=lib.z, u=lib.u, K=lib.K, period=torch.zeros(9, dtype=F64),
                             metadata=lib.metadata)
    with pytest.raises(ValueError, match="different periods"):
        lib.merge(flat)
    assert torch.equal(lib.merge(lib).period, lib.period)
    assert torch.equal(flat.subset([0]).period, flat.period)
    # no periodic coordinate: "wrapped" is the plain metric
    q = 4 * torch.randn(50, 9, generator=_gen(2), dtype=F64)
    for method in ("brute", "kdtree"):
        assert torch.equal(flat.nearest(q, method), flat.nearest(q, method, metric="raw"))


# ---------------------------------------------------------------------- k nearest, by value
def three_point_library():
    """Three points 0.1, 0.2, 0.3 away from the origin along p_t; point 2's relative angle
    is 2π (the same shape as the origin's); point 1 has the highest V0, point 2 a value
    gradient that makes its prediction at the origin the highest."""
    z = torch.zeros(3, 9, dtype=F64)
    z[:, 0] = torch.tensor([0.1, 0.2, 0.3], dtype=F64)
    z[2, 2] = TWO_PI
    Vz = torch.zeros(3, 9, dtype=F64)
    Vz[2, 0] = -20.0  # at the origin, dz_0 = -0.3: +6
    return TrajectoryLibrary(
        z=z, u=torch.tensor([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]], dtype=F64),
        K=torch.zeros(3, 2, 9, dtype=F64), V0=torch.tensor([1.0, 3.0, 2.0], dtype=F64),
        Vz=Vz, Vzz=-torch.eye(9, dtype=F64).expand(3, 9, 9), metadata={"n_links": 3},
    )


@pytest.mark.parametrize("method", ["brute", "kdtree"])
def test_k_nearest_picks_the_highest_predicted_value(method):
    lib = three_point_library()
    z = torch.zeros(1, 9, dtype=F64)
    # predictions at the origin: 1 - ½·0.01, 3 - ½·0.04, 2 + 6 - ½·0.09
    v = lib.predict_value(z.expand(3, 9), torch.arange(3))
    torch.testing.assert_close(v, torch.tensor([0.995, 2.98, 7.955], dtype=F64))
    assert [lib.nearest(z, method, k=k).item() for k in (1, 2, 3, 10)] == [0, 1, 2, 2]
    out = LibraryController(lib, method=method, k=3)(z)
    assert out.index.item() == 2 and out.u[0].tolist() == [3.0, 0.0]
    # raw: point 2 is 2π away, farthest, and its value model reads the coil as a loss
    raw = lib.predict_value(z.expand(3, 9), torch.arange(3), "raw")
    assert raw[2] == pytest.approx(7.955 - 0.5 * TWO_PI**2)
    assert [lib.nearest(z, method, metric="raw", k=k).item() for k in (1, 2, 3)] == [0, 1, 1]


# ---------------------------------------------------------------------- the folded metric
def test_folded_difference_against_hand_worked_values():
    pi, c = math.pi, FOLD_FROM * math.pi
    d = torch.tensor([0.5, -c, 0.5 * (c + pi), -0.5 * (c + pi), pi, -pi + 1e-9,
                      0.5 + 3 * TWO_PI, 7.0], dtype=F64)
    period = torch.tensor([TWO_PI] * 7 + [0.0], dtype=F64)
    f = folded_difference(d, torch.zeros_like(d), period)
    # inside the fold: the wrapped value; halfway from c to π: c / 2; at a half turn: 0;
    # 3 turns and 0.5 wraps to 0.5; a coordinate without a period is the plain difference
    expect = [0.5, -c, 0.5 * c, -0.5 * c, 0.0, 0.0, 0.5, 7.0]
    torch.testing.assert_close(f, torch.tensor(expect, dtype=F64), rtol=0, atol=1e-8)
    # against the formula, on random pairs, and periodic in a
    g = _gen(3)
    a = 10 * torch.randn(400, generator=g, dtype=F64)
    b = 10 * torch.randn(400, generator=g, dtype=F64)
    w = torch.tensor([math.remainder(x, TWO_PI) for x in (a - b).tolist()], dtype=F64)
    ref = torch.where(w.abs() <= c, w, torch.sign(w) * c * (pi - w.abs()) / (pi - c))
    torch.testing.assert_close(folded_difference(a, b, TWO_PI), ref, rtol=0, atol=1e-12)
    torch.testing.assert_close(folded_difference(a + 2 * TWO_PI, b, TWO_PI), ref, rtol=0,
                               atol=1e-11)
    assert float(folded_difference(a, b, TWO_PI).abs().max()) <= c + 1e-12
    for bad in (0.0, 1.0, -0.5):
        with pytest.raises(ValueError, match=f"got {bad!r}"):
            folded_difference(a, b, TWO_PI, bad)


def test_folded_controller_is_the_wrapped_one_near_a_point_and_continuous_at_half_a_turn():
    d = 5
    lib = coiled_library(d)
    g = _gen(5)
    j = torch.randint(0, len(lib), (30,), generator=g)
    z = lib.z[j] + 0.02 * torch.randn(30, lib.z.shape[1], generator=g, dtype=F64)
    wrapped = LibraryController(lib, metric="wrapped")
    folded = LibraryController(lib)  # the default
    near, near_f = wrapped(z), folded(z)
    assert torch.equal(near_f.index, near.index)  # the same search
    torch.testing.assert_close(near_f.u, near.u, rtol=0, atol=1e-12)  # within the fold
    # a 2π twin gets the same control
    twin = z.clone()
    rel = internal_slices(d)["REL_ANG"].start
    twin[:, rel + 2] -= TWO_PI
    torch.testing.assert_close(folded(twin).u, near_f.u, rtol=1e-10, atol=1e-10)
    # either side of half a turn from one stored point: the wrapped policy jumps by
    # 2π K_j e_i (almost), the folded one does not move
    one = lib.subset([int(lib.trajectory[0])])
    zj = one.z[:1].clone()
    for i in range(d - 1):
        lo, hi = zj.clone(), zj.clone()
        lo[0, rel + i] += math.pi - 1e-7
        hi[0, rel + i] += math.pi + 1e-7
        idx = torch.zeros(1, dtype=torch.long)  # the policy of point 0 on both sides
        jump = (one.K[idx] @ (one.difference(hi, idx, "wrapped")
                              - one.difference(lo, idx, "wrapped"))[..., None])[..., 0]
        torch.testing.assert_close(jump[0], -TWO_PI * one.K[0, :, rel + i], rtol=1e-6,
                                   atol=1e-6)
        f_lo, f_hi = one.difference(lo, idx, "folded"), one.difference(hi, idx, "folded")
        torch.testing.assert_close(f_hi, f_lo, rtol=0, atol=1e-6)
        assert float(f_hi[0, rel + i].abs()) < 1e-6


# ---------------------------------------------------------------------- validation, config
def test_bad_metric_or_k_is_a_clear_error():
    lib = make_library(points=10)
    q = lib.z[:2]
    with pytest.raises(ValueError, match="'euclid'"):
        lib.nearest(q, metric="euclid")
    with pytest.raises(ValueError, match="got 0"):
        lib.nearest(q, k=0)
    with pytest.raises(ValueError, match="'cosine'"):
        LibraryController(lib, metric="cosine")
    with pytest.raises(ValueError, match="got -1"):
        LibraryController(lib, k=-1)
    with pytest.raises(ValueError, match="'x'"):
        lib.difference(q, torch.tensor([0, 1]), "x")


def test_evaluate_config_metric_and_k():
    assert LIBRARY_METRICS == METRICS and EvaluateConfig().metric == METRICS[0] == "folded"
    assert EvaluateConfig().k == 1
    assert EvaluateConfig(metric="raw", k=5).k == 5
    assert EvaluateConfig(metric="folded").metric == "folded"
    with pytest.raises(ConfigError, match="evaluate.metric.*'euclid'"):
        EvaluateConfig(metric="euclid")
    with pytest.raises(ConfigError, match="evaluate.k.*got 0"):
        EvaluateConfig(k=0)


def test_pipeline_evaluate_passes_metric_and_k_to_the_controller(monkeypatch):
    import experiments.pipeline as pl
    from experiments.config import RunConfig

    seen = {}

    class Spy(LibraryController):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            seen.update(metric=self.metric, k=self.k)

    monkeypatch.setattr(pl, "LibraryController", Spy)
    spec = RunConfig()
    spec.evaluate.episodes, spec.evaluate.steps = 2, 2
    spec.evaluate.metric, spec.evaluate.k = "raw", 2
    spec.runtime.progress = False
    sw = Swimmer(spec.swimmer.n_links)
    lib = make_library(n_links=spec.swimmer.n_links, points=20)
    ev = pl.evaluate(spec, sw, lib)
    assert seen == {"metric": "raw", "k": 2} and ev.value.shape == (2, 2)


# ---------------------------------------------------------------------- env observations
def _coiled_start(env, d):
    """A bent, spinning swimmer whose relative angles lie beyond ±π."""
    sw = env.unwrapped.swimmer
    x = torch.zeros(sw.state_dim, dtype=F64)
    rel = torch.tensor([4.0, -3.5, 7.0, 0.3][: d - 1], dtype=F64)
    x[sw.ANG] = 0.4 + torch.cat((torch.zeros(1, dtype=F64), torch.cumsum(rel, 0)))
    x[sw.ANGVEL] = torch.linspace(-1, 1, d, dtype=F64)
    return x.numpy(), np.array([2.0, 1.0]), rel.numpy()


@pytest.mark.parametrize("d", [3, 5])
def test_env_observation_options(d):
    from rhddp.envs import SwimmerEnv

    envs = {a: SwimmerEnv(d, dtype=np.float64, angles=a) for a in ("wrapped", "raw", "sincos")}
    assert SwimmerEnv(d).task.config.angles == "wrapped"  # the default
    sl = internal_slices(d)["REL_ANG"]
    obs = {}
    for a, env in envs.items():
        x, tg, rel = _coiled_start(env, d)
        obs[a], _ = env.reset(options={"state": x, "target": tg})
        assert obs[a].shape == env.observation_space.shape and obs[a] in env.observation_space
    assert obs["raw"].shape == obs["wrapped"].shape == (2 * d + 3,)
    assert obs["sincos"].shape == (3 * d + 2,)
    np.testing.assert_allclose(obs["raw"][sl], rel, atol=1e-12)
    # wrapped: in (−π, π], equal to the raw angles modulo 2π, the rest untouched
    w = obs["wrapped"][sl]
    assert np.all(w > -math.pi) and np.all(w <= math.pi) and np.abs(rel).max() > math.pi
    np.testing.assert_allclose(w, [math.remainder(r, TWO_PI) for r in rel], atol=1e-12)
    keep = np.r_[0:sl.start, sl.stop:2 * d + 3]
    np.testing.assert_array_equal(obs["wrapped"][keep], obs["raw"][keep])
    # sincos: cos block then sin block in the angles' place, consistent with both others
    c, s = obs["sincos"][sl.start:sl.start + d - 1], obs["sincos"][sl.start + d - 1:2 * d]
    np.testing.assert_allclose(c, np.cos(rel), atol=1e-12)
    np.testing.assert_allclose(s, np.sin(rel), atol=1e-12)
    np.testing.assert_allclose(np.arctan2(s, c), w, atol=1e-12)
    np.testing.assert_array_equal(obs["sincos"][:sl.start], obs["raw"][:sl.start])
    np.testing.assert_array_equal(obs["sincos"][2 * d:], obs["raw"][sl.stop:])
    # the option changes only the observation: same rewards and next states
    u = np.linspace(-2, 2, d - 1)
    steps = {a: env.step(u) for a, env in envs.items()}
    assert steps["wrapped"][1] == steps["raw"][1] == steps["sincos"][1]
    np.testing.assert_allclose(steps["sincos"][0][2 * d:], steps["raw"][0][sl.stop:])
    bounds = envs["wrapped"].observation_space
    assert np.all(bounds.high[sl] == np.pi) and np.isinf(bounds.high[:sl.start]).all()
    assert np.all(envs["sincos"].observation_space.high[sl.start:2 * d] == 1.0)
    with pytest.raises(ValueError, match="'degrees'"):
        SwimmerEnv(d, angles="degrees")


def test_env_wrapped_float32_observations_stay_in_the_space():
    from rhddp.envs import SwimmerEnv

    env = SwimmerEnv(4)  # float32 observations; float32(π) > π, so +π fits the bound
    x, tg, _ = _coiled_start(env, 4)
    x[env.swimmer.ANG] = np.array([0.0, math.pi, 0.0, -math.pi])  # relative angles ±π
    obs, _ = env.reset(options={"state": x, "target": tg})
    assert obs in env.observation_space and obs.dtype == np.float32
    np.testing.assert_allclose(obs[2:5], np.float32(math.pi))


@pytest.mark.parametrize("angles", ["sincos", "wrapped"])
def test_vector_env_equals_single_envs_with_angle_options(angles):
    from gymnasium.vector import SyncVectorEnv

    from rhddp.envs import SwimmerEnv, SwimmerVectorEnv

    kw = dict(n_links=3, time_limit=0.4, angles=angles)
    vec = SwimmerVectorEnv(3, **kw)
    single = SyncVectorEnv([lambda: SwimmerEnv(**kw) for _ in range(3)])
    assert vec.observation_space.shape == single.observation_space.shape
    o1, _ = vec.reset(seed=3)
    o2, _ = single.reset(seed=3)
    np.testing.assert_allclose(o1, o2, atol=1e-6)
    rng = np.random.default_rng(0)
    for _ in range(12):  # past a truncation and the autoreset
        a = rng.uniform(-8, 8, (3, 2)).astype(np.float32)
        r1, r2 = vec.step(a), single.step(a)
        for k in range(4):
            np.testing.assert_allclose(r1[k], r2[k], rtol=1e-6, atol=1e-6)
        assert r1[0] in vec.observation_space
