"""The compiled nearest-neighbour search (rhddp/_nearest.py) against the ground truth: the
exhaustive search one coordinate at a time in plain Python (tests/test_library.py's
``periodic_distance2``), and the torch form it replaced for ``k = 1`` (still the search for
``k > 1``): the same index, ties to the lower index, angles many turns away, weights, float32,
non-finite queries and any number of threads."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from rhddp._nearest import nearest_wrapped
from rhddp.library import TrajectoryLibrary, angle_period, wrapped_difference

F64 = torch.float64


def _torch_nearest(q, z, scale, period):
    d = torch.zeros(q.shape[0], z.shape[0], dtype=q.dtype)
    for c in range(z.shape[1]):
        w = wrapped_difference(q[:, c, None], z[None, :, c], period[c])
        d += (scale[c] * w).square()
    return d.argmin(-1)


def _python_nearest(q, z, scale, period):
    from test_library import periodic_distance2

    return [min(range(len(z)), key=lambda j: (periodic_distance2(x, z[j], scale, period), j))
            for x in q]


def _data(P=300, Q=40, n_links=5, seed=0, dtype=F64):
    g = torch.Generator().manual_seed(seed)
    nz = 2 * n_links + 3
    z = 3 * torch.randn(P, nz, generator=g, dtype=F64)
    q = 3 * torch.randn(Q, nz, generator=g, dtype=F64)
    period = angle_period(n_links)
    # angles several turns away: the same points on the circle
    turns = torch.randint(-3, 4, (Q, nz), generator=g).to(F64) * period
    scale = 0.5 + torch.rand(nz, generator=g, dtype=F64)
    return q.to(dtype), (q + turns).to(dtype), z.to(dtype), scale.to(dtype), period.to(dtype)


def _library(z, scale, period):
    """A library of the points ``z`` (zero policies and value models)."""
    P, nz = z.shape
    return TrajectoryLibrary(z=z, u=torch.zeros(P, 4, dtype=F64),
                             K=torch.zeros(P, 4, nz, dtype=F64),
                             V0=torch.zeros(P, dtype=F64), Vz=torch.zeros_like(z),
                             Vzz=torch.zeros(P, nz, nz, dtype=F64),
                             trajectory=torch.zeros(P, dtype=torch.long), scale=scale,
                             period=period)


def test_the_compiled_search_is_the_exhaustive_one():
    q, q_turned, z, scale, period = _data()
    zt = np.ascontiguousarray(z.numpy().T)
    got = nearest_wrapped(q.numpy(), zt, scale.numpy(), period.numpy())
    assert got.tolist() == _python_nearest(q, z, scale, period)
    assert got.tolist() == _torch_nearest(q, z, scale, period).tolist()
    turned = nearest_wrapped(q_turned.numpy(), zt, scale.numpy(), period.numpy())
    assert turned.tolist() == got.tolist()


@pytest.mark.parametrize("threads", [1, 2, 3])
def test_threads_and_float32_give_the_same_indices(threads):
    q, _, z, scale, period = _data(dtype=torch.float32, seed=1)
    zt = np.ascontiguousarray(z.numpy().T)
    got = nearest_wrapped(q.numpy(), zt, scale.numpy(), period.numpy(), threads)
    assert got.tolist() == _torch_nearest(q, z, scale, period).tolist()


def test_ties_keep_the_lower_index_and_a_non_finite_query_gives_zero():
    _, _, z, scale, period = _data(P=20, Q=1)
    z = torch.cat((z, z))  # every point twice: the first copy is the answer
    q = z[[3, 25, 39]].clone()
    q[1, 0] = math.nan
    zt = np.ascontiguousarray(z.numpy().T)
    got = nearest_wrapped(q.numpy(), zt, scale.numpy(), period.numpy())
    assert got.tolist() == [3, 0, 19]
    assert _torch_nearest(q, z, scale, period).tolist()[0::2] == [3, 19]


def test_the_library_uses_it_for_k_1_and_agrees_with_the_tree():
    q, _, z, scale, period = _data(P=500, Q=64, seed=2)
    lib = _library(z, scale, period)
    brute = lib.nearest(q, "brute", metric="wrapped")
    assert brute.tolist() == _torch_nearest(q, z, scale, period).tolist()
    assert torch.equal(lib.nearest(q, "kdtree", metric="wrapped"), brute)
    assert torch.equal(lib.nearest(q, "brute", metric="folded"), brute)


def _closed_loop_queries(z, period, steps=60, Q=32, seed=3, dtype=F64):
    """Queries that move as a closed loop's do: each row a random walk from a point near the
    library (small steps), with a jump of every row at one step, a NaN row for a while, and
    angles drifting many turns away."""
    g = torch.Generator().manual_seed(seed)
    x = z[torch.randint(0, z.shape[0], (Q,), generator=g)] + 0.3 * torch.randn(
        Q, z.shape[1], generator=g, dtype=F64)
    out = []
    for t in range(steps):
        x = x + 0.05 * torch.randn(x.shape, generator=g, dtype=F64)
        if t == steps // 2:  # a target jump: every query moves far
            x = x + 2.0 * torch.randn(x.shape, generator=g, dtype=F64)
        q = x.clone()
        q[:, period > 0] += 2 * math.pi * (t // 7)  # whole turns: the same points
        if 10 <= t < 14:
            q[5] = math.nan
        out.append(q.to(dtype))
    return out


@pytest.mark.parametrize("dtype,threads", [(F64, 1), (F64, 2), (torch.float32, 1)])
def test_the_tracked_search_is_the_exhaustive_one_call_after_call(dtype, threads):
    """rhddp._nearest.TrackedNearest (the library's search for k = 1) keeps bounds from call
    to call; at every call of a closed-loop-like sequence (small moves, a jump, a NaN row,
    whole turns) its indices are nearest_wrapped's, and the torch search's where finite; a
    batch of another size starts anew, and a pickled copy forgets its bounds."""
    import pickle

    from rhddp._nearest import TrackedNearest

    _, _, z, scale, period = _data(P=400, Q=1, seed=4, dtype=dtype)
    zt = np.ascontiguousarray(z.numpy().T)
    tracked = TrackedNearest(zt, scale.numpy(), period.numpy())
    for q in _closed_loop_queries(z.double(), period.double(), dtype=dtype):
        want = nearest_wrapped(q.numpy(), zt, scale.numpy(), period.numpy())
        assert tracked(q.numpy(), threads).tolist() == want.tolist()
        ok = torch.isfinite(q).all(-1)
        assert (want[ok.numpy()].tolist()
                == _torch_nearest(q[ok], z, scale, period).tolist())
    q = _closed_loop_queries(z.double(), period.double(), Q=7, steps=3, seed=9, dtype=dtype)
    for qi in q:
        assert (tracked(qi.numpy()).tolist()
                == nearest_wrapped(qi.numpy(), zt, scale.numpy(), period.numpy()).tolist())
    copy = pickle.loads(pickle.dumps(tracked))
    assert copy._rows == -1
    assert copy(q[-1].numpy()).tolist() == tracked(q[-1].numpy()).tolist()


def test_the_library_search_follows_a_closed_loop_exactly():
    """The library's k = 1 search through its tracked bounds, call after call, against the
    plain Python ground truth (a few calls) and the torch search (all)."""
    q, _, z, scale, period = _data(P=300, Q=1, seed=5)
    lib = _library(z, scale, period)
    for t, q in enumerate(_closed_loop_queries(z, period, steps=30, Q=16, seed=6)):
        q = q[torch.isfinite(q).all(-1)]
        got = lib.nearest(q, "brute", metric="folded")
        assert got.tolist() == _torch_nearest(q, z, scale, period).tolist()
        if t % 10 == 0:
            assert got.tolist() == _python_nearest(q, z, scale, period)
