"""The main job end to end on a tiny config (in process), read back from its parquet tables
and its Rerun recording; the evaluate and build entry points; run-directory rules; sinks."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import rerun.chunk as rrc
import torch
from hydra import compose, initialize_config_dir

from experiments import build_library, evaluate, rundir
from experiments import run as main_job
from experiments.sinks import parquet_sink as pqs
from rhddp.library import TrajectoryLibrary
from rhddp.swimmer import Swimmer
from rhddp.swimmer.system import swimmer_metadata

CONF = Path(__file__).resolve().parents[1] / "conf"
TINY = ["experiment=tiny"]  # 3 links, N = 10, 10 receding steps, 2 trajectories, 2 x 20 steps


def tiny(*overrides: str):
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        return compose("config", overrides=[*TINY, *overrides])


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("main") / "run"
    summary = main_job.run(tiny(), output_dir=out)
    return out, summary


def test_main_job_writes_every_output(tiny_run):
    out, summary = tiny_run
    assert summary["status"] == "done" and not summary.get("skipped")
    for rel in ("library.npz", "recording.rrd", "config.yaml", "done.json",
                *(f"tables/{t}.parquet" for t in pqs.TABLES)):
        assert (out / rel).is_file(), rel
    done = json.loads((out / "done.json").read_text())
    assert done["run_id"] == f"tiny/{out.name}" and done["config_hash"] == summary["config_hash"]
    assert not list(out.rglob("*.tmp")), "temporary files left behind"
    lib = TrajectoryLibrary.load(out / "library.npz", expect=swimmer_metadata(
        Swimmer(3), cx=2.0, cu=0.04))
    assert len(lib) == 2 * 10 and lib.metadata["q_model"] == "collocation"


def test_tables(tiny_run):
    out, summary = tiny_run
    ep = pd.read_parquet(out / "tables/episodes.parquet")
    st = pd.read_parquet(out / "tables/steps.parquet")
    rh = pd.read_parquet(out / "tables/receding.parquet")
    pl = pd.read_parquet(out / "tables/plans.parquet")
    assert len(ep) == 2 and len(st) == 2 * 20 and len(rh) == 2 * 10 and len(pl) == 2 * 41
    for df in (ep, st, rh, pl):
        assert list(df.columns[:len(pqs.CONFIG_SCHEMA)]) == pqs.CONFIG_SCHEMA.names
        row = df.iloc[0]
        assert (row.n_links, row.horizon, row.library_size, row.seed) == (3, 40, 2, 0)
        assert row.run_id == summary["run_id"] and row.experiment == "tiny"
        assert np.isnan(row.torque_limit) and row.targets == "jumps"
    assert st.torque.map(len).eq(2).all() and st.state.map(len).eq(10).all()
    assert st.internal.map(len).eq(9).all() and st.angular_velocity.map(len).eq(3).all()
    assert st.alive.all() and st.nn_index.between(0, 19).all()
    assert np.isfinite(st.value).all() and np.isfinite(st.reward).all()
    # per-episode metrics agree with the per-step records
    for e, g in st.groupby("episode"):
        assert ep.total_reward[e] == pytest.approx(g.reward.sum())
    assert set(rh.status) <= {"CONVERGED", "MAX_ITERATIONS", "REGULARIZATION_LIMIT",
                              "NON_FINITE"}
    assert set(pl.plan_step) == {2} and sorted(set(pl.k)) == list(range(41))


def test_recording(tiny_run):
    out, _ = tiny_run
    reader = rrc.RrdReader(out / "recording.rrd")
    assert len(reader.recordings()) == 1
    chunks = reader.stream().to_chunks()
    rows: dict[str, int] = {}
    for ch in chunks:
        if not ch.is_static:
            rows[ch.entity_path] = rows.get(ch.entity_path, 0) + ch.num_rows
    # T = 20 steps: the swimmer is drawn at T + 1 states, the series have T values
    assert rows["/world/000/swimmer"] == 21 and rows["/world/001/trail"] == 21
    assert rows["/plots/reward/000"] == 20 and rows["/plots/torque/001"] == 20
    assert rows["/library/001/swimmer"] == 11
    for path in ("/plots/angular_velocity/000", "/plots/value/000", "/plots/nn_index/000",
                 "/world/000/target", "/world/000/nose"):
        assert rows[path] > 0, path
    assert any(ch.entity_path == "/library/stored" for ch in chunks)
    # a logged value: the reward of episode 1 at step 3, as in the steps table
    ch = next(c for c in chunks if c.entity_path == "/plots/reward/001" and not c.is_static)
    rb = ch.to_record_batch()
    got = dict(zip(rb.column("step").to_pylist(), rb.column("Scalars:scalars").to_pylist(),
                   strict=True))[3][0]
    st = pd.read_parquet(out / "tables/steps.parquet")
    assert got == pytest.approx(st.query("episode == 1 and step == 3").reward.item())
    # the blueprint: a 2-D view of the swimmers and time-series views
    (bp,) = reader.blueprints()
    views = {}
    for ch in reader.stream(store=bp).to_chunks():
        rb = ch.to_record_batch()
        if "ViewBlueprint:class_identifier" in rb.column_names:
            for cls, origin in zip(rb.column("ViewBlueprint:class_identifier").to_pylist(),
                                   rb.column("ViewBlueprint:space_origin").to_pylist(),
                                   strict=True):
                views[origin[0]] = cls[0]
    assert views["/world"] == "2D" and views["/library"] == "2D"
    assert all(views[f"/plots/{p}"] == "TimeSeries" for p in
               ("torque", "angular_velocity", "reward", "value", "nn_index"))


def test_sweep_counts_leave_the_cold_solve_out(tiny_run):
    from experiments.pipeline import describe_sweeps, sweep_stats

    out, summary = tiny_run
    rh = pd.read_parquet(out / "tables/receding.parquet")
    warm, cold = rh.sweeps[rh.step >= 1], rh.sweeps[rh.step == 0]
    done = json.loads((out / "done.json").read_text())  # the build log's numbers
    assert done["mean_sweeps"] == pytest.approx(warm.mean(), abs=1e-12)
    assert done["cold_sweeps"] == pytest.approx(cold.mean(), abs=1e-12)
    st = sweep_stats(torch.tensor([[7, 0, 0, 0], [5, 0, 1, 3]]))
    assert st["warm_solves"] == 6 and st["mean_sweeps"] == pytest.approx(4 / 6)
    assert st["cold_sweeps"] == 6.0
    assert (st["zero"], st["one_two"], st["more"]) == pytest.approx((4 / 6, 1 / 6, 1 / 6))
    line = describe_sweeps(sweep_stats(torch.tensor([[3, 0, 0], [4, 0, 0]])))
    assert "0.00 DDP sweeps on average (100% 0: already converged, 0% 1-2, 0% more)" in line
    assert "cold solves at step 0 took 3.5" in line
    st = sweep_stats(torch.tensor([[3], [4]]))  # receding.steps=1: no warm re-solves
    assert st["mean_sweeps"] is None and "no warm re-solves" in describe_sweeps(st)


def test_finished_run_is_skipped(tiny_run):
    out, _ = tiny_run
    before = (out / "done.json").stat().st_mtime_ns
    again = main_job.run(tiny(), output_dir=out)
    assert again["skipped"] and (out / "done.json").stat().st_mtime_ns == before
    with pytest.raises(RuntimeError, match="finished run of another config"):
        main_job.run(tiny("seed=5"), output_dir=out)
    assert (out / "done.json").stat().st_mtime_ns == before


def test_evaluate_entry_point(tiny_run, tmp_path):
    out, _ = tiny_run
    cfg = tiny(f"evaluate.library_file={out / 'library.npz'}", "targets=fixed",
               "evaluate.episodes=3", "evaluate.steps=15", "evaluate.limits.torque=1.0")
    summary = evaluate.run(cfg, output_dir=tmp_path / "ev")
    assert summary["status"] == "done" and summary["episodes"] == 3
    ep = pd.read_parquet(tmp_path / "ev/tables/episodes.parquet")
    assert len(ep) == 3 and (ep.library_size == 2).all() and (ep.horizon == 40).all()
    assert (ep.torque_limit == 1.0).all() and (ep.targets == "fixed").all()
    st = pd.read_parquet(tmp_path / "ev/tables/steps.parquet")
    assert np.abs(np.stack(st.torque)).max() <= 1.0 + 1e-12
    assert (tmp_path / "ev/recording.rrd").is_file()


def test_evaluate_rejects_a_library_of_another_swimmer(tiny_run, tmp_path):
    out, _ = tiny_run
    cfg = tiny(f"evaluate.library_file={out / 'library.npz'}", "swimmer.n_links=4")
    with pytest.raises(ValueError, match="n_links"):
        evaluate.run(cfg, output_dir=tmp_path / "ev")
    assert "n_links" in (tmp_path / "ev/error.txt").read_text()
    assert not (tmp_path / "ev/done.json").exists()


def test_build_library_entry_point(tmp_path):
    cfg = tiny("library.size=1", "receding.steps=4", "receding.plan_steps=[]",
               "runtime.record=false")
    summary = build_library.run(cfg, output_dir=tmp_path / "b")
    assert summary["library_points"] == 4
    assert len(pd.read_parquet(tmp_path / "b/tables/receding.parquet")) == 4
    assert len(pd.read_parquet(tmp_path / "b/tables/plans.parquet")) == 0
    assert not (tmp_path / "b/recording.rrd").exists()


def test_default_solver_config_is_the_library_default():
    from experiments.config import validate
    from experiments.pipeline import receding_settings
    from rhddp.receding import default_ddp

    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        spec = validate(compose("config"))
    assert receding_settings(spec).ddp == default_ddp()


# ---------------------------------------------------------------------- run directories
def ctx(path: Path, multirun: bool) -> rundir.RunContext:
    return rundir.RunContext(dir=path, run_id="x/y", config_hash="abc", multirun=multirun)


def test_failure_is_recorded_and_retried(tmp_path):
    def boom():
        (tmp_path / "partial.bin").write_text("half")
        raise ZeroDivisionError("no good")

    res = rundir.guarded(ctx(tmp_path, multirun=True), boom)
    assert res["status"] == "failed" and "ZeroDivisionError" in res["error"]
    assert "ZeroDivisionError: no good" in (tmp_path / "error.txt").read_text()
    assert not (tmp_path / "done.json").exists()
    with pytest.raises(ZeroDivisionError):  # a single run raises
        rundir.guarded(ctx(tmp_path, multirun=False), boom)
    # the retry moves the earlier attempts aside, then finishes
    res = rundir.guarded(ctx(tmp_path, multirun=True), lambda: {"answer": 42})
    assert res["status"] == "done" and res["answer"] == 42
    assert json.loads((tmp_path / "done.json").read_text())["answer"] == 42
    assert (tmp_path / "attempts/1/error.txt").is_file()
    assert (tmp_path / "attempts/2/partial.bin").is_file()
    assert not (tmp_path / "error.txt").exists()


def test_conflicting_finished_run_in_a_sweep(tmp_path):
    rundir.guarded(ctx(tmp_path, multirun=True), lambda: {})
    other = rundir.RunContext(dir=tmp_path, run_id="x/y", config_hash="zzz", multirun=True)
    assert rundir.guarded(other, lambda: {})["status"] == "failed"
    assert json.loads((tmp_path / "done.json").read_text())["config_hash"] == "abc"


def test_atomic_path_leaves_nothing_on_error(tmp_path):
    (tmp_path / "a.txt").write_text("old")
    with pytest.raises(RuntimeError), rundir.atomic_path(tmp_path / "a.txt") as tmp:
        tmp.write_text("new")
        raise RuntimeError
    assert (tmp_path / "a.txt").read_text() == "old" and len(list(tmp_path.iterdir())) == 1


# ---------------------------------------------------------------------- parquet sink
CONFIG = {"run_id": "e/r", "experiment": "e", "config_hash": "h", "n_links": 3, "horizon": 10,
          "library_size": 1, "seed": 0, "q_model": "collocation", "targets": "fixed",
          "torque_limit": None, "angular_velocity_limit": 2.0, "library_seed": 0,
          "library_base": "ahead", "metric": "folded", "substeps": 1, "target_weight": 1.0}


def _plans(rows: int, d: int):
    return {"trajectory": np.zeros(rows), "plan_step": np.zeros(rows), "k": np.arange(rows),
            "time": np.arange(rows) * 0.05, "state": np.ones((rows, 4 + 2 * d)),
            "internal": np.ones((rows, 2 * d + 3)), "angular_velocity": np.ones((rows, d))}


def test_make_table_checks_columns():
    t = pqs.make_table("plans", CONFIG, _plans(3, 3))
    assert t.schema == pqs.SCHEMAS["plans"] and t.num_rows == 3
    assert np.isnan(t.column("torque_limit").to_pylist()[0])
    with pytest.raises(ValueError, match="missing columns"):
        pqs.make_table("plans", CONFIG, {"k": np.arange(3)})
    with pytest.raises(ValueError, match="unknown columns"):
        pqs.make_table("plans", CONFIG, {**_plans(3, 3), "oops": np.arange(3)})


def test_read_sweep_reads_finished_runs_as_one_dataset(tmp_path):
    for name, d, finished in (("a", 3, True), ("b", 5, True), ("c", 4, False)):
        run = tmp_path / name
        pqs.write_table(run, "plans", pqs.make_table(
            "plans", {**CONFIG, "run_id": f"e/{name}", "n_links": d}, _plans(2, d)))
        if finished:
            (run / "done.json").write_text("{}")
    df = pqs.read_sweep(tmp_path, "plans")
    assert sorted(set(df.run_id)) == ["e/a", "e/b"] and len(df) == 4
    assert df.groupby("n_links").angular_velocity.first().map(len).to_dict() == {3: 3, 5: 5}
    files = sorted(str(p) for p in tmp_path.glob("*/tables/plans.parquet"))
    assert len(pd.read_parquet(files)) == 6  # the documented glob reads every run
    with pytest.raises(FileNotFoundError):
        pqs.read_sweep(tmp_path / "nothing", "plans")


def test_library_value_model():
    from experiments.pipeline import library_value

    z = torch.zeros(3, 9, dtype=torch.float64)
    lib = TrajectoryLibrary(z=z, u=torch.zeros(3, 2, dtype=torch.float64),
                            K=torch.zeros(3, 2, 9, dtype=torch.float64),
                            V0=torch.tensor([1.0, 2.0, 3.0], dtype=torch.float64),
                            Vz=torch.ones(3, 9, dtype=torch.float64),
                            Vzz=-torch.eye(9, dtype=torch.float64).expand(3, 9, 9),
                            metadata={"n_links": 3})
    q = torch.full((1, 2, 9), 0.5, dtype=torch.float64)
    v = library_value(lib, q, torch.tensor([[1, -1]]))
    assert v[0, 0] == pytest.approx(2.0 + 9 * 0.5 - 0.5 * 9 * 0.25) and np.isnan(v[0, 1])
