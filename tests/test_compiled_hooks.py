"""The swimmer task's compiled solver hooks against the solver's generic torch paths.

``SwimmerTask.policy_rollout`` (the line search's closed-loop rollouts) and
``SwimmerTask.cloud_samples`` (the collocation cloud) are optional Problem hooks; with them
disabled the solver steps the problem through ``step`` and ``reward``. Both routes must give the
same numbers: the cloud's rewards and the next states of the points the kernel steps bitwise
(the same float operations), the points that follow from them by the target-affine shortcut
(``hooks.target_affine_expansion``) and the rollouts to rounding (another order of the same
sums).
"""

from __future__ import annotations

import contextlib
from unittest import mock

import numpy as np
import pytest
import torch

from rhddp.ddp import DDPSettings, solve
from rhddp.ddp.forward import line_search, rollout
from rhddp.ddp.qmodel import CollocationCloud, CollocationModel
from rhddp.swimmer import Swimmer, hooks
from rhddp.swimmer.task import SwimmerTask
from rhddp.swimmer.tasks import base_task


@contextlib.contextmanager
def _generic(*hooks: str):
    """Disable the named hooks of SwimmerTask (the solver then uses its torch paths)."""
    with contextlib.ExitStack() as stack:
        for h in hooks:
            stack.enter_context(mock.patch.object(SwimmerTask, h, lambda *a, **k: None))
        yield


def _problem(n_links: int, coords: str, batch: int, dtype=torch.float64, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    sw = Swimmer(n_links, dtype=dtype)
    x, _ = base_task(sw)
    x = x.expand(batch, -1).clone()
    x[:, sw.ANG] += 0.3 * torch.randn(batch, n_links, generator=g, dtype=torch.float64).to(dtype)
    targets = sw.nose(x) + torch.randn(batch, 2, generator=g, dtype=torch.float64).to(dtype) * 3
    task = SwimmerTask(sw, target=targets, coordinates=coords)
    x0 = task.initial_state(x)
    U = 0.3 * torch.randn(batch, 12, n_links - 1, generator=g, dtype=torch.float64).to(dtype)
    X, _, _ = rollout(task, x0, U)
    return task, X, U, g


@pytest.mark.parametrize("coords", ["internal", "absolute"])
@pytest.mark.parametrize("n_links,batch", [(3, 1), (5, 2), (10, 1), (10, 7)])
def test_policy_rollout_equals_the_solver_loop(coords, n_links, batch):
    task, X, U, g = _problem(n_links, coords, batch)
    n, m = X.shape[-1], U.shape[-1]
    k = 0.2 * torch.randn(U.shape, generator=g, dtype=torch.float64)
    K = 0.2 * torch.randn(batch, U.shape[1], m, n, generator=g, dtype=torch.float64)
    alphas = torch.logspace(0.0, -3.0, 11, dtype=torch.float64)
    U_ff = U.unsqueeze(1) + alphas[None, :, None, None] * k.unsqueeze(1)
    assert task.policy_rollout(X, U_ff, K) is not None  # the compiled path is taken
    fused = line_search(task, X, U, k, K, alphas)
    with _generic("policy_rollout"):
        ref = line_search(task, X, U, k, K, alphas)
    for a, b in zip(fused, ref, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-12, atol=1e-12)
    # alpha = 0 with K = 0 is the open-loop nominal
    Xh, Uh = task.policy_rollout(X, U.unsqueeze(1).expand(-1, 10, -1, -1).contiguous(),
                                 torch.zeros_like(K))
    torch.testing.assert_close(Xh[:, 3], X, rtol=1e-13, atol=1e-13)


def test_policy_rollout_float32_nan_and_small_batches():
    task, X, U, g = _problem(4, "internal", 2, dtype=torch.float32)
    n, m = X.shape[-1], U.shape[-1]
    K = 0.1 * torch.randn(2, U.shape[1], m, n, generator=g).float()
    U_ff = U.unsqueeze(1).expand(-1, 6, -1, -1).clone()
    U_ff[1, 2, 5] = float("nan")  # one rollout of problem 1 goes non-finite from step 5 on
    Xh, Uh = task.policy_rollout(X, U_ff, K)
    assert Xh.dtype == torch.float32
    assert bool(torch.isnan(Xh[1, 2, 6:]).all()) and bool(torch.isfinite(Xh[1, 2, :6]).all())
    ok = torch.ones(2, 6, dtype=torch.bool)
    ok[1, 2] = False
    assert bool(torch.isfinite(Xh[ok]).all())
    with _generic("policy_rollout"):
        ref = line_search(task, X, U, torch.zeros_like(U), K,
                          torch.zeros(6, dtype=torch.float32))
    torch.testing.assert_close(Xh[0], ref[0][0], rtol=1e-5, atol=1e-5)
    # fewer than 10 rollouts: not worth the compiled path, the solver's loop is used
    assert task.policy_rollout(X[:1], U_ff[:1, :5], K[:1]) is None


@pytest.mark.parametrize("coords", ["internal", "absolute"])
@pytest.mark.parametrize("n_links,batch,pattern", [(3, 2, "minimal"), (5, 1, "symmetric"),
                                                   (10, 1, "minimal")])
def test_cloud_samples_equal_the_generic_cloud_bitwise(coords, n_links, batch, pattern):
    task, X, U, _ = _problem(n_links, coords, batch, seed=n_links)
    n, m = X.shape[-1], U.shape[-1]
    cloud = CollocationCloud(n, m, scale=1e-3, pattern=pattern)
    assert task.cloud_samples(X, U, cloud.offsets) is not None
    fused = CollocationModel(task, X, U, cloud)
    with _generic("cloud_samples"):
        ref = CollocationModel(task, X, U, cloud)
    for name in ("dr", "r", "finite_t"):
        assert torch.equal(getattr(fused, name), getattr(ref, name)), name
    computed, source, shift = hooks.target_affine_expansion(cloud.offsets.numpy())
    stepped = torch.from_numpy(computed)
    assert torch.equal(fused.dY[:, :, stepped], ref.dY[:, :, stepped])
    # the others: the same numbers up to the rounding of one more addition
    err = (fused.dY - ref.dY).abs().max()
    assert 0.0 < err <= 8 * torch.finfo(torch.float64).eps * (1.0 + ref.dY.abs().max()), err


@pytest.mark.parametrize("coords", ["internal", "absolute"])
def test_target_affine_points_follow_their_source(coords):
    """Which points of a cloud are stepped: those whose offset differs from another's only in
    the first two entries (the target, or the position) follow from it; a cloud without such
    pairs is stepped in full, bitwise as without the shortcut."""
    task, X, U, _ = _problem(10, coords, 1, seed=4)
    n, m = X.shape[-1], U.shape[-1]
    offs = CollocationCloud(n, m, scale=1e-3).offsets.numpy()
    computed, source, shift = hooks.target_affine_expansion(offs)
    nz = n + m  # 32 internal, 33 absolute
    # ±e_p (4), e_p0 + e_p1 and e_p + e_j (j > 1) follow: 65 of 561 internal points
    assert len(computed) == len(offs) - (4 + 1 + 2 * (nz - 2))
    for i in range(len(offs)):
        j = computed[source[i]]
        assert (offs[i, 2:] == offs[j, 2:]).all() and offs[j, :2].tolist() == [0.0, 0.0] or i == j
        assert shift[i].tolist() == (offs[i, :2] - offs[j, :2]).tolist()
    kernel = task.swimmer.kernel
    internal = coords == "internal"
    args = (X.numpy(), U.numpy())
    full = kernel.cloud_residuals(*args, offs, internal=internal)
    short = kernel.cloud_residuals(*args, offs, internal=internal,
                                   expand=hooks.kernel_expansion(offs))
    np.testing.assert_allclose(short, full, rtol=0, atol=1e-14)
    # a cloud in general position has no such pairs
    g = np.random.default_rng(0)
    generic = 1e-3 * g.standard_normal((600, n + m))
    assert hooks.target_affine_expansion(generic) is None


def test_cloud_samples_float32_and_non_finite_steps():
    task, X, U, _ = _problem(4, "internal", 2, dtype=torch.float32)
    cloud = CollocationCloud(X.shape[-1], U.shape[-1], scale=1e-2, dtype=torch.float32)
    U = U.clone()
    U[1, 4, 0] = float("inf")
    fused = CollocationModel(task, X, U, cloud)
    with _generic("cloud_samples"):
        ref = CollocationModel(task, X, U, cloud)
    assert fused.dY.dtype == torch.float32
    assert torch.equal(fused.finite_t, ref.finite_t)
    assert not bool(fused.finite_t[1, 4]) and int((~fused.finite_t).sum()) == 1
    good = fused.finite_t
    stepped = torch.from_numpy(hooks.target_affine_expansion(cloud.offsets.numpy())[0])
    assert torch.equal(fused.dY[:, :, stepped][good], ref.dY[:, :, stepped][good])
    err = (fused.dY[good] - ref.dY[good]).abs().max()
    assert err <= 8 * torch.finfo(torch.float32).eps * (1.0 + ref.dY[good].abs().max()), err


@pytest.mark.parametrize("q_model", ["collocation", "derivatives"])
def test_solve_with_and_without_the_hooks(q_model):
    """A whole DDP solve: same iterations, status and optimum either way."""
    task, X, U, _ = _problem(5, "internal", 2, seed=3)
    st = DDPSettings(q_model=q_model, max_iterations=8)
    fused = solve(task, X[:, 0], U, st)
    with _generic("policy_rollout", "cloud_samples"):
        ref = solve(task, X[:, 0], U, st)
    assert fused.status == ref.status
    assert torch.equal(fused.iterations, ref.iterations)
    torch.testing.assert_close(fused.total_reward, ref.total_reward, rtol=1e-10, atol=1e-10)
    torch.testing.assert_close(fused.U, ref.U, rtol=1e-8, atol=1e-8)


def test_hooks_give_the_same_numbers_on_any_number_of_threads():
    """Batches above the threading threshold run in chunks of whole blocks in parallel: the
    results are those of one thread, bit for bit."""
    import numba

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("one CPU: no parallel path to compare")

    task, X, U, g = _problem(5, "internal", 3, seed=7)
    n, m = X.shape[-1], U.shape[-1]
    K = 0.1 * torch.randn(3, U.shape[1], m, n, generator=g, dtype=torch.float64)
    U_ff = U.unsqueeze(1) + 0.1 * torch.randn(3, 100, *U.shape[1:], generator=g,
                                              dtype=torch.float64)
    cloud = CollocationCloud(n, m, scale=1e-3)
    before = numba.get_num_threads(), torch.get_num_threads()
    out = []
    try:
        for threads in (1, numba.config.NUMBA_NUM_THREADS):
            numba.set_num_threads(threads)
            torch.set_num_threads(max(threads, 1))
            out.append((*task.policy_rollout(X, U_ff, K),
                        task.cloud_samples(X, U, cloud.offsets)[0]))
    finally:
        numba.set_num_threads(before[0])
        torch.set_num_threads(before[1])
    for a, b in zip(*out, strict=True):
        assert torch.equal(a, b)


def test_hooks_fall_back_for_other_dtypes_and_dual_tangents():
    """Tensors the kernel would convert or whose tangents it would drop go the generic way."""
    import torch.autograd.forward_ad as fwAD

    task, X, U, g = _problem(4, "internal", 2)
    n, m = X.shape[-1], U.shape[-1]
    K = 0.1 * torch.randn(2, U.shape[1], m, n, generator=g, dtype=torch.float64)
    U_ff = U.unsqueeze(1).expand(-1, 6, -1, -1).contiguous()
    offsets = CollocationCloud(n, m, scale=1e-3).offsets
    assert task.policy_rollout(X, U_ff, K) is not None
    assert task.policy_rollout(X.float(), U_ff.float(), K.float()) is None
    assert task.cloud_samples(X.float(), U.float(), offsets.float()) is None
    with fwAD.dual_level():
        dual_K = fwAD.make_dual(K, torch.ones_like(K))
        assert task.policy_rollout(X, U_ff, dual_K) is None
        dual_off = fwAD.make_dual(offsets, torch.ones_like(offsets))
        assert task.cloud_samples(X, U, dual_off) is None
        # the generic line search carries the tangent of K through to the rewards
        _, _, J, _ = line_search(task, X, U, torch.zeros_like(U), dual_K,
                                 torch.ones(6, dtype=torch.float64))
        assert fwAD.unpack_dual(J).tangent is not None


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
@pytest.mark.parametrize("coords", ["internal", "absolute"])
@pytest.mark.parametrize("batch", [1, 3, 12])
def test_open_loop_rollout_equals_the_solver_loop_bitwise(coords, batch, dtype):
    """``SwimmerTask.open_loop_rollout`` (the solver's initial rollout in one compiled loop,
    or the kernel's batched steps from 10 samples on) gives the states of ``N`` calls of
    ``step`` exactly; it declines for tensors the kernel does not take."""
    task, X, U, g = _problem(5, coords, batch, dtype=dtype, seed=batch)
    assert task.open_loop_rollout(X[:, 0], U) is not None
    fused = rollout(task, X[:, 0], U)
    with _generic("open_loop_rollout"):
        ref = rollout(task, X[:, 0], U)
    for a, b in zip(fused, ref, strict=True):
        assert torch.equal(a, b)
    assert task.open_loop_rollout(X[:, 0], U.clone().requires_grad_()) is None
    other = U.double() if dtype == torch.float32 else U.float()
    assert task.open_loop_rollout(X[:, 0], other) is None


def test_target_affine_shortcut_moves_receding_runs_no_more_than_rounding(monkeypatch):
    """Receding-horizon runs with and without the target-affine cloud shortcut differ by no
    more than a 1e-15 nudge of the start moves them (the collocation fit divides rounding by
    s² = 1e-6): the shortcut changes the numbers at the solver's own rounding noise."""
    from rhddp.receding import RecedingSettings, receding_horizon

    sw = Swimmer(3)
    st = RecedingSettings(horizon=20, steps=8)
    x0, tg = base_task(sw)
    short = receding_horizon(sw, x0, tg, st)
    g = torch.Generator().manual_seed(1)
    nudged = receding_horizon(sw, x0 + 1e-15 * torch.randn(x0.shape, generator=g,
                                                           dtype=x0.dtype), tg, st)
    monkeypatch.setattr(hooks, "target_affine_expansion", lambda offs: None)
    full = receding_horizon(sw, x0, tg, st)
    assert torch.equal(short.sweeps, full.sweeps)
    for name in ("X", "U", "K", "Vzz"):
        a, b, c = getattr(short, name), getattr(full, name), getattr(nudged, name)
        diff, noise = (a - b).abs().max(), (c - b).abs().max()
        assert diff <= 4.0 * noise + 1e-12 * b.abs().max(), (name, float(diff), float(noise))
