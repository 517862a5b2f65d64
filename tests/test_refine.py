"""Library refinement (rhddp.refine, docs/design.md §5 "Refined trajectories"): which training
episodes count as the worst, where a refined trajectory starts, and that a refinement round
adds exactly the runs started there."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from rhddp.refine import failure_order, failure_starts, refine_library, refined_seeds
from rhddp.settings import Limits
from rhddp.simulate import JumpingTargets, SimulationResult
from rhddp.swimmer.divergence import Divergence

E, T, N = 5, 10, 10  # episodes, steps, state dimension (3 links)


@pytest.fixture(scope="module")
def swimmer3():
    from rhddp.swimmer import Swimmer

    return Swimmer(3)


@pytest.fixture(scope="module")
def tiny_settings3():
    from rhddp.receding import RecedingSettings

    return RecedingSettings(horizon=12, steps=6)


@pytest.fixture(scope="module")
def tiny_library3(swimmer3, tiny_settings3):
    from rhddp.swimmer.tasks import build_library

    return build_library(swimmer3, 2, tiny_settings3, seed=3, refine=None)[0]


def _sim(final_dist, reached_at, div_step, change_steps=(0, 4, 7)) -> SimulationResult:
    """A hand-made record: the nose at the origin, the target ``final_dist`` away on x, reached
    (within 0.3) from ``reached_at`` (None: never); ``div_step`` −1 or the divergence step."""
    states = torch.arange(E * (T + 1) * N, dtype=torch.float64).reshape(E, T + 1, N)
    noses = torch.zeros(E, T + 1, 2, dtype=torch.float64)
    targets = torch.zeros(E, T, 2, dtype=torch.float64)
    for e in range(E):
        for t in range(T):
            near = reached_at[e] is not None and t >= reached_at[e]
            targets[e, t, 0] = 0.1 if near else final_dist[e]
        targets[e, :, 1] = torch.arange(T, dtype=torch.float64) + 100 * e  # tells steps apart
    reason = torch.tensor([Divergence.TORQUE if s >= 0 else 0 for s in div_step])
    alive = torch.ones(E, T, dtype=torch.bool)
    for e, s in enumerate(div_step):
        if s >= 0:
            alive[e, s:] = False
    return SimulationResult(
        states=states, internal=torch.zeros(E, T, 7, dtype=torch.float64),
        actions=torch.zeros(E, T, 2, dtype=torch.float64),
        rewards=torch.zeros(E, T, dtype=torch.float64), targets=targets,
        index=torch.zeros(E, T, dtype=torch.long), alive=alive, reason=reason,
        diverged_step=torch.tensor(div_step), noses=noses, dt=0.05,
        change_steps=list(change_steps))


def test_failure_order_diverged_then_missed_then_by_distance():
    # e0: reached, far at the end; e1: missed, 2 m; e2: diverged at 8; e3: missed, 5 m;
    # e4: diverged at 3
    sim = _sim([4.0, 2.0, 1.0, 5.0, 1.0], [8, None, None, None, None], [-1, -1, 8, -1, 3])
    # within the last target segment (from step 7) e0 is reached at 8; the others never
    assert failure_order(sim).tolist() == [4, 2, 3, 1, 0]


def test_failure_starts_at_the_last_target_change_before_the_failure():
    sim = _sim([4.0, 2.0, 1.0, 5.0, 1.0], [8, None, None, None, None], [-1, -1, 8, -1, 3])
    x, tg, eps, steps = failure_starts(sim, 4)
    assert eps.tolist() == [4, 2, 3, 1]
    # e4 diverged at step 3: the last change at or before it is 0; e2 at 8: change 7;
    # the missed ones: the last change, 7
    assert steps.tolist() == [0, 7, 7, 7]
    for i, (e, s) in enumerate(zip(eps, steps, strict=True)):
        assert torch.equal(x[i], sim.states[e, s])
        assert torch.equal(tg[i], sim.targets[e, s])


def test_failure_starts_divergence_on_a_change_step_starts_there():
    sim = _sim([1.0] * E, [None] * E, [4, -1, -1, -1, -1])
    _, _, eps, steps = failure_starts(sim, 1)
    assert eps.tolist() == [0] and steps.tolist() == [4]


@pytest.mark.parametrize("count", [-1, 1.5, True, E + 1])
def test_failure_starts_rejects_bad_counts(count):
    sim = _sim([1.0] * E, [None] * E, [-1] * E)
    with pytest.raises(ValueError, match="count|cannot pick"):
        failure_starts(sim, count)


def test_refine_library_rejects_bad_counts(swimmer3, tiny_library3):
    with pytest.raises(ValueError, match="refinement counts"):
        refine_library(swimmer3, tiny_library3, [1, -2], lambda r: None)


def test_refine_round_adds_the_runs_started_at_the_failures(swimmer3, tiny_library3,
                                                           tiny_settings3):
    """One round: the grown library is the old one plus the receding runs started exactly at
    failure_starts of the training episodes, and the record says which they were."""
    from rhddp.controller import LibraryController
    from rhddp.receding import receding_horizon
    from rhddp.simulate import simulate

    sw, lib, st = swimmer3, tiny_library3, tiny_settings3
    x0 = sw.straight_state(batch_shape=(6,))
    first = sw.nose(x0) + torch.tensor([[-3.0, 0.0]], dtype=sw.dtype)

    def episodes(r):
        return x0, JumpingTargets(first, jump_steps=(6,), batch=6, seed=r,
                                  radius=(2.0, 3.0), angle=1.0), 12

    grown, runs, log = refine_library(sw, lib, [2], episodes, st)
    sim = simulate(sw, LibraryController(lib, gain_cap=None), *episodes(0))  # as refinement
    xs, ts, eps, steps = failure_starts(sim, 2)
    assert log[0].episodes == eps.tolist() and log[0].steps == steps.tolist()
    assert torch.equal(runs.X[:, 0], xs)
    ref = receding_horizon(sw, xs, ts, st, task_seeds=refined_seeds(0, 0, 2))  # own seeds
    assert torch.equal(runs.X, ref.X) and torch.equal(runs.U, ref.U)
    assert len(grown) == len(lib) + 2 * st.steps
    assert torch.equal(grown.z[: len(lib)], lib.z)
    assert grown.n_trajectories == lib.n_trajectories + 2
    assert 0.0 <= log[0].reached <= 1.0 and not math.isnan(log[0].diverged)


def test_refine_zero_counts_is_the_library_itself(swimmer3, tiny_library3, tiny_settings3):
    grown, runs, log = refine_library(swimmer3, tiny_library3, [0, 0], lambda r: None,
                                      tiny_settings3)
    assert grown is tiny_library3 and runs is None and len(log) == 2
    assert np.isnan(log[0].reached)


def test_the_pipeline_builds_refined_trajectories_from_its_training_episodes():
    """library.refine_fraction: the first batch is the library without them (same base and
    rest starts), then the refined runs start exactly where refine_episodes' failures are."""
    from analysis.jobs import compose_config
    from experiments.config import make_swimmer, receding_settings, validate
    from experiments.pipeline import build, refine_episodes
    from rhddp.swimmer.tasks import build_library

    over = ["experiment=tiny", "library.size=5", "receding.steps=6", "evaluate.steps=20",
            "library.refine_fraction=0.5", "library.refine_episodes=8"]
    spec = validate(compose_config("run", over))
    sw = make_swimmer(spec.swimmer)
    lib, res = build(spec, sw)
    assert lib.metadata["refined"] == 2 and lib.metadata["refine_rounds"] == 2
    assert lib.metadata["size"] == 5 and res.X.shape[0] == 5 and lib.n_trajectories == 5
    first, _ = build_library(sw, 3, receding_settings(spec), limits=Limits(),
                             seed=spec.library.seed, distance=tuple(spec.library.distance),
                             refine=None)
    assert torch.equal(lib.z[: len(first)], first.z)
    # round 0's start is a state of its training episodes
    x0, targets, steps = refine_episodes(spec, sw, spec.library.seed)(0)
    assert x0.shape[0] == 8 and steps == 20
    from rhddp.controller import LibraryController
    from rhddp.simulate import simulate

    sim = simulate(sw, LibraryController(first), x0, targets, steps)
    xs, _, _, _ = failure_starts(sim, 1)
    assert torch.equal(res.X[3, 0], xs[0])
    # the default: no refinement
    off = validate(compose_config("run", ["experiment=tiny", "library.size=5",
                                          "receding.steps=6"]))
    assert off.library.refine_fraction == 0.0
    assert build(off, sw)[0].metadata["refined"] == 0


def test_the_divergence_experiment_refines_half_its_extras():
    from analysis.jobs import compose_config
    from experiments.config import validate

    spec = validate(compose_config("run", ["experiment=divergence_paper", "library.size=21"]))
    assert spec.library.refine_fraction == 0.5


@pytest.mark.parametrize("over, match", [
    (["library.refine_fraction=1.5"], r"library.refine_fraction must be a number in \[0, 1\]"),
    (["library.refine_rounds=0"], "library.refine_rounds must be an integer >= 1"),
    (["library.size=21", "library.refine_fraction=0.5", "library.refine_episodes=4"],
     "library.refine_episodes must be >= the 10 refined"),
    (["library.size=5", "library.refine_fraction=1", "library.branch_fraction=1"],
     "leaves no room"),
    # grown: one round per size step, so the largest step's refined count is what must fit
    (["library.size=321", "library.refine_fraction=0.5", "library.grow=[41,161,321]"],
     "library.refine_episodes must be >= the 80 refined trajectories of the largest step"),
])
def test_the_pipeline_rejects_bad_refinement_settings(over, match):
    from analysis.jobs import compose_config
    from experiments.config import ConfigError, validate

    with pytest.raises(ConfigError, match=match):
        validate(compose_config("run", ["experiment=tiny", *over]))


def test_a_grown_library_needs_training_episodes_for_its_largest_step_only():
    from analysis.jobs import compose_config
    from experiments.config import validate

    # 160 refined in all, at most 20 per step of 40: fits 64 training episodes per round
    grow = "library.grow=[6,11,21,41,81,121,161,201,241,281,321]"
    spec = validate(compose_config("run", ["experiment=divergence_study", "library.size=321",
                                           grow]))
    assert spec.library.refine_episodes == 64


def test_round_counts_split_evenly_without_empty_rounds():
    from experiments.schema import refine_count, round_counts

    assert round_counts(5, 2) == [3, 2] and round_counts(10, 2) == [5, 5]
    assert round_counts(1, 3) == [1] and round_counts(0, 2) == []
    assert refine_count(21, 0.5) == 10 and refine_count(6, 0.5) == 2 and refine_count(1, 1) == 0


def test_failure_starts_follow_a_given_order():
    sim = _sim([1.0] * E, [None] * E, [-1, -1, -1, 2, -1])
    _, _, eps, steps = failure_starts(sim, 2, order=np.array([3, 1, 0, 2, 4]))
    assert eps.tolist() == [3, 1] and steps.tolist() == [0, 7]


def test_refine_random_pick_is_the_seeded_permutation(swimmer3, tiny_library3, tiny_settings3):
    sw = swimmer3
    x0 = sw.straight_state(batch_shape=(6,))
    first = sw.nose(x0) + torch.tensor([[-3.0, 0.0]], dtype=sw.dtype)

    def episodes(r):
        return x0, JumpingTargets(first, jump_steps=(6,), batch=6, seed=r,
                                  radius=(2.0, 3.0), angle=1.0), 12

    _, _, log = refine_library(sw, tiny_library3, [2], episodes, tiny_settings3,
                               pick="random", seed=5)
    perm = np.random.default_rng(np.random.SeedSequence([5, 0])).permutation(6)
    assert log[0].episodes == perm[:2].tolist()
    with pytest.raises(ValueError, match="pick must be 'worst' or 'random'"):
        refine_library(sw, tiny_library3, [1], episodes, tiny_settings3, pick="best")
