"""The divergence study's limit diagnostics as pipeline runs (analysis.studies.divergence.
jump_crossings, limit_rules, limited_library; docs/studies/divergence.md): their sweeps
compose into the runs they name, and their JSON objects are what the runs' tables say, read
directly (the ground truth), on a tiny study."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from test_study_checks import CONF, cfg
from test_study_checks import TINY as STUDY_TINY

from analysis.jobs import run_job
from analysis.studies.divergence import checks, jump_crossings, limit_rules, limited_library
from experiments.callbacks import sweep_jobs
from experiments.config import validate
from experiments.readers import read_runs
from rhddp.swimmer.divergence import Divergence

TORQUE = Divergence.TORQUE.message
# the tiny profile's study (tests/test_study_checks.py), rest starts only
TINY = [o for o in STUDY_TINY if not o.startswith(("library.size=", "library.grow="))] + [
    "library.size=2", "library.refine_fraction=0", "library.grow=[]"]


@pytest.mark.parametrize("name,count,expect", [
    ("divergence_check_crossings", 90, {"evaluate.metric": "wrapped", "evaluate.steps_of": "torque",
                                        "evaluate.limits.angular_velocity": 2.0}),
    ("divergence_check_limit_rules", 12, {"evaluate.metric": "wrapped",
                                          "library.refine_fraction": 0.0}),
    ("divergence_check_torque_substeps", 6, {"evaluate.limits.torque": 10.0,
                                             "library.size": 1}),
    ("divergence_check_limited", 24, {"library.size": 21, "library.refine_fraction": 0.0}),
])
def test_each_limit_checks_sweep_composes_its_runs(name, count, expect):
    with initialize_config_dir(version_base="1.3", config_dir=CONF):
        master = compose("config", overrides=["experiment=divergence_study", f"sweep={name}"],
                         return_hydra_config=True)
        jobs = sweep_jobs(master)
    assert len(jobs) == count and name in checks.CHECKS
    for job in jobs[:4]:
        spec = validate(cfg("experiment=divergence_study", *job))
        assert spec.name == name and spec.swimmer.n_links == 10
        for key, want in expect.items():
            v = spec
            for part in key.split("."):
                v = getattr(v, part)
            assert v == want, key


def _run(out: Path, name: str, *overrides: str) -> Path:
    return run_job("run", [*TINY, f"name={name}", f"out_dir={out}", f"runtime.store={out}/store",
                           *overrides])


def test_jump_crossings_reads_what_its_runs_say(tmp_path):
    """A low bound (10 N m) so that the tiny episodes cross it: the bounded runs' torque
    divergences are exactly the lifted runs' first crossings."""
    common = ["limits=angular_velocity", "evaluate.metric=wrapped", "evaluate.steps_of=torque",
              "evaluate.steps_torque=10.0", "outputs=[episodes,steps]"]
    runs = {}
    for size in (1, 2):
        for bound in (10.0, jump_crossings.LIFTED):
            runs[size, bound] = _run(tmp_path, jump_crossings.CHECK, *common,
                                     f"library.size={size}",
                                     f"evaluate.bounds.max_torque={bound}")
    got = jump_crossings.measure(tmp_path, 3, 0, 2.0, window=2, substeps=5, run=False)
    bounded = [read_runs([runs[s, 10.0]]) for s in (1, 2)]
    lifted = [read_runs([runs[s, jump_crossings.LIFTED]], "steps") for s in (1, 2)]
    assert got["episodes"] == 16
    assert got["diverged"] == sum(int(b.diverged.sum()) for b in bounded)
    assert got["reached"] == sum(int(np.isfinite(b.time_to_target).sum()) for b in bounded)
    torque = sum(int((b.reason == TORQUE).sum()) for b in bounded)
    crossed = sum(st.episode.nunique() for st in lifted)
    assert torque > 0 and got["reasons"].get("TORQUE", 0) == torque
    assert got["torque_bound_lifted"]["crossed_episodes"] == crossed
    assert got["first_crossing_step"]["crossings"] == crossed
    peak = max(float(np.abs(np.stack(st.torque.to_numpy())).max()) for st in lifted)
    assert got["torque_bound_lifted"]["max_torque"] == round(peak, 1)
    # the crossings the runs say, step by step, are those the bounded runs diverged on
    for b, st in zip(bounded, lifted, strict=True):
        first = st[[np.abs(t).max() > 10.0 for t in st.torque]].groupby("episode").step.min()
        div = b[b.reason == TORQUE].set_index("episode").diverged_step
        assert set(div.index) <= set(first.index)
        assert (first.loc[div.index] == div).all()


def test_limit_rules_and_limited_library_read_what_their_runs_say(tmp_path):
    for rule in ("zero", "scaled"):
        for size in (1, 2):
            _run(tmp_path, limit_rules.RULES_CHECK, "limits=angular_velocity",
                 "evaluate.metric=wrapped", f"evaluate.limit_rule={rule}", f"library.size={size}")
    for sub in (1, 5):
        _run(tmp_path, limit_rules.TORQUE_CHECK, "limits=torque", "evaluate.metric=wrapped",
             "library.size=1", f"evaluate.substeps={sub}")
    got = limit_rules.table(tmp_path)
    assert list(got["rules"]) == ["zero", "scaled"] and list(got["rules"]["zero"]) == ["1", "2"]
    by = {(c.evaluate.limit_rule, str(c.library.size)): r
          for r, c in checks.runs(limit_rules.RULES_CHECK, tmp_path)}
    for rule, sizes in got["rules"].items():
        for size, row in sizes.items():
            ep = read_runs([by[rule, size]])
            assert row == {"reached": round(float(np.isfinite(ep.time_to_target).mean()), 4),
                           "diverged": int(ep.diverged.sum()), "episodes": 8}
    t = got["torque_limit_single_trajectory"]
    assert list(t["bases"]) == ["ahead"]
    assert set(t["bases"]["ahead"]) == {"diverged_1_substeps", "diverged_5_substeps"}

    for swum in ("null", "2.0"):
        for lim in ("none", "angular_velocity"):
            _run(tmp_path, limited_library.CHECK, f"library.limits.angular_velocity={swum}",
                 f"limits={lim}", "evaluate.metric=wrapped")
    got = limited_library.table(tmp_path)
    (row,) = got["rows"]
    assert row["seed"] == 0 and row["rest"] == 1 and row["limit_rad_s"] == 2.0
    for name in ("plain", "limited"):
        assert row[name]["points"] == 2 * 12
        assert 0.0 <= row[name]["points_over_limit"] <= 1.0
        assert set(row[name]["wrapped"]) == {"none", "limit"}
    runs = sorted(checks.sweep_dir(limited_library.CHECK, tmp_path).glob("*/done.json"))
    total = sum(int(read_runs([p.parent]).diverged.sum()) for p in runs)
    assert total == sum(row[n]["wrapped"][m]["diverged"] for n in ("plain", "limited")
                        for m in ("none", "limit"))


def test_library_growth_reads_the_study_and_the_growth_runs(tmp_path):
    """analysis.studies.library_growth: the reach per library kind, limit and size is what
    the runs' episodes tables say, the study's sizes and the grown ones in one table."""
    from analysis.studies import library_growth

    grow = ["library.refine_fraction=0.5", "library.refine_episodes=8", "library.grow=[2,3]"]
    want = {}
    for name, size, swum in (("divergence_study", 2, "null"), ("library_growth", 3, "null"),
                             ("library_growth", 3, "2.0")):
        for lim in ("none", "angular_velocity"):
            run = _run(tmp_path, name, *grow, f"library.size={size}", f"limits={lim}",
                       f"library.limits.angular_velocity={swum}", "library.seed=1")
            ep = read_runs([run])
            kind = "plain" if swum == "null" else "swum_limited"
            label = library_growth.LIMITS[lim != "none"]
            want[kind, label, size] = (int(np.isfinite(ep.time_to_target).sum()),
                                       int(ep.diverged.sum()))
    _run(tmp_path, "library_growth", *grow, "library.size=3", "library.seed=0")  # not read
    got = library_growth.table(tmp_path, 3, seeds=(1,))
    assert {(r["kind"], r["limits"], r["size"]): (r["reached"], r["diverged"])
            for r in got["rows"]} == want
    assert all(r["episodes"] == 8 and list(r["seeds"]) == ["1"] for r in got["rows"])
    for r in got["rows"]:
        run = _run(tmp_path, "library_growth" if r["size"] == 3 else "divergence_study", *grow,
                   f"library.size={r['size']}", "library.seed=1",
                   "limits=" + ("none" if r["limits"] == library_growth.LIMITS[0]
                                else "angular_velocity"),
                   "library.limits.angular_velocity=" + ("2.0" if r["kind"] == "swum_limited"
                                                         else "null"))
        ep = read_runs([run])
        assert r.get("diverged_reasons", {}) == ep.reason[ep.diverged].value_counts().to_dict()
        miss = ep[~np.isfinite(ep.time_to_target) & ~ep.diverged].final_distance
        assert r["missed_final_distance_m"] == (round(float(miss.median()), 3) if len(miss)
                                                else None)
    md = library_growth.markdown(got)
    assert md.count("\n| 3 |") == 1 and "swum_limited, none" in md


def test_library_growth_on_the_second_schedule_groups_by_the_last_jump(tmp_path):
    """``--schedule wide``: the runs with ``evaluate.targets`` (and only those), the rest-start
    and ``evaluate.k`` libraries as kinds of their own, online on the same episodes, and the
    groups by the last jump, checked against the steps table: the target's distance and
    angle from straight behind the nose at the jump step."""
    from analysis.studies import library_growth
    from experiments.readers import run_config

    wide = ["+evaluate/targets=wide", "evaluate.targets.jump_steps=[15,30]",
            "evaluate.episodes=16"]
    grow = ["library.refine_fraction=0.5", "library.refine_episodes=8", "library.grow=[2]",
            "library.seed=1", "library.size=3"]
    grown = _run(tmp_path, "library_growth_wide", *grow, *wide, "outputs=[episodes,steps]")
    k2 = _run(tmp_path, "library_growth_wide", *grow, *wide, "evaluate.k=2")
    rest = _run(tmp_path, "library_growth_rest", "library.seed=1", "library.size=3", *wide)
    _run(tmp_path, "library_growth_rest", "library.seed=1", "library.size=3")  # study's: not read
    online = run_job("run", [*TINY, *wide, "+online=default", "outputs=[episodes]",
                             "name=online_wide", f"out_dir={tmp_path}", "runtime.record=false",
                             f"runtime.store={tmp_path}/store"])
    got = library_growth.table(tmp_path, 3, seeds=(1,), schedule="wide")
    rows = {(r["kind"], r["size"]): r for r in got["rows"]}
    assert set(rows) == {("plain", 3), ("plain_k2", 3), ("rest", 3)}
    for run, kind in ((grown, "plain"), (k2, "plain_k2"), (rest, "rest")):
        ep = read_runs([run])
        assert rows[kind, 3]["reached"] == int(np.isfinite(ep.time_to_target).sum())
    ep = read_runs([online])
    assert got["online"]["reached"] == int(np.isfinite(ep.time_to_target).sum())
    assert got["online"]["episodes"] == 16
    # the groups from the steps table at the last jump (step 30)
    st = read_runs([grown], "steps")
    at = st[st.step == 30].sort_values("episode")
    d = np.hypot(at.target_x - at.nose_x, at.target_y - at.nose_y).to_numpy()
    th1 = np.array([s[2] for s in at.state])
    ang = np.arctan2(at.target_y - at.nose_y, at.target_x - at.nose_x).to_numpy() - th1
    phi = np.abs((ang + np.pi) % (2 * np.pi) - np.pi)
    masks = library_growth.jump_groups(run_config(grown))
    assert np.array_equal(masks["far"][at.episode], d > 4.5)
    assert np.array_equal(masks["behind"][at.episode], phi < np.pi / 3)
    assert np.array_equal(masks["ahead"][at.episode], phi > 2 * np.pi / 3)
    hit = np.isfinite(read_runs([grown]).sort_values("episode").time_to_target.to_numpy())
    g = rows["plain", 3]["by_last_jump"]
    assert sum(g[n]["episodes"] for n in ("behind", "aside", "ahead")) == 16
    assert g["far"]["reached"] == int(hit[d > 4.5].sum())
    assert "| online RH-DDP |" in library_growth.markdown(got)


def test_library_growth_reads_online_per_limit_setting(tmp_path):
    """The study's schedule: ``online`` is online RH-DDP's runs without limits
    (``divergence_online``), ``online_limited`` those under the angular-velocity limit
    (``sweep=online_limited``), each what its own runs' episodes say, never pooled; runs of
    other link counts are not read."""
    from analysis.studies import library_growth

    grow = ["library.refine_fraction=0.5", "library.refine_episodes=8", "library.grow=[2]",
            "library.seed=1", "library.size=2"]
    lib = {lim: _run(tmp_path, "divergence_study", *grow, f"limits={lim}")
           for lim in ("none", "angular_velocity")}
    base = [*TINY, "+online=default", "outputs=[episodes]", f"out_dir={tmp_path}",
            "runtime.record=false", f"runtime.store={tmp_path}/store"]
    free = run_job("run", [*base, "name=divergence_online"])
    # under the limit online on a part of the episodes: the rows' reach on that part too
    limited = run_job("run", [*base, "name=online_limited", "limits=angular_velocity",
                              "online.first=2", "online.count=5"])
    got = library_growth.table(tmp_path, 3, seeds=(1,))
    rows = {r["limits"]: r for r in got["rows"]}
    for key, run, lim in (("online", free, "none"), ("online_limited", limited,
                                                     "angular_velocity")):
        ep = read_runs([run])
        assert got[key]["reached"] == int(np.isfinite(ep.time_to_target).sum())
        assert got[key]["diverged"] == int(ep.diverged.sum())
        assert got[key]["episodes"] == len(ep) == got[key]["distinct_episodes"]
        mine = read_runs([lib[lim]])
        mine = mine[mine.episode.isin(ep.episode)]
        row = rows[library_growth.LIMITS[lim != "none"]]["on_online_episodes"]
        assert row["episodes"] == len(mine) == len(ep)
        assert row["reached"] == int(np.isfinite(mine.time_to_target).sum())
    assert got["online_limited"]["episodes"] == 5
    assert library_growth.online_runs(tmp_path, 4, "study") == {}  # none at 4 links
    assert "_episodes" not in got["online"] and "_episodes" not in got["online_limited"]
    md = library_growth.markdown(got)
    assert "(no limits):" in md and f"({library_growth.LIMITS[1]}):" in md


def test_library_growth_names_the_refinement_trained_under_limits(tmp_path):
    """``library.refine_limits`` runs are kinds of their own (``_trained_mixed``,
    ``_trained_limited``), never pooled with the libraries refined without limits."""
    import torch

    from analysis.studies import library_growth
    from experiments.readers import run_library

    # 1 -> 5 -> 9: two refined trajectories a step, one for each of two settings
    grow = ["library.refine_fraction=0.5", "library.refine_episodes=8", "library.grow=[5]",
            "library.size=9", "library.seed=1"]
    mixed = "library.refine_limits=[{angular_velocity: null},{angular_velocity: 2.0}]"
    limited = "library.refine_limits=[{angular_velocity: 2.0}]"
    want, libs = {}, {}
    for name, extra, kind in (("library_growth", (), "plain"),
                              ("library_growth_mixed", (mixed,), "plain_trained_mixed"),
                              ("library_growth_limited", (limited,
                               "library.limits.angular_velocity=2.0"),
                               "swum_limited_trained_limited")):
        run = _run(tmp_path, name, *grow, *extra)
        ep = read_runs([run])
        want[kind] = int(np.isfinite(ep.time_to_target).sum())
        libs[kind] = run_library(run)[0]
    got = library_growth.table(tmp_path, 3, seeds=(1,))
    assert {r["kind"]: r["reached"] for r in got["rows"]} == want
    # the refined trajectories differ with the limits their starts were placed under (the
    # base and 4 rest starts, 12 points each, do not)
    assert torch.equal(libs["plain"].z[:60], libs["plain_trained_mixed"].z[:60])
    assert not torch.equal(libs["plain"].z, libs["plain_trained_mixed"].z)


def test_limit_following_resimulates_the_runs_episodes(tmp_path):
    """analysis.studies.limit_following simulates a run's episodes again from its library: the
    outcomes are the run's episodes table's, no torque is zeroed without limits, and the
    distances are those of the chosen points."""
    import torch

    from analysis.studies import limit_following
    from experiments import pipeline as pl
    from experiments.readers import run_config, run_library
    from rhddp.controller import LibraryController
    from rhddp.library import FOLD_FROM, FOLDS, folded_difference
    from rhddp.settings import Limits
    from rhddp.simulate import simulate

    grow = ["library.refine_fraction=0.5", "library.refine_episodes=8", "library.grow=[2,3]",
            "library.size=3", "library.seed=1"]
    for lim in ("none", "angular_velocity"):
        run = _run(tmp_path, "library_growth", *grow, f"limits={lim}")
        ep = read_runs([run]).sort_values("episode")
        got = limit_following.episode_measures(run)
        assert np.array_equal(got["reached"], np.isfinite(ep.time_to_target.to_numpy()))
        assert np.array_equal(got["diverged"], ep.diverged.to_numpy())
        alive = ~got["diverged"]
        assert (got["distance"][alive] > 0).all()
        # one episode by hand: the chosen point's weighted, folded distance after the jump
        spec = run_config(run)
        lib, sw = run_library(run)
        x0, _, schedule = pl._draw(spec, sw)
        limits = None if lim == "none" else Limits(angular_velocity=2.0)
        sim = simulate(sw, LibraryController(lib, limits=limits, metric="folded"), x0,
                       schedule, spec.evaluate.steps)
        e = int(np.flatnonzero(alive)[0])
        t0 = max(s for s in sim.change_steps if s < spec.evaluate.steps)
        steps = [t for t in range(t0, spec.evaluate.steps) if bool(sim.alive[e, t])]
        d = [float(torch.linalg.vector_norm(lib.scale * folded_difference(
            sim.internal[e, t], lib.z[sim.index[e, t]], lib.period, FOLD_FROM, FOLDS[0])))
             for t in steps]
        want = float(torch.tensor(d, dtype=torch.float64).median())
        assert got["distance"][e] == pytest.approx(want, rel=1e-9)
        if lim == "none":
            assert (got["zeroed"][alive] == 0).all()
        else:
            assert (got["zeroed"][alive] > 0).any()
    data = limit_following.table(tmp_path, sizes=(3,), seeds=(1,), links=3)
    assert {(r["kind"], r["limits"]) for r in data["rows"]} == {
        ("plain", lab) for lab in ("none", "angular velocity 2 rad/s")}
    assert all(r["episodes"] == 8 for r in data["rows"])


def test_library_union_evaluates_the_merged_libraries(tmp_path):
    """analysis.studies.library_union: the default library merged with the limited swimmer's
    of the same size and seed, on each run's own episodes, is the merged library's controller
    simulated directly."""
    import torch

    from analysis.studies import library_union
    from experiments import pipeline as pl
    from experiments.config import run_swimmer
    from experiments.readers import run_config, run_library
    from rhddp.controller import LibraryController
    from rhddp.settings import Limits
    from rhddp.simulate import simulate

    grow = ["library.refine_fraction=0.5", "library.refine_episodes=8", "library.grow=[2,3]",
            "library.size=3", "library.seed=1"]
    limited = ["library.refine_limits=[{angular_velocity: 2.0}]",
               "library.limits.angular_velocity=2.0"]
    runs = {}
    for lim in ("none", "angular_velocity"):
        runs["plain", lim] = _run(tmp_path, "library_growth", *grow, f"limits={lim}")
        runs["limited", lim] = _run(tmp_path, "library_growth_limited", *grow, *limited,
                                    f"limits={lim}")
    data = library_union.table(tmp_path, sizes=(3,), seeds=(1,), links=3)
    assert len(data["runs"]) == 2 and len(data["rows"]) == 2
    for row in data["runs"]:
        lim = "none" if row["limits"] == "none" else "angular_velocity"
        spec = run_config(runs["plain", lim])
        a, _ = run_library(runs["plain", lim], tmp_path / "store")
        b, _ = run_library(runs["limited", lim], tmp_path / "store")
        merged = a.merge(b)
        sw = run_swimmer(spec)
        x0, _, schedule = pl._draw(spec, sw)
        limits = None if lim == "none" else Limits(angular_velocity=2.0)
        sim = simulate(sw, LibraryController(merged, limits=limits, metric="folded"), x0,
                       schedule, spec.evaluate.steps)
        m = sim.metrics(spec.evaluate.reach_radius)
        assert row["reached"] == int((torch.isfinite(m["time_to_target"]) & ~sim.diverged).sum())
        assert row["diverged"] == int(sim.diverged.sum())
        assert row["points"] == len(a) + len(b) == 2 * 3 * 12
        theirs = (sim.index >= len(a)) & sim.alive
        assert row["other_share"] == round(float(theirs.sum() / sim.alive.sum()), 4)
