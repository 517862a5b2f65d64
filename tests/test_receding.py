"""Receding-horizon DDP: consistency of kept models, rigid-motion invariance, batching, and
the paper's task: a library from one trajectory swims to the target, brakes and stops."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest
import torch

from rhddp.controller import LibraryController
from rhddp.ddp import DDPSettings
from rhddp.mpc import MPCController
from rhddp.receding import RecedingSettings, receding_horizon, shift, stationary
from rhddp.simulate import FixedTargets, simulate
from rhddp.swimmer import Swimmer
from rhddp.swimmer.coordinates import to_internal
from rhddp.swimmer.tasks import base_task


def rotate(sw: Swimmer, x: torch.Tensor, target: torch.Tensor, phi: float, shift_xy):
    c, s = math.cos(phi), math.sin(phi)
    R = torch.tensor([[c, -s], [s, c]], dtype=x.dtype)
    off = torch.tensor(shift_xy, dtype=x.dtype)
    y = x.clone()
    y[..., sw.POS] = x[..., sw.POS] @ R.T + off
    y[..., sw.ANG] = x[..., sw.ANG] + phi
    y[..., sw.VEL] = x[..., sw.VEL] @ R.T
    return y, target @ R.T + off


def test_shift_repeats_the_last_control():
    U = torch.arange(6.0).reshape(1, 3, 2)
    assert shift(U).tolist() == [[[2.0, 3.0], [4.0, 5.0], [4.0, 5.0]]]


@pytest.fixture(scope="module")
def short_runs():
    sw = Swimmer(3)
    st = RecedingSettings(horizon=20, steps=6, plan_steps=(0, 3))
    x0, tg = base_task(sw)
    x0 = x0.expand(2, -1).clone()
    tg = torch.cat((tg, tg + torch.tensor([[1.0, 2.0]], dtype=sw.dtype)))
    return sw, st, x0, tg, receding_horizon(sw, x0, tg, st)


def test_kept_models_are_consistent_with_the_plant(short_runs):
    sw, st, x0, tg, res = short_runs
    B, T = 2, st.steps
    assert res.X.shape == (B, T + 1, sw.state_dim) and res.Z.shape == (B, T + 1, 9)
    assert res.K.shape == (B, T, 2, 9) and res.Vzz.shape == (B, T, 9, 9)
    assert set(res.plans) == {0, 3} and res.plans[0].shape == (B, st.horizon + 1, 9)
    # the plan starts where the plant is, and its first step is where the plant goes
    torch.testing.assert_close(res.plans[3][:, 0], res.Z[:, 3])
    torch.testing.assert_close(res.plans[3][:, 1], res.Z[:, 4], rtol=1e-9, atol=1e-9)
    # the absolute plan is the internal one placed at the plant's pose
    torch.testing.assert_close(res.plans_abs[3][:, 1], res.X[:, 4], rtol=1e-9, atol=1e-9)
    assert bool(torch.isfinite(res.K).all()) and bool((res.sweeps[:, 0] >= 1).all())
    assert bool((res.sweeps[:, 1:] <= st.warm_iterations).all())


def test_executed_limits_are_what_the_plant_gets(short_runs):
    """``receding_horizon(..., limits=)``: every recorded control is within the limit, the
    plant steps with it, and the kept first-step plan is the unconstrained solver's (where
    the limit does not bind the step is the one the unlimited run takes)."""
    from rhddp.settings import Limits

    sw, st, x0, tg, free = short_runs
    bound = 0.5 * float(free.U.abs().max())  # binds on some steps, not on all
    res = receding_horizon(sw, x0, tg, st, limits=Limits(torque=bound))
    assert float(res.U.abs().max()) <= bound
    assert bool((free.U.abs() > bound).any())  # the limit did bind somewhere
    for t in range(st.steps):
        torch.testing.assert_close(res.X[:, t + 1], sw.step(res.X[:, t], res.U[:, t]),
                                   rtol=0, atol=0)
    # step 0 starts from the same state: the solver's u[0] is the same, clipped
    torch.testing.assert_close(res.U[:, 0], free.U[:, 0].clamp(-bound, bound), rtol=0, atol=0)
    torch.testing.assert_close(res.K[:, 0], free.K[:, 0], rtol=0, atol=0)
    none = receding_horizon(sw, x0, tg, st, limits=None)
    torch.testing.assert_close(none.U, free.U, rtol=0, atol=0)


def test_batch_equals_one_at_a_time(short_runs):
    sw, st, x0, tg, res = short_runs
    one = receding_horizon(sw, x0[1:], tg[1:], st, U0=None)
    # the cold-start noise is drawn for the whole batch: give the lone run the same noise
    g = torch.Generator().manual_seed(st.seed)
    U = st.init_noise * torch.randn(2, st.horizon, 2, generator=g, dtype=torch.float64)
    one = receding_horizon(sw, x0[1:], tg[1:], st, U0=U[1:])
    torch.testing.assert_close(one.U[0], res.U[1], rtol=1e-8, atol=1e-10)
    torch.testing.assert_close(one.K[0], res.K[1], rtol=1e-7, atol=1e-8)


@pytest.mark.parametrize("q_model", ["derivatives", "collocation"])
def test_kept_models_are_rigid_motion_invariant(short_runs, q_model):
    sw, st, x0, tg, res = short_runs
    st = dataclasses.replace(st, first_iterations=20, warm_iterations=3,
                             ddp=DDPSettings(q_model=q_model))
    a = receding_horizon(sw, x0, tg, st)
    y0, tg2 = rotate(sw, x0, tg, 2.1, (3.0, -7.0))
    b = receding_horizon(sw, y0, tg2, st)
    assert torch.equal(a.sweeps, b.sweeps)
    if q_model == "derivatives":
        # exact derivatives: the internal problems are the same to rounding error
        tol = dict(rtol=1e-10, atol=1e-10)
        torch.testing.assert_close(b.K, a.K, **tol)
        torch.testing.assert_close(b.Vzz, a.Vzz, **tol)
    else:
        # the fit of values at offsets of 1e-3 amplifies rounding in the start state
        # (~1e-15) to ~1e-6 in the fitted second derivatives, and so in K
        torch.testing.assert_close(b.K, a.K, rtol=0, atol=1e-5 * float(a.K.abs().max()))
        tol = dict(rtol=1e-7, atol=1e-7)
    torch.testing.assert_close(b.Z, a.Z, **tol)
    torch.testing.assert_close(b.U, a.U, **tol)


def test_mpc_controller_warm_starts():
    sw = Swimmer(3)
    st = RecedingSettings(horizon=15, first_iterations=30, warm_iterations=5)
    x0, tg = base_task(sw)
    mpc = MPCController(sw, st)
    res = simulate(sw, mpc, x0, FixedTargets(tg), 4)
    assert not bool(res.diverged.any())
    assert mpc.U.shape == (1, 15, 2) and int(mpc.last_sweeps.max()) <= 5


def test_warm_regularization_falls_back_to_the_mu_a_damped_re_solve_ended_with(monkeypatch):
    """``warm_regularization``: each warm re-solve gets ``mu_fallback = res.mu`` of the previous
    solve where that one ended damped (``mu > mu_min``), 0 where not; off, it is None. Recorded
    through the solver calls of a capped MPC episode with a target jump; with it the episode
    needs fewer backward sweeps."""
    import rhddp.mpc as receding  # MPCController's module: its warm re-solves

    calls = []
    real = receding.solve

    def recording(*a, **k):
        res = real(*a, **k)
        calls.append((k.get("mu_fallback"), res.mu.clone()))
        return res

    monkeypatch.setattr(receding, "solve", recording)
    import rhddp.ddp.solver as solver

    sweeps = {"n": 0}
    real_sweep = solver.backward_sweep

    def counted(*a, **k):
        sweeps["n"] += 1
        return real_sweep(*a, **k)

    monkeypatch.setattr(solver, "backward_sweep", counted)
    sw = Swimmer(3)
    x, tg = base_task(sw)
    out, work = {}, {}
    for flag in (False, True):
        calls.clear()
        sweeps["n"] = 0
        st = RecedingSettings(horizon=15, first_iterations=30, warm_iterations=1,
                              warm_regularization=flag)
        mpc, y, us = MPCController(sw, st), x.clone(), []
        for t in range(12):
            # the target jumps 3 m behind the nose: the capped re-solves end damped
            target = tg if t < 6 else sw.nose(y) + torch.tensor([[3.0, 0.0]], dtype=sw.dtype)
            us.append(mpc(to_internal(sw, y, target)).u)
            y = sw.step(y, us[-1])
        warm = calls[-11:]  # the re-solves after the cold one (and its restart)
        if not flag:
            assert all(fallback is None for fallback, _ in warm)
        else:
            mu_min = st.ddp.mu_min
            for (_, before), (fallback, _) in zip(warm[:-1], warm[1:], strict=True):
                want = torch.where(before > mu_min, before, torch.zeros_like(before))
                assert torch.equal(fallback, want)
            assert any(float(before.max()) > mu_min for _, before in warm[:-1])  # exercised
        out[flag] = torch.cat(us)
        work[flag] = sweeps["n"]
    assert torch.equal(out[False][:1], out[True][:1])  # the cold step is the same
    assert work[True] < work[False], work  # the climbs of mu after the jump are skipped


def swim_and_stop(n_links: int, target_offset, steps: int, horizon: int = 40):
    """Build a one-trajectory library for the task, then control the swimmer with it."""
    sw = Swimmer(n_links)
    st = RecedingSettings(horizon=horizon, steps=steps)
    x0 = sw.straight_state(batch_shape=(1,))
    tg = sw.nose(x0) + torch.tensor([target_offset], dtype=sw.dtype)
    rh = receding_horizon(sw, x0, tg, st)
    lib = rh.to_library({"n_links": n_links})
    sim = simulate(sw, LibraryController(lib), x0, FixedTargets(tg), steps)
    return rh, sim.metrics()


def test_library_controller_swims_brakes_and_stops_reduced():
    """The slow test below in a reduced form that runs in the default suite (~2 s): 3 links,
    a target 2 m ahead, 160 steps. The swimmer must get going (its centre-of-mass speed
    exceeds 0.1 m/s at some point), then brake and stop on the target."""
    rh, m = swim_and_stop(3, (-2.0, 0.0), 160)
    assert not bool(m["diverged"].item())
    assert m["final_distance"].item() < 0.3
    assert m["final_speed"].item() < 0.05
    sw = Swimmer(3)
    speed = torch.linalg.vector_norm(rh.X[0, :, sw.VEL], dim=-1)
    assert speed.max().item() > 0.1  # it swam, rather than drifting onto the target
    assert speed[-20:].max().item() < 0.5 * speed.max().item()  # and braked
    sweeps = rh.sweeps[:, 1:].flatten().double()
    assert sweeps.median().item() <= 3


@pytest.mark.slow
@pytest.mark.parametrize(
    ("n_links", "offset", "steps"),
    [(3, (-5.0, 0.0), 300), (5, (-5.0, 0.0), 300), (3, (5.0, 0.5), 400), (5, (5.0, 0.5), 400),
     (10, (-5.0, 0.0), 400)],
    ids=["3-ahead", "5-ahead", "3-behind", "5-behind", "10-ahead"],
)
def test_library_controller_swims_brakes_and_stops(n_links, offset, steps):
    rh, m = swim_and_stop(n_links, offset, steps)
    assert not bool(m["diverged"].item())
    assert m["final_distance"].item() < 0.3
    assert m["final_speed"].item() < 0.05
    # the warm-started re-solves take few sweeps on most steps
    sweeps = rh.sweeps[:, 1:].flatten().double()
    assert sweeps.median().item() <= 3


# ---------------------------------------------------------------------- stationary cold start
def test_stationary_detector():
    from rhddp.receding import STATIONARY_PROGRESS, STATIONARY_TORQUE, stationary

    T, m = 5, 2
    still = torch.full((1, T, m), 0.1 * STATIONARY_TORQUE, dtype=torch.float64)
    swim = torch.ones(1, T, m, dtype=torch.float64)
    stay = torch.full((1, T + 1), 5.0, dtype=torch.float64)
    gain = torch.linspace(5.0, 5.0 - 10 * STATIONARY_PROGRESS, T + 1, dtype=torch.float64)[None]
    U = torch.cat((still, swim, still, swim))
    d = torch.cat((stay, stay, gain, gain))
    # stationary only when the torques are tiny *and* the nose got no closer
    assert stationary(U, d).tolist() == [True, False, False, False]
    # the threshold itself is stationary, twice it is not
    edge = torch.full((1, T, m), STATIONARY_TORQUE, dtype=torch.float64)
    assert stationary(torch.cat((edge, 2 * edge)), torch.cat((stay, stay))).tolist() == [True,
                                                                                         False]


def _base_run(n_links: int, **kw) -> tuple:
    sw = Swimmer(n_links)
    x0, tg = base_task(sw)
    st = RecedingSettings(**{"horizon": 40, "steps": 3, "first_iterations": 40, **kw})
    return receding_horizon(sw, x0, tg, st), st


def test_zero_cold_start_is_restarted_from_a_seeded_perturbation():
    # from exactly zero controls every torque derivative vanishes: DDP stops at the straight
    # start; the restart leaves it and finds a plan as good as the default (noisy) cold
    # start's (the same value; the swimmer's symmetry leaves more than one such plan)
    res, _ = _base_run(3, init_noise=0.0, first_iterations=100)
    ref, _ = _base_run(3, first_iterations=100)
    assert not res.stationary().any()
    assert res.U.abs().max() > 1.0
    torch.testing.assert_close(res.V0[:, 0], ref.V0[:, 0], rtol=1e-6, atol=1e-6)


def test_mpc_cold_start_from_zero_controls_is_restarted():
    # the online controller's first call from exactly zero controls: without the restart
    # DDP stops at the straight start and the first torques are zero
    sw = Swimmer(3)
    x0, tg = base_task(sw)
    z0 = to_internal(sw, x0, tg)
    for noise in (0.0, None):
        st = RecedingSettings(horizon=40, first_iterations=100,
                              **({} if noise is None else {"init_noise": noise}))
        mpc = MPCController(sw, st)
        u = mpc(z0).u
        assert float(u.abs().max()) > 1e-2, noise
        assert not bool(stationary(mpc.U[:, :-1], torch.ones(1, 2)).any())


def test_short_horizon_reports_a_swimmer_that_never_moved():
    # N = 10: standing still is the finite-horizon optimum, from any start
    res, _ = _base_run(3, horizon=10)
    assert res.stationary().tolist() == [True]
    assert res.U.abs().max() < 1e-3


def test_tiny_preset_base_trajectory_moves():
    """``experiment=tiny``'s base trajectory (a reduced run: its horizon, 3 receding steps)."""
    from hydra import compose, initialize_config_dir

    from experiments.config import make_swimmer, receding_settings, validate

    conf = str(Path(__file__).resolve().parents[1] / "conf")
    with initialize_config_dir(version_base="1.3", config_dir=conf):
        spec = validate(compose("config", overrides=["experiment=tiny", "receding.steps=3"]))
    sw = make_swimmer(spec.swimmer)
    x0, tg = base_task(sw)
    res = receding_horizon(sw, x0, tg, receding_settings(spec))
    assert not res.stationary().any()
    assert res.U.abs().max() > 0.5  # swimming torques; a stuck start has ~1e-7
