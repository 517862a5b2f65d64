"""Model reuse across receding-horizon re-solves (``solve(..., cache=ModelCache())``) and
within a solve: the reused model equals the one built afresh at the shifted nominal, and a
receding-horizon run gives the same answers with and without the cache."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from rhddp.ddp import DDPSettings, ModelCache, solve
from rhddp.ddp.forward import rollout
from rhddp.ddp.qmodel import CollocationCloud, build_model, model_context
from rhddp.receding import RecedingSettings, receding_horizon, shift
from rhddp.swimmer import Swimmer
from rhddp.swimmer.coordinates import to_internal
from rhddp.swimmer.task import SwimmerTask
from rhddp.swimmer.tasks import base_task


@pytest.fixture
def builds(monkeypatch):
    """The (batch, horizon) of every Q-model the solver builds from now on."""
    import rhddp.ddp.cache as cache
    import rhddp.ddp.qmodel as qmodel
    import rhddp.ddp.solver as solver

    shapes: list[tuple[int, int]] = []
    real = qmodel.build_model

    def counting(problem, X, U, *args):
        shapes.append(tuple(U.shape[:2]))
        return real(problem, X, U, *args)

    for module in (solver, cache):  # every caller of build_model
        monkeypatch.setattr(module, "build_model", counting)
    return shapes


@pytest.fixture(scope="module")
def solved():
    sw = Swimmer(3)
    task = SwimmerTask(sw, coordinates="internal")
    x, tg = base_task(sw)
    z = to_internal(sw, x, tg)
    U0 = 0.01 * torch.randn(1, 20, 2, generator=torch.Generator().manual_seed(0),
                            dtype=torch.float64)
    return sw, task, x, tg, z, U0


@pytest.mark.parametrize("q_model", ["collocation", "derivatives"])
def test_shifted_model_equals_the_model_built_at_the_shifted_nominal(solved, q_model):
    sw, task, x, tg, z, U0 = solved
    st = DDPSettings(q_model=q_model, max_iterations=30)
    cache = ModelCache()
    res = solve(task, z, U0, st, cache=cache)
    # the plant takes the first planned step; the next problem starts there, warm-started
    z1 = to_internal(sw, sw.step(x, res.U[:, 0]), tg)
    U1 = shift(res.U)
    X1, _, _ = rollout(task, z1, U1)
    cloud = CollocationCloud.cached(z.shape[-1], 2, scale=torch.tensor(1e-3), pattern="minimal",
                                    dtype=torch.float64)
    reused = cache.shifted_model(task, st, X1, U1, cloud)
    assert reused is not None and cache.hits == 1
    fresh = build_model(task, X1, U1, st, cloud)
    for name in fresh._timed:
        a, b = getattr(reused, name), getattr(fresh, name)
        if a is None:
            assert b is None
            continue
        assert a.shape == b.shape, name
        if a.dtype == torch.bool:
            assert bool((a == b).all()), name
        else:
            torch.testing.assert_close(a, b, rtol=1e-7, atol=1e-9, msg=name)


def test_cache_misses_when_the_start_or_the_problem_differs(solved):
    sw, task, x, tg, z, U0 = solved
    st = DDPSettings(q_model="collocation", max_iterations=30)
    cache = ModelCache()
    res = solve(task, z, U0, st, cache=cache)
    cloud = CollocationCloud.cached(9, 2, scale=torch.tensor(1e-3), pattern="minimal",
                                    dtype=torch.float64)
    # a start that is not the plan's second state (a disturbance) is not reused
    z1 = res.X[:, 1] + 1e-4
    X1, _, _ = rollout(task, z1, shift(res.U))
    assert cache.shifted_model(task, st, X1, shift(res.U), cloud) is None
    # nor a different problem object, nor other Q-model settings
    X1, _, _ = rollout(task, res.X[:, 1], shift(res.U))
    other = SwimmerTask(sw, coordinates="internal")
    assert cache.shifted_model(other, st, X1, shift(res.U), cloud) is None
    assert cache.shifted_model(task, dataclasses.replace(st, q_model="derivatives"), X1,
                               shift(res.U), cloud) is None
    assert cache.misses == 3 and cache.hits == 0
    assert cache.shifted_model(task, st, X1, shift(res.U), cloud) is not None


def test_a_disturbed_problem_is_rebuilt_alone_and_the_others_keep_their_shift(solved):
    """Problem by problem: in a batch of two, the problem whose start left its plan is flagged
    stale (the solver builds it), the other's rows are those of its shift alone, bit for bit;
    and a problem the last solve left stale is not carried over."""
    sw, task, x, tg, z, U0 = solved
    st = DDPSettings(q_model="collocation", max_iterations=30)
    cloud = CollocationCloud.cached(9, 2, scale=torch.tensor(1e-3), pattern="minimal",
                                    dtype=torch.float64)
    z2, U2 = z.expand(2, -1).clone(), U0.expand(2, -1, -1).clone()
    pair, one = ModelCache(), ModelCache()
    res = solve(task, z2, U2, st, cache=pair)
    solve(task, z, U0, st, cache=one)
    U1 = shift(res.U)
    start = res.X[:, 1].clone()
    start[1] += 1e-4  # the second problem's plant left its plan
    X1, _, _ = rollout(task, start, U1)
    shifted = pair.shifted_model(task, st, X1, U1, cloud)
    assert shifted is not None and pair.stale.tolist() == [False, True] and pair.rebuilt == 1
    alone = one.shifted_model(task, st, X1[:1], U1[:1], cloud)
    assert one.stale.tolist() == [False]
    for name in alone._timed:
        assert torch.equal(getattr(shifted, name)[:1], getattr(alone, name)), name
    # both disturbed: nothing to carry
    start[0] += 1e-4
    X2, _, _ = rollout(task, start, U1)
    assert pair.shifted_model(task, st, X2, U1, cloud) is None and pair.stale is None
    # a problem stored as not valid (its nominal moved after its last model) is stale
    pair.store(task, st, res.X, res.U, pair._entry.model, valid=torch.tensor([True, False]))
    X3, _, _ = rollout(task, res.X[:, 1], U1)
    assert pair.shifted_model(task, st, X3, U1, cloud) is not None
    assert pair.stale.tolist() == [False, True]


def test_the_cache_keeps_its_own_copy_of_the_nominal(solved):
    """A caller may change a result's tensors in place (a restart of a stationary plan does,
    rhddp.receding._cold_solve): the stored nominal, what the next solve is checked against,
    stays the one the model was built at."""
    sw, task, x, tg, z, U0 = solved
    st = DDPSettings(q_model="collocation", max_iterations=30)
    cache = ModelCache()
    res = solve(task, z, U0, st, cache=cache)
    X0, U0_ = res.X.clone(), res.U.clone()
    res.X[0] += 1.0
    res.U[0] += 1.0
    assert torch.equal(cache._entry.X, X0) and torch.equal(cache._entry.U, U0_)


def test_a_problem_that_cannot_be_restricted_keeps_the_others_shifted_rows(solved, monkeypatch):
    """Without a restriction (``take_problems`` None) the solver builds every row and keeps
    the shifted ones of the problems whose nominal repeated: the re-solve is bitwise the one
    with restricted rebuilds."""
    import rhddp.ddp.solver as solver

    sw, task, x, tg, z, U0 = solved
    st = DDPSettings(q_model="collocation", max_iterations=30)
    z2, U2 = z.expand(2, -1).clone(), U0.expand(2, -1, -1).clone()

    def resolve():
        cache = ModelCache()
        res = solve(task, z2, U2, st, cache=cache)
        start = res.X[:, 1].clone()
        start[0] *= 1 + 1e-12  # within the cache's rtol: shifted, which a rebuild is not bitwise
        start[1] += 1e-4  # the second problem's plant left its plan
        return solve(task, start, shift(res.U), st, cache=cache), cache

    restricted, c1 = resolve()
    monkeypatch.setattr(solver, "take_problems", lambda problem, idx: None)
    whole, c2 = resolve()
    assert c1.hits == c2.hits == 1 and c1.rebuilt == c2.rebuilt == 1
    for name in ("X", "U", "K", "Vxx", "total_reward", "iterations"):
        assert torch.equal(getattr(whole, name), getattr(restricted, name)), name


def _moved(solved, jump):
    """A solved plan and the next warm start with the target moved by ``jump`` (world frame)."""
    sw, task, x, tg, z, U0 = solved
    st = DDPSettings(q_model="collocation", max_iterations=30)
    cache = ModelCache()
    res = solve(task, z, U0, st, cache=cache)
    x1 = sw.step(x, res.U[:, 0])
    z1 = to_internal(sw, x1, tg + torch.tensor(jump, dtype=torch.float64))
    U1 = shift(res.U)
    X1, _, _ = rollout(task, z1, U1)
    return task, st, cache, X1, U1, z1


@pytest.mark.parametrize("jump", [[0.0, 3.0], [2.0, -1.0], [1e-3, 0.0]])
def test_a_moved_target_carries_the_model_over(solved, jump):
    """The target entries z[:2] enter a step affinely: after a target move the shifted model,
    its target entries moved (``CollocationModel.target_moved``), equals the model built afresh
    at the new nominal: the rewards bitwise, the next states to rounding."""
    task, st, cache, X1, U1, _ = _moved(solved, jump)
    cloud = model_context(9, 2, st, torch.float64, None)  # the solver's own cloud
    moved = cache.shifted_model(task, st, X1, U1, cloud)
    assert moved is not None and cache.hits == 1 and cache.retargets == 1
    fresh = build_model(task, X1, U1, st, cloud)
    for name in ("r", "dr", "finite_t"):
        assert torch.equal(getattr(moved, name), getattr(fresh, name)), name
    err = (moved.dY - fresh.dY).abs().max()
    assert err <= 64 * torch.finfo(torch.float64).eps * (1.0 + fresh.dY.abs().max()), err
    torch.testing.assert_close(moved.rot, fresh.rot, rtol=0, atol=1e-15)


def test_a_re_solve_after_a_target_move_is_the_same_with_and_without_the_cache(solved):
    """The plan agrees to 1e-9; the gains and value models to within the models' own rounding
    noise (as in the test below: the change a 1e-15 nudge of the start causes)."""
    task, st, cache, X1, U1, z1 = _moved(solved, [0.0, 3.0])
    carried = solve(task, z1, U1, st, cache=cache)
    assert cache.retargets == 1
    plain = solve(task, z1, U1, st)
    g = torch.Generator().manual_seed(1)
    nudged = solve(task, z1 + 1e-15 * torch.randn(z1.shape, generator=g, dtype=z1.dtype), U1, st)
    assert carried.status == plain.status
    assert torch.equal(carried.iterations, plain.iterations)
    for name in ("U", "total_reward"):
        torch.testing.assert_close(getattr(carried, name), getattr(plain, name), rtol=1e-9,
                                   atol=1e-9, msg=name)
    for name in ("K", "Vxx"):
        diff = (getattr(carried, name) - getattr(plain, name)).abs().max()
        noise = (getattr(nudged, name) - getattr(plain, name)).abs().max()
        scale = getattr(plain, name).abs().max()
        assert diff <= 2.0 * noise + 1e-12 * scale, (name, float(diff), float(noise))
        assert diff <= 1e-5 * scale, (name, float(diff), float(scale))


def test_a_moved_target_is_not_carried_without_the_target_affine_data(solved):
    """The generic cloud (no ``rot``), or a start whose body also moved, rebuilds."""
    task, st, cache, X1, U1, _ = _moved(solved, [0.0, 3.0])
    cloud = model_context(9, 2, st, torch.float64, None)
    body = X1.clone()
    body[:, :, 5] += 1e-4  # a relative angle: not the target
    Xb, _, _ = rollout(task, body[:, 0], U1)
    assert cache.shifted_model(task, st, Xb, U1, cloud) is None
    cache._entry.model.rot = None  # as a model from the generic cloud has
    assert cache.shifted_model(task, st, X1, U1, cloud) is None
    assert cache.misses == 2 and cache.retargets == 0


@pytest.mark.parametrize("q_model", ["collocation", "derivatives"])
def test_receding_horizon_is_the_same_with_and_without_model_reuse(monkeypatch, q_model):
    """Trajectories agree to 1e-9; the kept models agree to within the models' own rounding
    noise, measured here as the change that a 1e-15 perturbation of the start causes (the
    collocation fit divides rounding errors by s^2 = 1e-6)."""
    sw = Swimmer(3)
    st = RecedingSettings(horizon=20, steps=8)
    st.ddp = dataclasses.replace(st.ddp, q_model=q_model)
    x0, tg = base_task(sw)
    with_cache = receding_horizon(sw, x0, tg, st)

    class NoCache(ModelCache):
        def shifted_model(self, *args, **kwargs):
            self.misses += 1
            return None

    monkeypatch.setattr("rhddp.receding.ModelCache", NoCache)
    without = receding_horizon(sw, x0, tg, st)
    g = torch.Generator().manual_seed(1)
    nudged = receding_horizon(sw, x0 + 1e-15 * torch.randn(x0.shape, generator=g,
                                                           dtype=x0.dtype), tg, st)
    for name in ("X", "U"):
        torch.testing.assert_close(getattr(with_cache, name), getattr(without, name),
                                   rtol=1e-9, atol=1e-9, msg=name)
    for name in ("K", "Vz", "Vzz"):
        diff = (getattr(with_cache, name) - getattr(without, name)).abs().max()
        noise = (getattr(nudged, name) - getattr(without, name)).abs().max()
        scale = getattr(without, name).abs().max()
        assert diff <= 2.0 * noise + 1e-12 * scale, (name, float(diff), float(noise))
        assert diff <= 1e-5 * scale, (name, float(diff), float(scale))


def test_model_is_not_rebuilt_while_the_nominal_does_not_move(builds, solved):
    """Rejected steps and mu-softening iterations reuse the model (a function of the
    nominal only): every build follows an accepted step, apart from the first."""
    sw, task, x, tg, z, U0 = solved
    # From zero controls at the straight swimmer's saddle nothing moves at first: the model
    # predicts no improvement, and a damped model (mu_init = 1) must first be softened.
    st = DDPSettings(q_model="collocation", max_iterations=40, mu_init=1.0)
    res = solve(task, z, torch.zeros_like(U0), st)
    accepted = int(res.history.accepted.sum())
    assert int(res.iterations) >= accepted + 3  # iterations that did not move the nominal
    assert len(builds) == 1 + accepted


def test_partial_rebuilds_equal_full_rebuilds(builds):
    """In a batch, only running problems whose nominal moved get a new model (through the
    problem's ``take``); without ``take`` the whole batch is rebuilt. Same answers."""
    sw = Swimmer(3)
    x = sw.straight_state(batch_shape=(3,))
    targets = torch.tensor([[-5.0, 0.5], [-3.0, -2.0], [-1.0, 0.2]], dtype=torch.float64)
    task = SwimmerTask(sw, targets)
    U0 = 0.01 * torch.randn(3, 20, 2, generator=torch.Generator().manual_seed(2),
                            dtype=torch.float64)
    st = DDPSettings(q_model="collocation", max_iterations=25)
    partial = solve(task, x, U0, st)
    assert min(b for b, _ in builds) < 3  # some rebuilds were partial

    class NoTake:  # the same problem without ``take``
        state_dim, action_dim = task.state_dim, task.action_dim
        step, reward, final_reward = task.step, task.reward, task.final_reward
        reward_derivatives = task.reward_derivatives
        final_reward_derivatives = task.final_reward_derivatives
        cloud_samples = task.cloud_samples  # the same cloud (its shortcut rounds differently)

    builds.clear()
    full = solve(NoTake(), x, U0, st)
    assert min(b for b, _ in builds) == 3
    assert partial.status == full.status and torch.equal(partial.iterations, full.iterations)
    for name in ("X", "U", "K", "Vxx", "total_reward"):
        torch.testing.assert_close(getattr(partial, name), getattr(full, name), rtol=1e-9,
                                   atol=1e-9, msg=name)


def test_a_warm_re_solve_builds_only_the_tail_of_its_first_model(builds):
    """MPC re-solve: the first model is the cached one shifted plus a one-step tail; every
    later model (one per accepted step) is built in full."""
    from rhddp.mpc import MPCController

    sw = Swimmer(3)
    mpc = MPCController(sw, RecedingSettings(horizon=20))
    x, tg = base_task(sw)
    u = mpc(to_internal(sw, x, tg)).u
    for _ in range(3):
        x = sw.step(x, u)
        builds.clear()
        u = mpc(to_internal(sw, x, tg)).u
        horizons = [N for _, N in builds]
        assert horizons[0] == 1, horizons
        assert horizons[1:] == [20] * int(mpc.last_sweeps[0]), horizons
    assert mpc.cache.hits == 3 and mpc.cache.misses == 0


def test_float32_re_solves_reuse_the_model():
    """float32 plant and model states differ by rounding (~1e-7): the tolerance follows the
    dtype, so float32 re-solves hit the cache too."""
    from rhddp.mpc import MPCController

    sw = Swimmer(3, dtype=torch.float32)
    mpc = MPCController(sw, RecedingSettings(horizon=20))
    x, tg = base_task(sw)
    for _ in range(5):
        u = mpc(to_internal(sw, x, tg)).u
        x = sw.step(x, u)
    assert mpc.cache.hits == 4 and mpc.cache.misses == 0
    assert u.dtype == torch.float32 and bool(torch.isfinite(u).all())


def test_partial_rebuilds_with_a_shared_target_of_shape_1_2():
    """A target (1, 2) is shared by the batch: ``take`` keeps it (it used to be indexed)."""
    from rhddp.swimmer.tasks import sample_tasks

    sw = Swimmer(3)
    x, _ = sample_tasks(sw, 4, seed=0)  # different headings and shapes
    task = SwimmerTask(sw, torch.tensor([[-4.0, 1.0]], dtype=torch.float64))
    assert task.take(torch.tensor([2, 3])) is task
    g = torch.Generator().manual_seed(3)
    U0 = 0.05 * torch.randn(4, 15, 2, generator=g, dtype=torch.float64)
    res = solve(task, x, U0, DDPSettings(q_model="collocation", max_iterations=15))
    assert len(set(res.iterations.tolist())) > 1  # problems stopped at different iterations
    assert all(s.name in ("CONVERGED", "MAX_ITERATIONS") for s in res.status)
